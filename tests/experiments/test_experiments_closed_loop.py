"""The experiments end to end, shortened, in lockstep: the push comparison's LMPC case (the
paper's 28 N s forward push while standing), a two-job push sweep (its machinery: resume,
table, plot) and a two-job walking push sweep (push times over a stride, a direction by
angle). Each session is two processes over Zenoh (stepmpc session)."""

import json

import pytest
from PIL import Image

from stepmpc.config import load_config
from stepmpc.config.scenario import load_scenario
from stepmpc.experiments.campaign import result_path
from stepmpc.experiments.push_comparison import run_push_comparison
from stepmpc.experiments.sweep import run_push_sweep

COMPARISON_S = 3.0  # s simulated: 2 s after the push, time enough to fall over or recover from it
CLIP_FPS = 12.0     # experiments.clip's default frame rate


@pytest.fixture(scope="module")
def comparison(tmp_path_factory):
    out = tmp_path_factory.mktemp("push-comparison")
    figures = run_push_comparison(out, ("lmpc",), sim_duration=COMPARISON_S, escalate=False, processes=1,
                                  progress=None, command="test")
    return out, figures


def test_push_comparison_writes_table_figure_clip_and_manifest(comparison):
    out, figures = comparison
    (case,) = figures["cases"]
    assert "error" not in case, case
    table = (out / "table.md").read_text()
    assert table.count("\n") == 3 and "| lmpc | on | 28.00 |" in table and "| fall |" in table
    assert (out / "fig2.png").stat().st_size > 10_000
    (clip,) = figures["clips"].values()
    with Image.open(out / clip["path"]) as gif:
        assert gif.format == "GIF" and gif.n_frames == clip["frames"]
        assert abs(gif.n_frames - case["duration_s"] * CLIP_FPS) <= 2
    assert 0 < clip["bytes"] < 2_000_000
    assert json.loads((out / "experiment.json").read_text())["figures"]["cases"][0]["job"] == case["job"]
    assert case["push_interval_s"][1] - case["push_interval_s"][0] == pytest.approx(0.2, abs=0.01)


def test_push_comparison_lmpc_survives_the_paper_push(comparison):
    (case,) = comparison[1]["cases"]
    assert case["survived"], f"LMPC fell at {case['fall_time']} s (max pitch {case['max_pitch_deg']:.0f} deg)"
    assert case["steps_after_push"] >= 1 and case["largest_step_m"] > 0.05


def quick_base(path, push_start, walk_from=None):
    """A base scenario pushed at `push_start` s, walking at 0.5 m/s from `walk_from` s if given."""
    walking = f'[[velocity]]\ntime = {walk_from}\nforward = 0.5\n' if walk_from is not None else ""
    path.write_text('name = "quick"\ndescription = "a push soon after the start"\nduration = 5.0\n'
                    '[terrain]\ntype = "flat"\n[fall]\nmin_torso_height = 0.35\nmax_tilt = 0.8\n' + walking +
                    f'[[push]]\nstart = {push_start}\nduration = 0.2\nforce = [1.0, 0.0, 0.0]\nlink = "torso"\n'
                    'point = [0.023, 0.0, 0.255]\n')
    return path


def test_push_sweep_resumes_and_tabulates(tmp_path):
    base = quick_base(tmp_path / "base.toml", 0.3)
    out = tmp_path / "sweep"
    grid = dict(controllers=("lmpc",), directions=("left",), seeds=(0,), base=str(base), sim_duration=0.8,
                processes=1, progress=None, command="test")
    first = run_push_sweep(out, impulses=(10.0,), **grid)
    assert (first["jobs_done"], first["jobs_total"]) == (1, 1)
    (done,) = (out / "results").glob("*.json")
    stamp = done.stat().st_mtime_ns
    summary = run_push_sweep(out, impulses=(5.0, 10.0), **grid)
    assert done.stat().st_mtime_ns == stamp  # resumed: the finished job was not run again
    assert summary["jobs_done"] == 2 and not summary["errors"]
    assert result_path(out, "lmpc-left-5Ns-agfon-s0").exists()
    assert set(summary["survival"]["lmpc AGF on"]["left"]) == {5.0, 10.0}
    assert "| lmpc AGF on |" in (out / "table.md").read_text()
    assert (out / "sweep.png").stat().st_size > 5_000
    scenario = load_scenario(out / "scenarios" / "lmpc-left-10Ns-agfon-s0.toml")
    assert scenario.pushes[0].force == pytest.approx((0.0, 50.0, 0.0)) and scenario.duration == 0.8


def test_walking_push_sweep_pushes_at_each_phase_of_a_stride(tmp_path):
    base = quick_base(tmp_path / "walk.toml", 1.2, walk_from=0.2)
    out = tmp_path / "walk"
    summary = run_push_sweep(out, ("lmpc",), impulses=(5.0,), directions=("45",), seeds=(0,), gait="walk", phases=2,
                             walk_base=str(base), sim_duration=2.0, processes=1, progress=None, command="test",
                             clips=False)
    assert summary["jobs_done"] == 2 and not summary["errors"]
    stride = 2.0 * load_config().gait.stance_duration
    assert summary["walking"]["push_times_s"] == pytest.approx([1.2, 1.2 + stride / 2])
    for k, start in enumerate(summary["walking"]["push_times_s"]):
        key = f"lmpc-walk{k}of2-45deg-5Ns-agfon-s0"
        (push,) = load_scenario(out / "scenarios" / f"{key}.toml").pushes
        assert push.start == pytest.approx(start) and push.force == pytest.approx((17.67767, 17.67767, 0.0))
        result = json.loads(result_path(out, key).read_text())["result"]
        assert result["push_interval_s"][0] == pytest.approx(start, abs=0.005)
        assert result["stance_at_push"] in ("left", "right")  # walking: a foot had landed before the push
    assert "| lmpc AGF on | 1.20 | 0/2 |" in (out / "table.md").read_text()
    assert (out / "survival.png").stat().st_size > 10_000
