"""The campaign runner: every job once, results on disk, resume after interruption, shards."""

import json

import pytest

from stepmpc.experiments.campaign import Job, result_path, run_campaign, select_shard


def square(job, out_dir):
    if job.params["x"] < 0:
        raise ValueError("negative")
    return {"y": job.params["x"] ** 2}


def test_runs_every_job_and_writes_results(tmp_path):
    jobs = [Job(f"x{i}", {"x": i}) for i in range(5)]
    results = run_campaign(jobs, square, tmp_path, processes=2, progress=None)
    assert [r["y"] for r in results.values()] == [0, 1, 4, 9, 16]
    assert json.loads(result_path(tmp_path, "x3").read_text())["result"] == {"y": 9}


def test_resumes_without_rerunning_finished_jobs(tmp_path):
    jobs = [Job(f"x{i}", {"x": i}) for i in range(3)]
    path = result_path(tmp_path, "x1")
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps({"job": {"x": 1}, "result": {"y": "from an earlier run"}}))
    results = run_campaign(jobs, square, tmp_path, processes=1, progress=None)
    assert results["x1"] == {"y": "from an earlier run"}
    assert results["x2"] == {"y": 4}


def test_a_failing_job_is_recorded_not_fatal(tmp_path):
    results = run_campaign([Job("bad", {"x": -1}), Job("good", {"x": 2})], square, tmp_path, 1, progress=None)
    assert "negative" in results["bad"]["error"]
    assert results["good"] == {"y": 4}


def test_shards_partition_the_jobs():
    jobs = [Job(f"j{i}", {}) for i in range(7)]
    shards = [select_shard(jobs, (i, 3)) for i in range(3)]
    assert sorted(j.key for s in shards for j in s) == sorted(j.key for j in jobs)
    with pytest.raises(ValueError, match="shard"):
        select_shard(jobs, (3, 3))


def test_bad_job_keys_are_refused():
    with pytest.raises(ValueError, match="job key"):
        Job("a/b", {})
