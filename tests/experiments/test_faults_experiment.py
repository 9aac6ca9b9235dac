"""`stepmpc experiment faults` without sessions: every fault's every level makes emulator
overrides the configuration accepts and that change what the level says; a case meets the goal
only when every walk tracks within 10 % and every session survived; table and figure render."""

import pytest

from stepmpc.config import load_config
from stepmpc.experiments.faults import (FAULTS, NO_FAULT, _case_figures, _table_row, fault_job, faults_figure,
                                        run_faults)


@pytest.mark.parametrize("fault", sorted(FAULTS))
def test_every_level_is_a_valid_emulator_configuration(config, fault):
    for level in range(len(FAULTS[fault].levels)):
        job = fault_job(fault, level, "walk", "lmpc", 0, config, None, [])
        emulated = load_config(overrides=job.params["sim_overrides"])
        assert emulated.hardware != config.hardware or emulated.robot != config.robot, job.key


def test_model_mismatch_levels_are_relative_to_the_robot(config):
    torso = next(link for link in config.robot.links if link.name == "torso")
    job = fault_job("torso_mass", 0, "push", "lmpc", 0, config, None, [])
    emulated = next(link for link in load_config(overrides=job.params["sim_overrides"]).robot.links
                    if link.name == "torso")
    assert emulated.mass == pytest.approx(1.1 * torso.mass)
    job = fault_job("link_inertia", 1, "push", "lmpc", 0, config, None, [])
    emulated = load_config(overrides=job.params["sim_overrides"]).robot.links
    assert all(e.inertia.iyy == pytest.approx(1.5 * n.inertia.iyy) for e, n in zip(emulated, config.robot.links))


def _walk(measured: float, survived: bool = True) -> dict:
    return {"survived": survived, "forward_commanded": 0.5, "forward_measured": measured, "deadline_misses": 12,
            "refusals": 0, "watchdog_trips": 0, "faults": {"sensor_lost": 10, "command_lost": 0}}


def _push(survived: bool) -> dict:
    return {"survived": survived, "deadline_misses": 3, "refusals": 0, "watchdog_trips": 0, "steps_to_rest": 4,
            "faults": {}}


def test_the_goal_needs_tracking_within_ten_percent_and_survival(tmp_path):
    params = fault_job(NO_FAULT, 0, "walk", "lmpc", 0, load_config(), None, []).params
    met = _case_figures(NO_FAULT, 0, params, [_walk(0.47)], [_push(True)])
    slow = _case_figures(NO_FAULT, 0, params, [_walk(0.44)], [_push(True)])
    fell = _case_figures(NO_FAULT, 0, params, [_walk(0.5)], [_push(False)])
    failed = _case_figures(NO_FAULT, 0, params, [_walk(0.5)], [{"error": "RuntimeError: no log"}])
    assert [c["goal_met"] for c in (met, slow, fell, failed)] == [True, False, False, False]
    assert met["walk_tracking_error"] == pytest.approx(-0.06)
    row = _table_row(met)
    assert row[4] == "-6.0 %" and row[-1] == "sensor lost 10"
    assert faults_figure([met, slow], tmp_path / "faults.png").stat().st_size > 0


def test_an_unknown_fault_is_refused_before_any_session(tmp_path):
    with pytest.raises(ValueError, match="unknown fault 'solar_flare'"):
        run_faults(tmp_path, ("solar_flare",))
