"""The campaign runner on Dask with cheap worker functions: every job once, the same results as
running the jobs directly, results on disk, resume, a killed worker's job rerun, a job that
keeps killing its workers reported, a worker of other settings refused, a job's files shipped
back from a worker that does not see the campaign's directory. (Real sessions through a cluster:
test_dask_sessions.py.)"""

import io
import json
import os
import signal
from pathlib import Path

import dask
import pytest

from stepmpc.experiments.campaign import (CAMPAIGN_FILE, EnvironmentMismatch, Job, ProgressBar, environment,
                                          mismatch, result_path, run_campaign, run_job, take_cpu_pair,
                                          unpack_files)


def square(job, out_dir):
    if job.params["x"] < 0:
        raise ValueError("negative")
    return {"y": job.params["x"] ** 2, "pid": os.getpid()}


def square_once(job, out_dir):
    """`square`, counting its runs in out_dir/runs/<key> (one file per run)."""
    runs = Path(out_dir) / "runs" / job.key
    runs.mkdir(parents=True, exist_ok=True)
    (runs / str(len(list(runs.iterdir())))).touch()
    return square(job, out_dir)


def killed_once(job, out_dir):
    """Kills its own worker process (SIGKILL, mid-job) the first time it runs, then squares."""
    marker = Path(out_dir) / f"{job.key}.killed"
    if not marker.exists():
        marker.write_text("the first run's worker was killed")
        os.kill(os.getpid(), signal.SIGKILL)
    return square(job, out_dir)


def always_killed(job, out_dir):
    os.kill(os.getpid(), signal.SIGKILL)


def writes_a_file(job, out_dir):
    path = Path(out_dir) / "sessions" / job.key / "log.txt"
    path.parent.mkdir(parents=True)
    path.write_text(f"x = {job.params['x']}")
    return {"y": job.params["x"]}


def without_pid(results):
    return {key: {k: v for k, v in result.items() if k != "pid"} for key, result in results.items()}


def test_two_workers_give_the_results_of_the_jobs_run_directly(tmp_path):
    jobs = [Job(f"x{i}", {"x": i}) for i in range(6)]
    direct = {job.key: square(job, tmp_path / "direct") for job in jobs}
    results = run_campaign(jobs, square, tmp_path / "cluster", processes=2, progress=None)
    assert list(results) == [job.key for job in jobs]
    assert without_pid(results) == without_pid(direct)
    assert len({r["pid"] for r in results.values()} | {os.getpid()}) == 3  # two worker processes, not this one
    stored = json.loads(result_path(tmp_path / "cluster", "x3").read_text())
    assert stored["job"] == {"x": 3} and stored["result"] == results["x3"]
    assert stored["code"] == {name: environment()[name] for name in ("code", "version", "config")}


def test_resume_keeps_finished_jobs_and_reruns_failed_ones(tmp_path):
    jobs = [Job("bad", {"x": -1}), Job("good", {"x": 2})]
    first = run_campaign(jobs, square_once, tmp_path, processes=1, progress=None)
    assert "ValueError: negative" in first["bad"]["error"]  # a failed job is recorded, not fatal
    assert json.loads(result_path(tmp_path, "bad").read_text())["result"] == first["bad"]
    again = run_campaign(jobs, square_once, tmp_path, processes=1, progress=None)
    assert again["good"] == first["good"] and "negative" in again["bad"]["error"]
    assert len(list((tmp_path / "runs" / "good").iterdir())) == 1  # kept
    assert len(list((tmp_path / "runs" / "bad").iterdir())) == 2   # run again


def test_a_killed_workers_job_is_rerun_and_no_result_is_lost(tmp_path):
    jobs = [Job(f"x{i}", {"x": i}) for i in range(4)]
    results = run_campaign(jobs, killed_once, tmp_path, processes=2, progress=None)
    assert without_pid(results) == {f"x{i}": {"y": i * i} for i in range(4)}
    assert all((tmp_path / f"x{i}.killed").exists() for i in range(4))  # every job's first worker died


def test_a_job_that_keeps_killing_its_workers_is_reported(tmp_path):
    jobs = [Job("deadly", {}), Job("fine", {"x": 3})]
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        results = run_campaign(jobs, always_killed, tmp_path, processes=1, progress=None)
    assert results["deadly"]["error"].startswith("KilledWorker")
    assert json.loads(result_path(tmp_path, "deadly").read_text())["result"] == results["deadly"]


def test_a_worker_with_several_threads_is_refused(tmp_path):
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None) as cluster:
        with pytest.raises(EnvironmentMismatch, match=r"refused: 2 threads \(start it with --nthreads 1\)"):
            run_campaign([Job("x", {"x": 1})], square, tmp_path, progress=None, scheduler=cluster.scheduler_address)
    assert not result_path(tmp_path, "x").exists()


def test_mismatch_names_every_difference():
    here = environment()
    assert mismatch("w", dict(here), here) is None
    other = {"code": "1" * 16, "version": "abc1234", "config": "0" * 16, "threads": 1}
    line = mismatch("tcp://10.0.0.2:4000", other, here)
    assert line == (f"worker tcp://10.0.0.2:4000 refused: code abc1234 {'1' * 16} (here {here['version']} "
                    f"{here['code']}), config {'0' * 16} (here {here['config']})")
    assert mismatch("w", {**here, "version": "another commit, the same files"}, here) is None


def test_a_job_run_off_the_campaigns_machine_ships_its_files_back(tmp_path):
    out = tmp_path / "submitter"
    (out / CAMPAIGN_FILE).parent.mkdir()
    (out / CAMPAIGN_FILE).write_text(json.dumps({"token": "this-run"}))
    job = Job("j", {"x": 7})
    result, files = run_job(writes_a_file, job, out, "this-run")
    assert (result, files) == ({"y": 7}, None) and (out / "sessions/j/log.txt").exists()  # saw it: wrote there
    (out / "sessions/j/log.txt").unlink()
    result, files = run_job(writes_a_file, job, out, "another-run")  # a worker that does not see the directory
    assert result == {"y": 7} and not (out / "sessions/j/log.txt").exists()
    unpack_files(files, out)
    assert (out / "sessions/j/log.txt").read_text() == "x = 7"


def test_workers_of_one_machine_take_cpu_pairs_of_their_own(tmp_path):
    first, second, third = (take_cpu_pair([0, 1, 2], tmp_path) for _ in range(3))
    assert (first[0], second[0], third[0]) == ((0, 1), (1, 2), (2, 0))
    assert take_cpu_pair([0, 1, 2], tmp_path) is None  # more workers than CPUs: left as they are
    os.close(second[1])  # its worker process ended
    again = take_cpu_pair([0, 1, 2], tmp_path)
    assert again[0] == (1, 2)
    for _, descriptor in (first, third, again):
        os.close(descriptor)
    assert take_cpu_pair([5], tmp_path) is None


def test_progress_shows_done_failed_running_and_time_left():
    stream = io.StringIO()
    bar = ProgressBar(stream, total=4, done=1, failed=0)
    bar.started("a")
    bar.started("b")
    bar.finished("a", failed=False)
    bar.finished("b", failed=True)
    lines = stream.getvalue().splitlines()
    assert lines[0].startswith("[" + "#" * 12 + "." * 12 + "] ") and " 2/4 done, 0 failed, 1 running, about " in lines[0]
    assert lines[0].endswith(" left (last: a)")
    assert " 2/4 done, 1 failed, 0 running, about " in lines[1]


def test_bad_job_keys_are_refused():
    with pytest.raises(ValueError, match="job key"):
        Job("a/b", {})
