"""Bad configuration is refused with a message naming the file, the key and the reason: one table
of edits of the shipped files (made through their parsed TOML), and the refusals that are not
an edit (TOML syntax, unknown names, overrides)."""

import json
import operator
import os
import tomllib
from pathlib import Path

import pytest

from stepmpc.config import OVERRIDES_ENV, REPO_ROOT, ConfigError, load_config, load_section
from stepmpc.config.scenario import load_scenario


def _load(directory: Path, file: str) -> None:
    """Load what `file` configures: its scenario, or (any other file) the whole configuration."""
    if file.startswith("scenarios/"):
        load_scenario(Path(file).stem, directory)
    else:
        load_config(directory)


def _one_step_earlier(steps: list[dict]) -> list[dict]:
    """The velocity schedule with one more step, dated 0.5 s before the last one."""
    return [*steps, {**steps[-1], "time": steps[-1]["time"] - 0.5}]


def _names_key(error: ConfigError, key: str) -> bool:
    """Whether the refusal names `key`: as its key, or, for a check across several keys (which
    the loader reports against their table or the whole file), in its reason."""
    if error.key == key:
        return True
    table = "" if error.key == "(file)" else error.key + "."
    return key.startswith(table) and key[len(table):] in error.reason


# (file, edits as ConfigCopy.edit takes them, the key the message names, a phrase of its reason)
REFUSALS = [
    pytest.param("robot.toml", {"link[0].mass": operator.neg}, "link[0].mass", "must be > 0",
                 id="robot-negative-link-mass"),
    pytest.param("robot.toml", {"foot.heel_length": -0.05}, "foot.heel_length", ">= 0",
                 id="robot-negative-heel-length"),
    pytest.param("robot.toml", {"foot.toe_lenght": 0.1}, "foot.toe_lenght", "unknown key",
                 id="robot-unknown-key"),
    pytest.param("robot.toml", {"foot.sole_height": "low"}, "foot.sole_height", "must be a number",
                 id="robot-wrong-type"),
    pytest.param("robot.toml", {"foot.sole_height": None}, "foot.sole_height", "missing",
                 id="robot-missing-key"),
    pytest.param("robot.toml", {"link[0].com": lambda com: com[:2]}, "link[0].com", "3 elements",
                 id="robot-wrong-vector-length"),
    pytest.param("robot.toml", {"link[0].inertia.ixx": operator.neg}, "link[0].inertia", "positive definite",
                 id="robot-non-physical-inertia"),
    pytest.param("robot.toml", {"joint[0].lower": 1.0, "joint[0].upper": -1.0}, "joint[0].lower", "must be below upper",
                 id="robot-limits-in-wrong-order"),
    pytest.param("robot.toml", {"nominal_stance.joint_angles.left_knee": 3.0}, "nominal_stance.left_knee",
                 "is outside", id="robot-nominal-stance-outside-limits"),
    pytest.param("hardware.toml", {"physics_rate": 1100.0}, "physics_rate", "integer multiple of tick_rate",
                 id="hardware-physics-rate-not-a-multiple"),
    pytest.param("hardware.toml", {"telemetry_rate": 60.0}, "telemetry_rate",
                 "must divide tick_rate", id="hardware-telemetry-rate-not-a-divisor"),
    pytest.param("hardware.toml", {"tick_rate": 50.0}, "tick_rate", ">= 100.0", id="hardware-tick-rate-too-low"),
    pytest.param("hardware.toml", {"latency_ticks": -1}, "latency_ticks", ">= 0", id="hardware-negative-latency"),
    pytest.param("hardware.toml", {"controller_grace": -1.0}, "controller_grace", ">= 0.0",
                 id="hardware-negative-controller-grace"),
    pytest.param("hardware.toml", {"latency_ticks": 1.5}, "latency_ticks", "must be an integer",
                 id="hardware-fractional-latency"),
    pytest.param("hardware.toml", {"watchdog_timeout": 0.003}, "watchdog_timeout", "at least two ticks",
                 id="hardware-watchdog-shorter-than-two-ticks"),
    pytest.param("hardware.toml", {"realtime.priority": 99}, "realtime.priority", "<= 98",
                 id="hardware-realtime-priority-above-fifo-range"),
    pytest.param("hardware.toml", {"realtime.priority": -1}, "realtime.priority", ">= 0",
                 id="hardware-realtime-negative-priority"),
    pytest.param("hardware.toml", {"realtime.switch_interval": 0.0}, "realtime.switch_interval", ">= 1e-05",
                 id="hardware-realtime-zero-switch-interval"),
    pytest.param("hardware.toml", {"realtime.collect_between_ticks": "yes"}, "realtime.collect_between_ticks",
                 "true or false", id="hardware-realtime-collect-not-a-bool"),
    pytest.param("hardware.toml", {"rotor_inertia": "motor"}, "rotor_inertia", "must be one of",
                 id="hardware-unknown-rotor-inertia-mode"),
    pytest.param("hardware.toml", {"encoder.position_std": -0.0005}, "encoder.position_std", ">= 0.0",
                 id="hardware-negative-encoder-noise"),
    pytest.param("hardware.toml", {"link.listen": ["127.0.0.1:7447"]}, "link", "must look like tcp/HOST:PORT",
                 id="hardware-endpoint-without-protocol"),
    pytest.param("hardware.toml", {"link.robot_id": 70000}, "link.robot_id", "<= 65535",
                 id="hardware-robot-id-too-large"),
    pytest.param("hardware.toml", {"link.low_latency": "yes"}, "link.low_latency", "true or false",
                 id="hardware-low-latency-not-a-bool"),
    pytest.param("hardware.toml", {"faults.sensor.loss": 1.5}, "faults.sensor.loss", "<= 1.0",
                 id="hardware-faults-loss-above-one"),
    pytest.param("hardware.toml", {"faults.command.duplicate": -0.1}, "faults.command.duplicate", ">= 0.0",
                 id="hardware-faults-negative-duplicate-probability"),
    pytest.param("hardware.toml", {"faults.command.burst_rate": 0.01}, "faults.command",
                 "needs burst_length >= 1", id="hardware-faults-burst-without-length"),
    pytest.param("hardware.toml", {"faults.latency_jitter_ticks": 0.5}, "faults.latency_jitter_ticks",
                 "must be an integer", id="hardware-faults-fractional-jitter"),
    pytest.param("hardware.toml", {"faults.imu_gyro_bias": [0.0, 0.01]}, "faults.imu_gyro_bias", "3 elements",
                 id="hardware-faults-gyro-bias-not-a-3-vector"),
    pytest.param("hardware.toml", {"faults.torque_limit_scale": 0.0}, "faults.torque_limit_scale", "> 0.0",
                 id="hardware-faults-zero-torque-limits"),
    pytest.param("hardware.toml", {"faults.torque_limit_scale": 1.2}, "faults.torque_limit_scale", "<= 1.0",
                 id="hardware-faults-torque-limits-above-the-drives"),
    pytest.param("hardware.toml", {"faults.encoder_offset": {"left_knee": 4.0}}, "faults.encoder_offset.left_knee",
                 "<= 3.14", id="hardware-faults-encoder-offset-beyond-half-a-turn"),
    pytest.param("hardware.toml", {"faults.sensor.drop": 0.1}, "faults.sensor.drop", "unknown key",
                 id="hardware-faults-unknown-key"),
    pytest.param("lmpc.toml", {"horizon": 0}, "horizon", ">= 1", id="lmpc-empty-horizon"),
    pytest.param("lmpc.toml", {"friction": 0.0}, "friction", "> 0", id="lmpc-zero-friction"),
    pytest.param("lmpc.toml", {"n_leg_extension": 10}, "n_leg_extension", "below horizon",
                 id="lmpc-leg-extension-beyond-horizon"),
    pytest.param("lmpc.toml", {"big_m": 0.3}, "big_m", "must exceed r_max", id="lmpc-big-m-too-small"),
    pytest.param("lmpc.toml", {"delta_c_max": [0.4, 0.3]}, "delta_c_max", "3 elements",
                 id="lmpc-wrong-vector-length"),
    pytest.param("lmpc.toml", {"osqp.alpha": 2.5}, "osqp.alpha", "< 2.0", id="lmpc-osqp-alpha-too-large"),
    pytest.param("lmpc.toml", {"linearisation": "previous"}, "linearisation", "must be one of",
                 id="lmpc-unknown-linearisation"),
    pytest.param("lmpc.toml", {"weights.footstep": [1e4, -1.0, 1e4]}, "weights.footstep[1]", "> 0",
                 id="lmpc-negative-footstep-weight"),
    pytest.param("lmpc.toml", {"osqp.max_iter": 10.5}, "osqp.max_iter", "integer", id="lmpc-fractional-iterations"),
    pytest.param("tsc.toml", {"contact.friction": 0.0}, "contact.friction", "> 0.0", id="tsc-zero-friction"),
    pytest.param("tsc.toml", {"contact.fz_min": 700.0}, "contact.fz_min",
                 "must be below contact.fz_max", id="tsc-normal-force-bounds-inverted"),
    pytest.param("tsc.toml", {"com.weight": -1.0}, "com.weight", ">= 0.0", id="tsc-negative-task-weight"),
    pytest.param("tsc.toml", {"solver.osqp.max_iter": 400.5}, "solver.osqp.max_iter", "integer",
                 id="tsc-fractional-iterations"),
    pytest.param("tsc.toml", {"solver.backend": "qpoases"}, "solver.backend", "must be one of 'osqp', 'daqp'",
                 id="tsc-unknown-solver-backend"),
    pytest.param("tsc.toml", {"solver.daqp.primal_tol": 0.0}, "solver.daqp.primal_tol", "> 0.0",
                 id="tsc-zero-daqp-tolerance"),
    pytest.param("tsc.toml", {"implementation": "cuda"}, "implementation", "must be one of 'python', 'generated'",
                 id="tsc-unknown-implementation"),
    pytest.param("estimator.toml", {"swing_foot_std": 0.001}, "swing_foot_std",
                 "must exceed stance_foot_std",
                 id="estimator-swing-foot-noise-below-stance-foot-noise"),
    pytest.param("gait.toml", {"stance_duration": 5.0}, "stance_duration", "<= 1.5",
                 id="gait-stance-duration-too-long"),
    pytest.param("gait.toml", {"reactive_step_duration": 0.5}, "reactive_step_duration",
                 "must not exceed stance_duration",
                 id="gait-reactive-step-longer-than-a-step"),
    pytest.param("gait.toml", {"stride_limit.lateral_min": 0.5}, "stride_limit.lateral_min",
                 "must be below lateral_max",
                 id="gait-lateral-stride-bounds-inverted"),
    pytest.param("gait.toml", {"adaptive_frequency.k_max": 0.9}, "adaptive_frequency.k_max", ">= 1.0",
                 id="gait-frequency-range-excluding-the-nominal"),
    pytest.param("gait.toml", {"adaptive_frequency.rate_min": 1.0}, "adaptive_frequency.rate_min", "<= 0.0",
                 id="gait-frequency-rate-bound-of-wrong-sign"),
    pytest.param("scenarios/wavefield.toml", {"terrain.type": "moon"}, "terrain.type", "must be one of",
                 id="scenario-unknown-terrain-type"),
    pytest.param("scenarios/wavefield.toml", {"terrain.x_min": 1.0}, "terrain.x_min", "must cover the start",
                 id="scenario-terrain-not-covering-the-start"),
    pytest.param("scenarios/wavefield.toml", {"terrain.amplitude": 2.0}, "terrain.amplitude", "<= 0.5",
                 id="scenario-wave-amplitude-too-large"),
    pytest.param("scenarios/wavefield.toml", {"terrain.wavelength": 0.1}, "terrain.wavelength",
                 "at least 4 heightfield samples", id="scenario-wavelength-below-the-resolution"),
    pytest.param("scenarios/wavefield.toml", {"fall.max_tilt": 0.0}, "fall.max_tilt", "> 0.0",
                 id="scenario-zero-fall-tilt"),
    pytest.param("scenarios/wavefield.toml", {"velocity[0].forward": 9.0}, "velocity[0].forward", "<= 3.0",
                 id="scenario-velocity-too-fast"),
    pytest.param("scenarios/wavefield.toml", {"velocity": _one_step_earlier}, "velocity", "in time order",
                 id="scenario-velocity-steps-out-of-order"),
    pytest.param("scenarios/push.toml", {"push[0].duration": -0.2}, "push[0].duration", "> 0.0",
                 id="scenario-negative-push-duration"),
]


@pytest.mark.parametrize("file, edits, key, reason", REFUSALS)
def test_bad_value_is_refused_naming_file_key_and_reason(config_copy, file, edits, key, reason):
    copy = config_copy({file: edits})
    with pytest.raises(ConfigError) as info:
        _load(copy.directory, file)
    error = info.value
    assert Path(error.source) == copy.directory / file, str(error)
    assert _names_key(error, key), str(error)
    assert reason in error.reason, str(error)


def test_repository_config_loads():
    config = load_config()
    assert config.robot.name == "mit_humanoid_like"
    assert config.tsc.contact.friction > 0
    assert config.gait.stance_duration > 0
    assert config.estimator.joint_velocity_cutoff > 0


def test_every_shipped_file_parses():
    for path in sorted((REPO_ROOT / "config").rglob("*.toml")):
        with path.open("rb") as stream:
            tomllib.load(stream)


def test_invalid_toml_syntax_is_refused_naming_the_file(config_copy):
    path = config_copy().directory / "robot.toml"
    path.write_text(path.read_text() + "\n[unclosed_table\n")
    with pytest.raises(ConfigError) as info:
        load_config(path.parent)
    assert Path(info.value.source) == path and "not valid TOML" in info.value.reason


def test_unknown_section_name():
    with pytest.raises(ConfigError, match="unknown section"):
        load_section("nonexistent")


def test_unknown_scenario_names_the_known_ones(config_copy):
    directory = config_copy().directory
    with pytest.raises(ConfigError) as info:
        load_scenario("moonwalk", directory)
    assert Path(info.value.source) == directory / "scenarios" / "moonwalk.toml"
    assert "no such scenario" in info.value.reason and "stand" in info.value.reason


def test_cli_reports_config_error(config_copy, capsys):
    from stepmpc.app.cli import main

    copy = config_copy({"robot.toml": {"link[0].mass": operator.neg}})
    assert main(["--config", str(copy.directory), "config", "show"]) == 2
    assert "link[0].mass" in capsys.readouterr().err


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
    from stepmpc.app.cli import main

    monkeypatch.setenv(OVERRIDES_ENV, "[]")  # restored after the test
    assert main(["--set", "robot.foot.toe_length=0.11", "config", "show", "robot"]) == 0
    assert json.loads(capsys.readouterr().out)["robot"]["foot"]["toe_length"] == 0.11
    assert json.loads(os.environ[OVERRIDES_ENV]) == ["robot.foot.toe_length=0.11"]


def test_a_refusal_crosses_a_process_boundary_whole():
    # Campaign workers raise it in another process; it must unpickle with file, key and reason.
    import pickle

    error = pickle.loads(pickle.dumps(ConfigError("gait.toml", "stance_duration", "must be > 0.1 s (got 0)")))
    assert (error.source, error.key, error.reason) == ("gait.toml", "stance_duration", "must be > 0.1 s (got 0)")
    assert str(error) == "gait.toml: stance_duration: must be > 0.1 s (got 0)"
