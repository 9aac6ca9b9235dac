"""Bad configuration is refused with a message naming the file, the key and the reason."""

import shutil
import tomllib
from pathlib import Path

import pytest

from stepmpc.config import REPO_ROOT, ConfigError, load_config, load_section


@pytest.fixture
def config_copy(tmp_path):
    target = tmp_path / "config"
    shutil.copytree(REPO_ROOT / "config", target)
    return target


def _edit(path: Path, old: str, new: str, count: int = 1) -> None:
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, count))


def _refused(config_dir: Path, *fragments: str) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        load_config(config_dir)
    message = str(info.value)
    for fragment in fragments:
        assert fragment in message, message
    return info.value


def test_repository_config_loads():
    assert load_config().robot.name == "mit_humanoid_like"


def test_negative_mass(config_copy):
    _edit(config_copy / "robot.toml", "mass = 8.52", "mass = -8.52")
    _refused(config_copy, "robot.toml", "link[0].mass", "must be > 0")


def test_negative_heel_length(config_copy):
    _edit(config_copy / "robot.toml", "heel_length = 0.05", "heel_length = -0.05")
    _refused(config_copy, "robot.toml", "foot.heel_length", ">= 0")


def test_unknown_key(config_copy):
    _edit(config_copy / "robot.toml", "[foot]", "[foot]\ntoe_lenght = 0.1")
    _refused(config_copy, "robot.toml", "foot.toe_lenght", "unknown key")


def test_wrong_type(config_copy):
    _edit(config_copy / "robot.toml", "sole_height = 0.041", 'sole_height = "low"')
    _refused(config_copy, "robot.toml", "foot.sole_height", "must be a number")


def test_missing_key(config_copy):
    _edit(config_copy / "robot.toml", "sole_height = 0.041\n", "")
    _refused(config_copy, "foot.sole_height", "missing")


def test_wrong_vector_length(config_copy):
    _edit(config_copy / "robot.toml", "com = [0.009896, 0.004771, 0.100522]", "com = [0.009896, 0.004771]")
    _refused(config_copy, "link[0].com", "3 elements")


def test_non_physical_inertia(config_copy):
    _edit(config_copy / "robot.toml", "ixx = 0.172699", "ixx = -0.172699")
    _refused(config_copy, "link[0].inertia", "positive definite")


def test_limits_in_wrong_order(config_copy):
    _edit(config_copy / "robot.toml", "lower = -1.0\nupper = 1.0", "lower = 1.0\nupper = -1.0")
    _refused(config_copy, "joint[0]", "lower limit")


def test_nominal_stance_outside_limits(config_copy):
    _edit(config_copy / "robot.toml", "left_knee = 1.4087", "left_knee = 3.0")
    _refused(config_copy, "nominal_stance.left_knee", "outside")


def test_invalid_toml_syntax(config_copy):
    _edit(config_copy / "robot.toml", "[foot]", "[foot")
    _refused(config_copy, "robot.toml", "not valid TOML")


def test_unknown_section_name():
    with pytest.raises(ConfigError, match="unknown section"):
        load_section("nonexistent")


def test_cli_reports_config_error(config_copy, capsys):
    from stepmpc.app.cli import main

    _edit(config_copy / "robot.toml", "mass = 8.52", "mass = -8.52")
    assert main(["--config", str(config_copy), "config", "show"]) == 2
    assert "link[0].mass" in capsys.readouterr().err


def test_every_shipped_file_parses():
    for path in sorted((REPO_ROOT / "config").rglob("*.toml")):
        with path.open("rb") as stream:
            tomllib.load(stream)


def test_override_changes_a_value_and_is_validated():
    config = load_config(overrides=["robot.foot.toe_length=0.12", "robot.link[0].mass=9.0"])
    assert config.robot.foot.toe_length == 0.12
    assert config.robot.link("torso").mass == 9.0
    with pytest.raises(ConfigError, match=r"with robot.foot.toe_length=-1.*must be >= 0"):
        load_config(overrides=["robot.foot.toe_length=-1"])


@pytest.mark.parametrize("text, reason", [
    ("robot.foot.toe_length", "SECTION.KEY=VALUE"),
    ("nosection.key=1", "must start with a section"),
    ("robot.foot.toe_length=abc", "is not TOML"),
    ("robot.link[99].mass=1.0", "index out of range"),
    ("robot.foot.toe_lenght=0.1", "unknown key"),
])
def test_bad_overrides_are_refused(text, reason):
    with pytest.raises(ConfigError, match=reason):
        load_config(overrides=[text])


def test_cli_set_reaches_the_environment_for_child_processes(monkeypatch, capsys):
    import json
    import os

    from stepmpc.app.cli import main
    from stepmpc.config import OVERRIDES_ENV

    monkeypatch.setenv(OVERRIDES_ENV, "[]")  # restored after the test
    assert main(["--set", "robot.foot.toe_length=0.11", "config", "show", "robot"]) == 0
    assert json.loads(capsys.readouterr().out)["robot"]["foot"]["toe_length"] == 0.11
    assert json.loads(os.environ[OVERRIDES_ENV]) == ["robot.foot.toe_length=0.11"]


def test_telemetry_rate_must_divide_the_tick_rate(config_copy):
    _edit(config_copy / "hardware.toml", "telemetry_rate = 50.0", "telemetry_rate = 60.0")
    _refused(config_copy, "hardware.toml", "telemetry_rate 60.0 Hz must divide tick_rate 500.0 Hz")
