"""The runtime's configuration sections (tsc, estimator, gait) refuse bad values: one test per
kind of bad value they introduce, each naming the file, the key and the reason."""

import shutil
from pathlib import Path

import pytest

from stepmpc.config import REPO_ROOT, ConfigError, load_section


@pytest.fixture
def config_copy(tmp_path):
    target = tmp_path / "config"
    shutil.copytree(REPO_ROOT / "config", target)
    return target


def refused(directory: Path, section: str, file: str, old: str, new: str, *fragments: str) -> None:
    path = directory / file
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(ConfigError) as info:
        load_section(section, directory)
    for fragment in (file,) + fragments:
        assert fragment in str(info.value), str(info.value)


def test_runtime_sections_load():
    assert load_section("tsc").contact.friction > 0
    assert load_section("gait").stance_duration > 0
    assert load_section("estimator").joint_velocity_cutoff > 0


def test_friction_out_of_range(config_copy):
    refused(config_copy, "tsc", "tsc.toml", "friction = 0.6", "friction = 0.0", "contact.friction", "> 0.0")


def test_normal_force_bounds_inverted(config_copy):
    refused(config_copy, "tsc", "tsc.toml", "fz_min = 5.0", "fz_min = 700.0", "contact", "fz_min")


def test_negative_task_weight(config_copy):
    refused(config_copy, "tsc", "tsc.toml", "weight = 10.0", "weight = -1.0", "com.weight", ">= 0.0")


def test_solver_iterations_not_an_integer(config_copy):
    refused(config_copy, "tsc", "tsc.toml", "max_iter = 400", "max_iter = 400.5", "solver.max_iter", "integer")


def test_swing_foot_noise_below_stance_foot_noise(config_copy):
    refused(config_copy, "estimator", "estimator.toml", "swing_foot_std = 2.0", "swing_foot_std = 0.001",
            "swing_foot_std", "must exceed")


def test_stance_duration_out_of_range(config_copy):
    refused(config_copy, "gait", "gait.toml", "stance_duration = 0.30", "stance_duration = 5.0",
            "stance_duration", "<= 1.5")


def test_reactive_step_longer_than_a_step(config_copy):
    refused(config_copy, "gait", "gait.toml", "reactive_step_duration = 0.2", "reactive_step_duration = 0.5",
            "reactive_step_duration")


def test_stride_limit_lateral_bounds_inverted(config_copy):
    refused(config_copy, "gait", "gait.toml", "lateral_min = 0.14", "lateral_min = 0.5", "stride_limit",
            "lateral_min")


def test_gait_frequency_range_excluding_the_nominal(config_copy):
    refused(config_copy, "gait", "gait.toml", "k_max = 1.8", "k_max = 0.9", "adaptive_frequency.k_max", ">= 1.0")


def test_gait_frequency_rate_bound_of_wrong_sign(config_copy):
    refused(config_copy, "gait", "gait.toml", "rate_min = -2.0", "rate_min = 1.0", "adaptive_frequency.rate_min",
            "<= 0.0")
