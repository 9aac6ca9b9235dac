"""Push scenarios generated at an impulse and direction, and the experiments' pure helpers."""

import json
import math

import numpy as np
import pytest

from stepmpc.config import ConfigError
from stepmpc.config.scenario import load_scenario
from stepmpc.experiments.jobs import AGF_OFF, LostLog, agf_overrides, controller_gave_up, push_job, require_logs
from stepmpc.experiments.push_comparison import escalation_impulses
from stepmpc.experiments.pushes import base_scenario_path, push_force, toml_text, write_push_scenario
from stepmpc.experiments.sweep import largest_survived


@pytest.mark.parametrize("direction, unit", [("forward", (1, 0)), ("backward", (-1, 0)), ("left", (0, 1)),
                                             ("right", (0, -1))])
def test_push_force_is_impulse_over_duration_along_the_direction(direction, unit):
    force = push_force(30.0, direction, 0.2)
    assert force == pytest.approx([150.0 * unit[0], 150.0 * unit[1], 0.0])


def test_written_scenario_keeps_the_base_push_start_link_and_point(tmp_path):
    base = base_scenario_path("push")
    path = write_push_scenario(tmp_path / "s.toml", base.read_text(), 45.0, "left", sim_duration=2.5)
    scenario, original = load_scenario(path), load_scenario(base)
    (push,) = scenario.pushes
    assert push.force == pytest.approx((0.0, 225.0, 0.0))
    assert math.isclose(push.force[1] * push.duration, 45.0)
    assert (push.start, push.link, push.point) == (original.pushes[0].start, original.pushes[0].link,
                                                   original.pushes[0].point)
    assert scenario.duration == 2.5 and scenario.terrain == original.terrain and scenario.fall == original.fall
    assert "45 N s left" in scenario.description


def test_scenario_text_is_deterministic(tmp_path):
    base = base_scenario_path("push")
    a = write_push_scenario(tmp_path / "a.toml", base.read_text(), 20.0, "forward").read_bytes()
    b = write_push_scenario(tmp_path / "b.toml", base.read_text(), 20.0, "forward").read_bytes()
    assert a == b
    assert toml_text({"x": 1, "t": {"y": [1.0, 2.0]}, "p": [{"z": "q"}]}) == 'x = 1\n\n[t]\ny = [1.0, 2.0]\n\n[[p]]\nz = "q"\n'


def test_bad_push_parameters_are_refused(tmp_path):
    with pytest.raises(ValueError, match="direction 'up'"):
        push_force(10.0, "up")
    with pytest.raises(ValueError, match="must be > 0"):
        push_force(-1.0, "forward")
    with pytest.raises(ValueError, match="no \\[\\[push\\]\\]"):
        write_push_scenario(tmp_path / "s.toml", base_scenario_path("stand").read_text(), 10.0, "forward")
    with pytest.raises(ConfigError, match="no such scenario"):
        base_scenario_path("no-such-scenario")


def test_agf_off_pins_the_gait_frequency_scale():
    assert agf_overrides("on") == []
    assert agf_overrides("off") == AGF_OFF
    with pytest.raises(ValueError, match="agf"):
        push_job("lmpc", "forward", 10.0, "maybe", 0, base_scenario_path("push"), None, None, [])


def test_largest_survived_needs_every_seed_and_every_smaller_impulse():
    assert largest_survived({10.0: [True, True], 20.0: [True, False], 30.0: [True, True]}) == 10.0
    assert largest_survived({10.0: [True], 20.0: [True]}) == 20.0
    assert largest_survived({10.0: [False], 20.0: [True]}) is None


def test_escalation_grows_the_impulse_by_a_quarter_up_to_three_times():
    impulses = escalation_impulses(28.0)
    assert impulses[0] == 35.0
    assert np.all(np.diff(impulses) > 0) and impulses[-1] <= 84.0 < impulses[-1] * 1.25


def test_a_controller_that_disarms_itself_counts_as_a_fall(tmp_path):
    def runtime_log(directory, disarmed):
        directory.mkdir()
        np.savez(directory / "runtime.npz", meta=np.array(json.dumps({"disarmed_unhealthy": disarmed})),
                 **{"estimate/hw_time": np.array([0.0, 1.25])})
        return directory

    outcome = controller_gave_up(runtime_log(tmp_path / "a", True))
    assert outcome["survived"] is False and outcome["fall_time"] == 1.25 and "disarmed" in outcome["end"]
    assert controller_gave_up(runtime_log(tmp_path / "b", False)) is None
    assert controller_gave_up(tmp_path / "no-session") is None


def test_a_session_that_lost_a_log_fails_its_job_saying_which_log_and_why():
    require_logs({"lost_logs": {}})
    why = "cut short (removed): the runtime was killed by the session (SIGKILL, 60 s after its SIGINT) while writing it"
    with pytest.raises(LostLog) as lost:
        require_logs({"lost_logs": {"runtime.npz": why}})
    assert str(lost.value) == f"runtime.npz lost: {why}"
