"""`stepmpc session`: the emulator and the runtime as two processes over Zenoh, in lockstep,
with the emulated hardware's sensor noise and latency. Shortened versions of the runtime's
acceptance criteria, checked from summary.json (issue: the runtime, criterion 5)."""

import json

import numpy as np
import pytest

from stepmpc.commandline import pin_to_cpu
from stepmpc.config import OVERRIDES_ENV, ConfigError, load_config
from stepmpc.app.session import run_session

CONTROLLER = "lmpc"  # the paper's controller, the sessions' default; the baselines: tests/experiments


@pytest.fixture(scope="module")
def stand_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("stand")
    run_session("stand", CONTROLLER, out_dir=out, duration=4.0, progress=None)
    return out


@pytest.fixture(scope="module")
def stand(stand_dir):
    return json.loads((stand_dir / "summary.json").read_text())


def test_session_writes_its_outputs(stand_dir):
    out = stand_dir
    for name in ("emulator.npz", "runtime.npz", "summary.json", "path.png", "pitch.png", "velocity.png"):
        assert (out / name).stat().st_size > 0, name
    summary = json.loads((out / "summary.json").read_text())
    for key in ("scenario", "controller", "seed", "survived", "fall_time", "duration_s", "distance_m",
                "mean_forward_velocity", "commanded_forward_velocity", "max_tilt_deg", "steps", "lmpc_solve_us",
                "tsc_us", "deadline_misses", "rejected_packets", "qp_failures", "qp_relaxed", "estimation_error",
                "realtime_factor"):
        assert key in summary, key
    assert summary["exit_codes"] == {"sim": 0, "runtime": 0}


def test_stands_at_nominal_height(stand):
    assert stand["survived"]
    assert stand["duration_s"] == pytest.approx(4.0, abs=0.01)
    assert stand["max_base_height_deviation_m"] < 0.02
    assert stand["qp_failures"] == 0 and stand["qp_relaxed"] == 0 and stand["rejected_packets"] == 0
    assert stand["estimation_error"]["tilt_deg"] < 1.0


def test_walks_forward_at_the_commanded_velocity(tmp_path):
    summary = run_session("walk", CONTROLLER, out_dir=tmp_path, duration=7.0, plots=False, progress=None)
    assert summary["survived"]
    assert summary["commanded_forward_velocity"] == pytest.approx(0.5)
    assert summary["mean_forward_velocity"] == pytest.approx(0.5, rel=0.10)
    assert summary["steps"] >= 10


def test_walks_with_the_generated_tsc(tmp_path, monkeypatch):
    # The session hands the runtime the generated TSC's library as it does the LMPC's.
    monkeypatch.setenv(OVERRIDES_ENV, json.dumps(['tsc.implementation="generated"']))
    summary = run_session("walk", CONTROLLER, out_dir=tmp_path, duration=3.0, plots=False, progress=None)
    assert summary["survived"] and summary["qp_failures"] == 0, summary
    assert summary["steps"] >= 4
    with np.load(tmp_path / "runtime.npz") as log:
        meta = json.loads(str(log["meta"]))
        assert meta["tsc_implementation"] == "generated" and meta["tsc_solver"] == "daqp"
        assert (log["estimate/tsc_status"] == 1).all()  # DAQP's "optimal"


def test_recovers_from_the_papers_push(tmp_path):
    summary = run_session("push", CONTROLLER, out_dir=tmp_path, duration=4.5, progress=None)
    assert summary["survived"] and summary["fall"] is None, summary
    assert summary["steps"] >= 1
    assert summary["final_speed_mps"] < 0.15
    (push,) = summary["recovery"]
    assert push["start_s"] == pytest.approx(1.0) and push["duration_s"] == pytest.approx(0.2)
    assert 1 <= push["steps_to_rest"] <= push["touchdowns"] == summary["steps"]
    assert push["standing_within_2s"] and 0.0 < push["settle_time_s"] < 2.0
    assert 0.15 < push["final_stance_width_m"] < 0.45 and abs(push["final_stagger_m"]) < 0.1
    assert summary["velocity_tracking"] is None  # standing: nothing commanded
    assert (tmp_path / "recovery.png").stat().st_size > 0
    # Adaptive gait frequency, eq. (15): the push quickens the steps, inside K's range, and K
    # returns to its nominal 1 once the robot has come to rest.
    agf = load_config().gait.adaptive_frequency
    with np.load(tmp_path / "runtime.npz") as log:
        time, k = log["estimate/hw_time"], log["estimate/gait_frequency_scale"]
    assert agf.k_min - 1e-9 <= k.min() and k.max() <= agf.k_max + 1e-9
    assert k.max() > 1.3  # the push was felt
    assert abs(k[time > time[-1] - 0.5] - 1.0).max() < 0.05


def test_a_runtime_that_disarms_itself_reports_a_disarm_fall_with_its_time(tmp_path, monkeypatch):
    # A TSC that can never converge (the Python TSC with OSQP, 10 iterations to 1e-12): every QP
    # fails, and the node disarms at the 50th failure in a row, 0.1 s in at 500 Hz.
    monkeypatch.setenv(OVERRIDES_ENV, json.dumps(['tsc.implementation="python"', 'tsc.solver.backend="osqp"',
                                                  "tsc.solver.osqp.max_iter=10",
                                                  "tsc.solver.osqp.eps_abs=1e-12", "tsc.solver.osqp.eps_rel=1e-12"]))
    summary = run_session("stand", CONTROLLER, out_dir=tmp_path, duration=2.0, plots=False, progress=None)
    assert not summary["survived"]
    assert summary["fall"] == {"time": pytest.approx(0.098), "kind": "disarm",
                               "reason": "disarm: 50 TSC failures in a row"}
    assert summary["fall_time"] == summary["fall"]["time"]
    with np.load(tmp_path / "runtime.npz") as log:
        assert (log["estimate/tsc_status"] == 7).all() and log["estimate/tsc_failed"].all()  # OSQP_MAX_ITER_REACHED
        assert json.loads(str(log["meta"]))["tsc_solver"] == "osqp"


def test_a_session_on_uneven_terrain_reports_the_slope_estimates_and_plots_them(tmp_path):
    summary = run_session("wavefield", CONTROLLER, out_dir=tmp_path, duration=6.0, progress=None)
    assert summary["survived"], summary
    terrain = summary["terrain"]
    assert terrain["touchdowns"] >= 15
    assert terrain["slope_error_deg"]["rms"] < 0.5 and terrain["slope_error_deg"]["max"] < 1.0, terrain
    assert 0.0 < terrain["largest_amplitude_crossed_m"] < 0.05  # on the amplitude ramp
    assert (tmp_path / "terrain.png").stat().st_size > 0


def test_a_flat_session_has_no_terrain_block(stand_dir):
    assert "terrain" not in json.loads((stand_dir / "summary.json").read_text())
    assert not (stand_dir / "terrain.png").exists()


def test_a_cpu_the_process_does_not_have_is_refused():
    with pytest.raises(ConfigError, match="--cpu: CPU 4096 is not available to this process"):
        pin_to_cpu(4096)
