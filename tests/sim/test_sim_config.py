"""Bad hardware and scenario configuration is refused naming the file, the key and the reason."""

import shutil
from pathlib import Path

import pytest

from stepmpc.config import REPO_ROOT, ConfigError, load_config
from stepmpc.config.scenario import load_scenario

SCENARIOS = ["stand", "walk", "push", "wavefield", "slope"]


@pytest.fixture
def config_copy(tmp_path):
    target = tmp_path / "config"
    shutil.copytree(REPO_ROOT / "config", target)
    return target


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, 1))


def _refused(load, *fragments: str) -> None:
    with pytest.raises(ConfigError) as info:
        load()
    for fragment in fragments:
        assert fragment in str(info.value), str(info.value)


@pytest.mark.parametrize("name", SCENARIOS)
def test_shipped_scenarios_load(name):
    assert load_scenario(name).name == name


@pytest.mark.parametrize("old, new, fragments", [
    ("physics_rate = 1000.0", "physics_rate = 1100.0", ("hardware.toml", "integer multiple of tick_rate")),
    ("tick_rate = 500.0", "tick_rate = 50.0", ("hardware.toml", "tick_rate", ">= 100.0")),
    ("latency_ticks = 1", "latency_ticks = -1", ("latency_ticks", ">= 0")),
    ("latency_ticks = 1", "latency_ticks = 1.5", ("latency_ticks", "must be an integer")),
    ("watchdog_timeout = 0.02", "watchdog_timeout = 0.003", ("watchdog_timeout", "at least two ticks")),
    ('rotor_inertia = "all_links"', 'rotor_inertia = "motor"', ("rotor_inertia", "must be one of")),
    ("position_std = 0.0005", "position_std = -0.0005", ("encoder.position_std", ">= 0.0")),
    ('listen = ["tcp/127.0.0.1:7447"]', 'listen = ["127.0.0.1:7447"]', ("link", "tcp/HOST:PORT")),
    ("robot_id = 1", "robot_id = 70000", ("link.robot_id", "<= 65535")),
    ("low_latency = true", 'low_latency = "yes"', ("link.low_latency", "true or false")),
])
def test_bad_hardware_values(config_copy, old, new, fragments):
    _edit(config_copy / "hardware.toml", old, new)
    _refused(lambda: load_config(config_copy), *fragments)


@pytest.mark.parametrize("old, new, fragments", [
    ('type = "wavefield"', 'type = "moon"', ("terrain.type", "must be one of")),
    ("x_min = -2.0", "x_min = 1.0", ("terrain", "x_min")),
    ("amplitude = 0.05", "amplitude = 2.0", ("terrain.amplitude", "<= 0.5")),
    ("wavelength = 2.0", "wavelength = 0.1", ("terrain", "at least 4 heightfield samples")),
    ("max_tilt = 0.8", "max_tilt = 0.0", ("fall.max_tilt", "> 0.0")),
    ("forward = 0.4", "forward = 9.0", ("velocity[0].forward", "<= 3.0")),
    ("[[velocity]]\ntime = 1.0", "[[velocity]]\ntime = 3.0\n[[velocity]]\ntime = 1.0", ("in time order",)),
])
def test_bad_scenario_values(config_copy, old, new, fragments):
    _edit(config_copy / "scenarios" / "wavefield.toml", old, new)
    _refused(lambda: load_scenario("wavefield", config_copy), "wavefield.toml", *fragments)


def test_bad_push(config_copy):
    _edit(config_copy / "scenarios" / "push.toml", "duration = 0.2", "duration = -0.2")
    _refused(lambda: load_scenario("push", config_copy), "push.toml", "push[0].duration", "> 0.0")


def test_unknown_scenario_names_the_known_ones(config_copy):
    _refused(lambda: load_scenario("moonwalk", config_copy), "moonwalk.toml", "no such scenario", "stand")
