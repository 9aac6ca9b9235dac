"""Campaigns: many independent simulation jobs, run in a local process pool, resumable.

A campaign is a list of `Job`s, each pure data (a unique key and JSON parameters), and a worker
function `worker(job, out_dir) -> dict` that runs one job and returns its JSON-serialisable
result. Results are written one file per job (`<out>/results/<key>.json`, atomically), so an
interrupted campaign resumes where it stopped, and a campaign can be spread over several machines
by giving each a shard (`shard=(i, n)`) of the same job list and gathering the result files.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, TextIO

_KEY = re.compile(r"^[A-Za-z0-9_.+-]+$")


@dataclass(frozen=True)
class Job:
    """One unit of a campaign: `key` names its result file; `params` is JSON data."""

    key: str
    params: dict[str, Any]

    def __post_init__(self):
        if not _KEY.match(self.key):
            raise ValueError(f"job key {self.key!r} must be letters, digits and _.+- only")


def result_path(out_dir: Path, key: str) -> Path:
    return Path(out_dir) / "results" / f"{key}.json"


def _write_atomic(path: Path, obj: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".tmp{os.getpid()}")
    tmp.write_text(json.dumps(obj, indent=2, sort_keys=True))
    tmp.replace(path)


def _run_one(args: tuple[Callable, Job, Path]) -> tuple[str, dict]:
    worker, job, out_dir = args
    try:
        result = worker(job, out_dir)
    except Exception as err:  # a failed job is recorded, not fatal to the campaign
        result = {"error": f"{type(err).__name__}: {err}"}
    _write_atomic(result_path(out_dir, job.key), {"job": job.params, "result": result})
    return job.key, result


def select_shard(jobs: list[Job], shard: tuple[int, int] | None) -> list[Job]:
    """Jobs of shard i of n (0 <= i < n), by position in the job list."""
    if shard is None:
        return jobs
    index, count = shard
    if not 0 <= index < count:
        raise ValueError(f"shard {index}/{count}: need 0 <= index < count")
    return [job for position, job in enumerate(jobs) if position % count == index]


def run_campaign(jobs: Iterable[Job], worker: Callable[[Job, Path], dict], out_dir: Path,
                 processes: int | None = None, shard: tuple[int, int] | None = None,
                 progress: TextIO | None = sys.stderr) -> dict[str, dict]:
    """Run every job not yet done in `out_dir`, `processes` at a time (default: one per core),
    and return all results by key (including those found from an earlier run)."""
    jobs = select_shard(list(jobs), shard)
    keys = [job.key for job in jobs]
    if len(set(keys)) != len(keys):
        raise ValueError("job keys must be unique")
    out_dir = Path(out_dir)
    _write_atomic(out_dir / "campaign.json", {"jobs": [{"key": j.key, "params": j.params} for j in jobs]})
    results: dict[str, dict] = {}
    todo = []
    for job in jobs:
        path = result_path(out_dir, job.key)
        if path.exists():
            results[job.key] = json.loads(path.read_text())["result"]
        else:
            todo.append(job)
    start, done_before = time.monotonic(), len(results)

    def report(last_key: str | None) -> None:
        if progress is None:
            return
        done = len(results)
        ran = done - done_before
        elapsed = time.monotonic() - start
        eta = f", about {elapsed / ran * (len(jobs) - done):.0f} s left" if ran else ""
        tail = f" (last: {last_key})" if last_key else ""
        print(f"[{done}/{len(jobs)}] jobs done{eta}{tail}", file=progress, flush=True)

    report(None)
    if todo:
        processes = processes or os.cpu_count() or 1
        # spawn, not fork: physics engines and Zenoh sessions do not survive a fork.
        context = multiprocessing.get_context("spawn")
        with context.Pool(min(processes, len(todo))) as pool:
            for key, result in pool.imap_unordered(_run_one, [(worker, job, out_dir) for job in todo]):
                results[key] = result
                report(key)
    return {key: results[key] for key in keys}
