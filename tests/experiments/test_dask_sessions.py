"""Real sessions (two processes over Zenoh on a worker's loopback) through Dask, shortened: a
two-job push grid on a local cluster of two workers, and `stepmpc experiment push-sweep
--scheduler` on a scheduler and workers this test starts on loopback (`dask scheduler`, `dask
worker`), each give the results of the same jobs run directly in this process; a worker whose
configuration differs is refused with one line."""

import json
import os
import subprocess
import sys
import time

import pytest
from test_experiments_closed_loop import quick_base

from stepmpc.app.cli import main
from stepmpc.experiments.campaign import result_path, run_campaign
from stepmpc.experiments.jobs import push_job, run_push_job

SIM_S = 0.8           # s simulated: the push at 0.3 s and half a second after it
IMPULSES = (5.0, 10.0)  # N s, to the left
START_S = 60.0        # s for test-started Dask processes to come up on a loaded machine
MACHINE_FIGURES = {"realtime_factor"}  # the only figure of the machine, not of the robot


def robot_figures(results):
    """The results without MACHINE_FIGURES, as stored (JSON: a tuple reads back as a list)."""
    stored = json.loads(json.dumps(results))
    return {key: {k: v for k, v in result.items() if k not in MACHINE_FIGURES} for key, result in stored.items()}


@pytest.fixture(scope="module")
def grid(tmp_path_factory):
    """The jobs, their base scenario and their results run directly, one after the other here."""
    root = tmp_path_factory.mktemp("dask-sessions")
    base = quick_base(root / "base.toml", 0.3)
    jobs = [push_job("lmpc", "left", impulse, "on", 0, base, SIM_S, None, []) for impulse in IMPULSES]
    with pytest.MonkeyPatch.context() as patch:  # a job sets the session's overrides in the environment
        patch.setenv("STEPMPC_SET", "[]")
        direct = {job.key: run_push_job(job, root / "direct") for job in jobs}
    assert all("error" not in result for result in direct.values()), direct
    return root, base, jobs, direct


def test_a_local_cluster_of_two_workers_gives_the_direct_results(grid):
    root, _, jobs, direct = grid
    out = root / "local"
    results = run_campaign(jobs, run_push_job, out, processes=2, progress=None)
    assert robot_figures(results) == robot_figures(direct)
    for job in jobs:  # the session's files are in the campaign's directory, as with the process pool
        assert (out / "sessions" / job.key / "emulator.npz").stat().st_size > 10_000


def _dask(*args, env=None, log):
    return subprocess.Popen([sys.executable, "-m", "dask", *args], stdout=log, stderr=subprocess.STDOUT,
                            env=env)


def _wait_for(path, what):
    deadline = time.monotonic() + START_S
    while not path.exists():
        assert time.monotonic() < deadline, f"{what} did not start within {START_S:g} s"
        time.sleep(0.2)


@pytest.fixture
def scheduler(tmp_path):
    """`start(workers, env)`: a `dask scheduler` on loopback and `dask worker`s of one thread
    each (in environment `env`, default this one's); returns the scheduler's address once every
    worker has joined. Every process started is stopped after the test."""
    from distributed import Client

    started = []
    log = open(tmp_path / "dask.log", "w")

    def start(workers: int, env=None) -> str:
        file = tmp_path / f"scheduler-{len(started)}.json"
        started.append(_dask("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                             "--scheduler-file", str(file), log=log))
        _wait_for(file, "dask scheduler")
        started.append(_dask("worker", "--scheduler-file", str(file), "--nworkers", str(workers), "--nthreads", "1",
                             "--no-dashboard", "--host", "127.0.0.1", env=env, log=log))
        address = json.loads(file.read_text())["address"]
        with Client(address, timeout=START_S) as client:
            client.wait_for_workers(workers, timeout=START_S)
        return address

    yield start
    for process in reversed(started):  # the workers first, each stopped before the scheduler goes
        process.terminate()
        try:
            process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
    log.close()


def sweep_argv(out, base, address):
    return ["experiment", "push-sweep", "--scheduler", address, "--controllers", "lmpc",
            "--impulses", ",".join(f"{j:g}" for j in IMPULSES), "--directions", "left", "--seeds", "0",
            "--base", str(base), "--sim-duration", str(SIM_S), "--no-clips", "--quiet", "--out", str(out)]


def test_push_sweep_on_a_scheduler_given_by_address_gives_the_direct_results(grid, scheduler, capsys):
    root, base, jobs, direct = grid
    address = scheduler(workers=2)
    out = root / "scheduler"
    assert main(sweep_argv(out, base, address)) == 0
    assert "| lmpc AGF on |" in capsys.readouterr().out
    results = {job.key: json.loads(result_path(out, job.key).read_text())["result"] for job in jobs}
    assert robot_figures(results) == robot_figures(direct)


def test_a_worker_with_another_configuration_is_refused(grid, scheduler, config_copy, tmp_path):
    root, base, jobs, _ = grid
    other = config_copy({"gait.toml": {"stance_duration": lambda t: t * 1.1}})
    address = scheduler(workers=1, env={**os.environ, "STEPMPC_CONFIG": str(other.directory)})
    with pytest.raises(SystemExit) as refused:
        main(sweep_argv(tmp_path / "refused", base, address))
    message = str(refused.value)
    assert message.startswith("stepmpc experiment push-sweep: worker tcp://127.0.0.1:") and "\n" not in message
    assert " refused: config " in message and "code" not in message
    assert not (tmp_path / "refused" / "results").exists()
