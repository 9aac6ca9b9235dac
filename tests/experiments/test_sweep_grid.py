"""The push sweep's grid without sessions: walking pushes spread over a stride, directions by name
or angle, the rotated push force, and the tables, the polar survival figure and the report from a
synthetic set of results (written where a finished campaign leaves them, so nothing runs)."""

import json

import pytest

from stepmpc.app.cli import main
from stepmpc.config import load_config
from stepmpc.experiments.campaign import result_path
from stepmpc.experiments.pushes import (base_scenario_path, direction_angle, direction_label, push_force,
                                        write_push_scenario)
from stepmpc.experiments.report import write_report
from stepmpc.experiments.sweep import SweepSettingsError, run_push_sweep, sweep_jobs
from stepmpc.config.scenario import load_scenario


def grid(gait="both", phases=4, directions=("left", "45"), **extra):
    settings = dict(controllers=("lmpc", "cp-bounded"), impulses=(10.0, 20.0), directions=directions, seeds=(0, 1),
                    agf="on", gait=gait, phases=phases, base=base_scenario_path("push"),
                    walk_base=base_scenario_path("default"), sim_duration=None, config_dir=None, overrides=[])
    settings.update(extra)
    return sweep_jobs(**settings)


def test_walking_pushes_are_spread_over_one_nominal_stride():
    jobs, walking = grid()
    stride = 2.0 * load_config().gait.stance_duration
    first = load_scenario("default").pushes[0].start
    assert walking["stride_s"] == stride and walking["forward_mps"] == 0.5
    assert walking["push_times_s"] == pytest.approx([first + k * stride / 4 for k in range(4)])
    walk = [j.params for j in jobs if j.params["gait"] == "walk"]
    assert len(walk) == 4 * 2 * 2 * 2 * 2  # phases x controllers x directions x impulses x seeds
    assert sorted({(p["phase"][0], p["push_time"]) for p in walk}) == list(enumerate(walking["push_times_s"]))
    assert all(p["sim_duration"] == pytest.approx(p["push_time"] + 2.5) for p in walk)
    assert {p["gait"] for p in (j.params for j in jobs)} == {"stand", "walk"}


def test_job_keys_are_unique_and_name_gait_and_phase():
    jobs, _ = grid()
    keys = [job.key for job in jobs]
    assert len(set(keys)) == len(keys)
    assert "lmpc-left-10Ns-agfon-s0" in keys  # a standing push keeps the name it had (resumes old sweeps)
    assert "lmpc-walk3of4-45deg-20Ns-agfon-s1" in keys
    other, _ = grid(phases=2)  # another phase count is another push time: other jobs
    assert "lmpc-walk1of2-45deg-20Ns-agfon-s1" in {job.key for job in other}


@pytest.mark.parametrize("text, angle, label", [
    ("forward", 0.0, "forward"), ("left", 90.0, "left"), ("backward", 180.0, "backward"), ("right", 270.0, "right"),
    ("0", 0.0, "forward"), ("90", 90.0, "left"), ("-90", 270.0, "right"), ("270", 270.0, "right"),
    ("450", 90.0, "left"), ("45", 45.0, "45deg"), ("22.5", 22.5, "22.5deg"), ("315deg", 315.0, "315deg"),
    (135, 135.0, "135deg"),
])
def test_directions_by_name_or_degrees(text, angle, label):
    assert direction_angle(text) == angle and direction_label(text) == label
    assert direction_angle(direction_label(text)) == angle  # a label reads back as its angle


@pytest.mark.parametrize("angle, force", [(0, (100.0, 0.0)), (90, (0.0, 100.0)), (180, (-100.0, 0.0)),
                                          (-90, (0.0, -100.0)), (45, (70.710678119, 70.710678119))])
def test_push_force_is_rotated_by_the_angle_counter_clockwise(angle, force):
    assert push_force(20.0, angle, 0.2) == pytest.approx([*force, 0.0])


def test_push_direction_follows_the_robot_initial_heading(tmp_path):
    base = base_scenario_path("push").read_text().replace("[terrain]", "[initial]\nyaw = 1.5707963267948966\n\n[terrain]")
    scenario = load_scenario(write_push_scenario(tmp_path / "s.toml", base, 20.0, "forward", start=2.0))
    assert scenario.pushes[0].force == pytest.approx((0.0, 100.0, 0.0))  # facing +y, forward is +y
    assert scenario.pushes[0].start == 2.0


@pytest.mark.parametrize("argv, line", [
    (["--directions", "forward,up"], "argument --directions: unknown push direction 'up'"),
    (["--directions", "45,inf"], "argument --directions: push direction 'inf' is not a finite angle"),
    (["--phases", "0"], "argument --phases: must be >= 1 (got 0)"),
])
def test_bad_sweep_arguments_give_one_error_line(argv, line, capsys, tmp_path):
    with pytest.raises(SystemExit) as exit_info:
        main(["experiment", "push-sweep", "--out", str(tmp_path / "out"), *argv])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and "Traceback" not in err
    (error,) = [text for text in err.splitlines() if "error:" in text]
    assert line in error
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("argv, message", [
    (["--directions", "left,90"], "push directions left, 90 are one direction (left)"),
    (["--gait", "walk", "--sim-duration", "3"], "--sim-duration 3 s ends before the push at 6 s"),
    (["--gait", "walk", "--walk-base", "push"], "commands no velocity at its push (t = 1 s)"),
])
def test_sweep_settings_that_make_no_grid_give_one_line(argv, message, tmp_path):
    with pytest.raises(SystemExit) as exit_info:
        main(["experiment", "push-sweep", "--out", str(tmp_path / "out"), *argv])
    text = str(exit_info.value.code)
    assert text.startswith("stepmpc experiment push-sweep: ") and message in text and "\n" not in text
    assert not (tmp_path / "out").exists()
    with pytest.raises(SweepSettingsError):
        run_push_sweep(tmp_path / "out", ("lmpc",), directions=("left", "90"), progress=None)


def survived(params) -> bool:
    """A synthetic controller: standing, survives up to 20 N s forward, 10 N s otherwise; walking,
    falls at 20 N s sideways when pushed at the second push time."""
    if params["gait"] == "stand":
        return params["impulse"] <= (20.0 if params["direction"] == "forward" else 10.0)
    return params["impulse"] <= 10.0 or not (params["phase"][0] == 1 and params["direction"] in ("left", "45deg"))


@pytest.fixture
def synthetic_sweep(tmp_path):
    """A sweep directory whose every job already has its (synthetic) result."""
    out = tmp_path / "sweep"
    settings = dict(impulses=(10.0, 20.0), directions=("forward", "45", "left", "-90"), seeds=(0,), gait="both",
                    phases=2, clips=False, processes=1, progress=None, command="test")
    jobs, _ = sweep_jobs(("lmpc",), settings["impulses"], settings["directions"], (0,), "on", "both", 2,
                         base_scenario_path("push"), base_scenario_path("default"), None, None, [])
    for job in jobs:
        path = result_path(out, job.key)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({"job": job.params, "result": {"survived": survived(job.params),
                                                                  "step_time_mean_s": 0.2}}))
    return out, run_push_sweep(out, ("lmpc",), **settings)


def test_synthetic_sweep_tabulates_standing_walking_and_per_push_time(synthetic_sweep):
    out, summary = synthetic_sweep
    assert summary["largest_survived"]["lmpc AGF on"] == {"forward": 20.0, "45deg": 10.0, "left": 10.0,
                                                          "right": 10.0}
    walking = summary["walking"]
    assert walking["largest_survived"]["lmpc AGF on"] == {"forward": 20.0, "45deg": 10.0, "left": 10.0,
                                                          "right": 20.0}
    assert walking["largest_survived_by_phase"]["lmpc AGF on"]["left"] == [20.0, 10.0]
    table = (out / "table.md").read_text()
    assert "| controller | forward [N s] | 45 deg [N s] | left [N s] | right [N s] | mean step time [s] |" in table
    assert "walking at 0.5 m/s" in table and "over one nominal stride of 0.60 s from 6 s" in table
    assert "| lmpc AGF on | 6.30 | 1/2 | 20.00 | 10.00 | 10.00 | 20.00 |" in table
    manifest = json.loads((out / "experiment.json").read_text())
    assert manifest["settings"]["gait"] == "both" and manifest["figures"]["walking"]["push_times_s"] == [6.0, 6.3]


def test_synthetic_sweep_draws_the_polar_survival_figure(synthetic_sweep):
    out, summary = synthetic_sweep
    assert summary["figures"] == ["sweep.png", "sweep-walk.png", "survival.png"]
    assert (out / "survival.png").stat().st_size > 10_000


def test_report_shows_the_sweep_grid_and_embeds_the_survival_figure(synthetic_sweep, tmp_path):
    out, _ = synthetic_sweep
    text = write_report([out], tmp_path / "REPORT.md").read_text()
    assert "walking at 0.5 m/s" in text and "Walking, per push time" in text
    assert "![survival.png](sweep/survival.png)" in text
    headline = text.split("## Headline")[1].split("## ")[0]
    assert "| lmpc AGF on | - | 20.00 | - | 10.00 | 10.00 | 10.00 | - |" in headline  # walking: 10 N s at 45 deg
