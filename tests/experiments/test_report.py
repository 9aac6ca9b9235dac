"""`stepmpc report`: headline, sections and the AGF comparison from experiment manifests."""

import json

import pytest

from stepmpc.app.cli import build_parser
from stepmpc.experiments.manifest import markdown_table, write_manifest
from stepmpc.experiments.report import write_report


def comparison_case(controller, agf, survived, **extra):
    return {"controller": controller, "agf": agf, "impulse": 28.0, "job": f"{controller}-{agf}",
            "survived": survived, "fall_time": None if survived else 1.66, "falls_at": None,
            "escalated_to": None, **extra}


@pytest.fixture
def experiment_dirs(tmp_path):
    comparison = tmp_path / "comparison"
    comparison.mkdir()
    (comparison / "table.md").write_text(markdown_table(["controller"], [["lmpc"]]))
    (comparison / "fig2.png").write_bytes(b"png")
    write_manifest(comparison, "push-comparison", {}, {
        "cases": [comparison_case("lmpc", "on", True, falls_at=35.0), comparison_case("cp-unbounded", "on", False),
                  comparison_case("lmpc", "off", True, escalated_to=84.0, step_time_mean_s=0.27)],
        "table": "table.md", "figures": ["fig2.png"],
        "clips": {"lmpc-on": {"path": "clips/lmpc-on.gif", "frames": 61, "bytes": 150000, "render_s": 2.0}}},
        command="stepmpc experiment push-comparison --agf both")
    sweep = tmp_path / "sweep"
    sweep.mkdir()
    write_manifest(sweep, "push-sweep", {}, {
        "largest_survived": {"lmpc AGF on": {"forward": 40.0, "left": 20.0},
                             "lmpc AGF off": {"forward": 30.0, "left": None}},
        "mean_step_time_s": {"lmpc AGF on": 0.26, "lmpc AGF off": 0.30}, "errors": []})
    wave = tmp_path / "wave"
    wave.mkdir()
    write_manifest(wave, "wavefield", {}, {"largest_amplitude_m": {"lmpc AGF on": 0.05},
                                           "velocity_tracking": {"lmpc AGF on": {"rms_error_mps": 0.07},
                                                                 "lmpc AGF off": {"rms_error_mps": 0.09}}})
    return comparison, sweep, wave


def test_report_has_headline_sections_and_agf_comparison(experiment_dirs, tmp_path):
    path = write_report(list(experiment_dirs), tmp_path / "out" / "REPORT.md")
    text = path.read_text()
    headline = text.split("## Headline")[1].split("## ")[0]
    lmpc_row = next(line for line in headline.splitlines() if line.startswith("| lmpc AGF on "))
    assert "survived; falls at 35 N s" in lmpc_row and "| 40.00 |" in lmpc_row and "| 0.05 |" in lmpc_row
    assert "fell at 1.66 s" in headline
    assert "`stepmpc experiment push-comparison --agf both`" in text
    assert "](../comparison/fig2.png)" in text and "](../comparison/clips/lmpc-on.gif)" in text
    assert "Ran on " in text and "cores" in text and "Produced by `stepmpc experiment push-comparison" in text
    agf = text.split("## Adaptive gait frequency")[1]
    assert "| lmpc AGF off | survived; survives 84 N s | 0.27 | 30.00 | - | - | - | 0.30 | 0.09 |" in agf
    assert "cp-unbounded" not in agf  # run with AGF on only: nothing to compare


def test_report_refuses_a_directory_without_a_manifest(tmp_path):
    with pytest.raises(FileNotFoundError, match="not an experiment directory"):
        write_report([tmp_path])


@pytest.mark.parametrize("argv, message", [
    (["experiment", "push-sweep", "--impulses", "10,-5"], "must be > 0"),
    (["experiment", "push-sweep", "--directions", "forward,up"], "unknown push direction 'up'"),
    (["experiment", "push-sweep", "--shard", "0/2"], "unrecognized arguments"),
    (["experiment", "push-sweep", "--seeds", "1,x"], "integers"),
    (["experiment", "push-comparison", "--controllers", "lqr"], "unknown lqr"),
    (["experiment", "push-comparison", "--agf", "sometimes"], "invalid choice"),
    (["experiment", "wavefield", "--sim-duration", "0"], "must be > 0"),
    (["experiment", "wavefield", "--base", "push"], "unrecognized arguments"),
])
def test_bad_experiment_arguments_are_refused(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        build_parser().parse_args(argv)
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


def test_manifest_records_machine_and_code_version(tmp_path):
    manifest = json.loads(write_manifest(tmp_path, "x", {"a": 1}, {}, command="stepmpc x").read_text())
    assert manifest["machine"]["cores"] >= 1 and manifest["code_version"]
    assert manifest["command"] == "stepmpc x"


def test_comparison_figure_draws_a_self_disarmed_controller_from_its_estimate(tmp_path):
    import numpy as np

    from stepmpc.config import load_config
    from stepmpc.experiments.figures import push_comparison_figure

    session = tmp_path / "cp-unbounded"
    session.mkdir()
    time = np.linspace(0.0, 1.5, 100)
    pitch = np.radians(20.0) * time  # a torso pitching forward (nose down) ever faster
    rotation = np.array([[[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]] for a in pitch])
    np.savez(session / "runtime.npz", **{"estimate/hw_time": time, "estimate/rotation": rotation,
                                         "estimate/com_position": np.zeros((100, 3)),
                                         "estimate/step_target": np.tile([0.3, 0.0, 0.0], (100, 1))})
    path = push_comparison_figure({"cp-unbounded (AGF on)": session}, load_config(), (1.0, 0.0),
                                  tmp_path / "fig.png", "test")
    assert path.stat().st_size > 10_000
