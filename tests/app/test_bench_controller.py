"""`stepmpc bench controller` on a short walk: with the LMPC it reports both configurations, the
lockstep one (the LMPC inside the re-planning ticks) and the realtime runtime's (the LMPC on its
worker thread), and its tick counts add up (no timing is asserted)."""

import json

from stepmpc.app.cli import main

SECONDS = 1.5
TICKS = 750  # SECONDS at the 500 Hz tick


def bench(capsys, *args) -> dict:
    assert main(["bench", "controller", "--seconds", str(SECONDS), *args]) == 0
    return json.loads(capsys.readouterr().out)


def test_the_lmpc_is_benched_inside_the_tick_and_on_its_worker_thread(capsys):
    out = bench(capsys, "--strategy", "lmpc")
    assert out["strategy"] == "lmpc" and out["cpus"] and out["tick_period_us"] == 2000.0
    lockstep, worker = out["lockstep"], out["lmpc_thread"]
    assert lockstep["lmpc_thread"] is False and worker["lmpc_thread"] is True
    for run in (lockstep, worker):
        assert run["fall"] is None and run["qp_failures"] == 0 and run["lmpc_failures"] == 0, run
        assert run["controller_step"]["count"] == run["tsc"]["count"] == TICKS
        assert run["lmpc"]["count"] > 10  # re-plans every 20 ms once walking
    # In lockstep every solve is inside a tick: the other ticks are the step without the LMPC.
    assert lockstep["controller_step_without_lmpc"]["count"] == TICKS - lockstep["lmpc"]["count"]
    # On the worker every tick is either during a solve or outside all of them.
    during, outside = worker["controller_step_during_solve"]["count"], worker["controller_step_outside_solve"]["count"]
    assert during + outside == TICKS and during >= worker["lmpc"]["count"]
    for run in (lockstep, worker):  # the work after each tick's command, and each solve's time in C
        assert run["after_step"]["count"] == TICKS and run["lmpc_c"]["count"] == run["lmpc"]["count"]
    # The headline: the realtime configuration's figures, repeated.
    assert out["realtime_tick"]["controller_step"] == {
        key: worker["controller_step"][key] for key in ("median_us", "p99_us")}
    assert out["realtime_tick"]["outside_solve"]["p99_us"] == worker["controller_step_outside_solve"]["p99_us"]


def test_a_capture_point_strategy_has_only_the_lockstep_run(capsys):
    out = bench(capsys, "--strategy", "cp-bounded")
    assert set(out) == {"scenario", "strategy", "cpus", "tick_period_us", "lockstep"}
    assert out["lockstep"]["lmpc"] == {"count": 0} and out["lockstep"]["controller_step"]["count"] == TICKS
