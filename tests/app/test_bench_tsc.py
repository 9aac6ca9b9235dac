"""`stepmpc bench tsc` on a tiny recording (0.2 s of standing: 100 QPs): its JSON has the fields,
the figures are what they say (no timing is asserted)."""

import json
import sys

from stepmpc.app.cli import main
from stepmpc.config import OVERRIDES_ENV

SOLVER_FIELDS = {"settings", "time_us", "iterations", "failures", "torque_error_nm"}


def bench(capsys, *args) -> dict:
    assert main(["bench", "tsc", "--json", "--scenario", "push", *args]) == 0
    return json.loads(capsys.readouterr().out)


def test_the_bench_replays_a_tiny_recording_through_every_solver(capsys):
    out = bench(capsys, "--seconds", "0.2", "--controller", "cp-bounded")
    assert out["qp"] == {"n": 36, "m": 58}
    (run,) = out["runs"]
    assert run["scenario"] == "push" and run["qps"] == 100 and run["fall"] is None and run["loop_failures"] == 0
    reference = out["reference"]
    assert reference["failed_check"] == 0 and reference["infeasible"] == 0
    assert reference["kkt_max"]["stationarity_rel"] < 1e-9 and reference["kkt_max"]["violation"] < 1e-8
    solvers = out["solvers"]
    assert set(solvers) == {"osqp", "daqp", "proxsuite", "generated"}
    for name, figures in solvers.items():
        assert SOLVER_FIELDS <= set(figures), name
        assert figures["time_us"]["median"] > 0 and figures["iterations"]["median"] >= 1, name
        assert set(figures["torque_error_nm"]) == {"median", "p99", "max"}, name
        assert figures["failures"] == 0, name
    assert solvers[out["loop_solver"]]["replay_matches_loop"]  # the replay of the loop's own solver is the loop
    assert solvers["daqp"]["torque_error_nm"]["max"] < 1e-6  # DAQP is the reference's solver, at 1e-6 against 1e-10
    assert set(solvers["daqp"]["settings"]) == {"max_iter", "primal_tol"}  # the configured [solver.daqp]
    generated = solvers["generated"]  # DAQP in C on the loop's states: the reference's solution too
    assert generated["torque_error_nm"]["max"] < 1e-6
    assert 0 < generated["c_time_us"]["median"] < generated["time_us"]["median"]


def test_without_proxsuite_the_bench_says_so_and_runs_the_others(capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "proxsuite", None)  # `import proxsuite` raises ImportError
    solvers = bench(capsys, "--seconds", "0.05", "--controller", "cp-bounded")["solvers"]
    assert "proxsuite is not installed" in solvers["proxsuite"]["skipped"]
    assert SOLVER_FIELDS <= set(solvers["osqp"]) and SOLVER_FIELDS <= set(solvers["daqp"])


def test_the_bench_records_the_python_tsc_when_the_generated_one_is_configured(capsys, monkeypatch):
    monkeypatch.setenv(OVERRIDES_ENV, json.dumps(['tsc.implementation="generated"']))
    out = bench(capsys, "--seconds", "0.05", "--controller", "cp-bounded")
    assert out["runs"][0]["qps"] == 25 and out["runs"][0]["loop_failures"] == 0
    assert out["solvers"]["generated"]["failures"] == 0
