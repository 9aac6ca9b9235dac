"""Campaigns: many independent simulation jobs, run on Dask distributed, stored as they finish.

A campaign is a list of `Job`s, each pure data (a unique key and JSON parameters), and a worker
function `worker(job, out_dir) -> dict` (module-level, so that a Dask worker can import it) that
runs one job and returns its JSON-serialisable result. `run_campaign` sends every job not yet done
to a Dask cluster: a local one by default (one single-threaded worker process per core, started
for the campaign and stopped after it), or the running cluster whose scheduler is at `scheduler`
(e.g. tcp://HOST:8786). Results come back to this process as jobs finish and are written at once,
one file per job (`<out>/results/<key>.json`, atomically, with the code and configuration hashes
that made it), so an interrupted campaign resumes where it stopped: rerun it and the jobs with a
result are kept. Each worker process takes a pair
of its machine's CPUs for its sessions (`take_cpu_pair`).

Where a job's files go: a worker that sees the campaign's directory (the same machine, or a shared
file system: it finds this run's token in `<out>/campaign.json`) runs the job straight into it;
any other runs it in a scratch directory of its own and sends the files the job wrote back with
its result, to be unpacked into `<out>` here before the result is stored.

Failures are never dropped: an exception in the worker function is the job's result
(`{"error": "Type: message"}`), stored and counted as failed; a job whose worker died (crashed,
killed, its machine lost) is rerun by Dask on a worker still alive, and stored as an error once
its workers have died more than the scheduler's `distributed.scheduler.allowed-failures` (default
3) times. Dask blames a dead worker on every job it had been sent, so this process keeps no more
jobs in the cluster than it has worker threads: a worker is sent its next job once its last is
done, and a job is not blamed for a death it only queued behind. A rerun of the campaign runs
the failed jobs again.

Results from different code never mix: before any job runs, every worker must show this process's
code and configuration hashes (`environment`) and run one thread (a job sets process-wide
environment variables for its session: experiments.jobs.session_overrides); a worker that differs
is refused with a one-line CampaignError. Each job checks it again on the worker that runs it, so
that a worker joining the cluster later cannot mix its results in either.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import io
import itertools
import json
import logging
import os
import re
import secrets
import shutil
import signal
import sys
import tempfile
import threading
import time
import zipfile
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, TextIO

_KEY = re.compile(r"^[A-Za-z0-9_.+-]+$")
CAMPAIGN_FILE = "campaign.json"
CONNECT_TIMEOUT_S = 20.0   # to reach a scheduler given by address
WORKER_WAIT_S = 60.0       # for a scheduler's first worker
EVENT_TOPIC = "stepmpc-campaign"  # workers announce here each job they start (the progress bar's "running")


@dataclass(frozen=True)
class Job:
    """One unit of a campaign: `key` names its result file; `params` is JSON data."""

    key: str
    params: dict[str, Any]

    def __post_init__(self):
        if not _KEY.match(self.key):
            raise ValueError(f"job key {self.key!r} must be letters, digits and _.+- only")


class CampaignError(RuntimeError):
    """A campaign that cannot run (no scheduler, no worker, a worker of other code); one line."""


class EnvironmentMismatch(CampaignError):
    """A worker's code, configuration or thread count differs from the submitter's."""


def result_path(out_dir: Path, key: str) -> Path:
    return Path(out_dir) / "results" / f"{key}.json"


def _write_atomic(path: Path, obj: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".tmp{os.getpid()}")
    tmp.write_text(json.dumps(obj, indent=2, sort_keys=True))
    tmp.replace(path)


# The project's packages (pyproject.toml's package-dir), shortest name first: a file of a
# subpackage is named after it, the same in a checkout (core/, codegen/, ...) and an installed
# wheel (stepmpc/, stepmpc/codegen/, ...).
CODE_PACKAGES = ("stepmpc", "stepmpc.codegen", "stepmpc.runtime", "stepmpc.sim", "stepmpc.app", "stepmpc.experiments")
CODE_SUFFIXES = (".py", ".c", ".h")  # the Python and the C templates and sources that codegen uses


@functools.cache
def code_hash() -> str:
    """sha256 (16 hex digits) of the code this process runs: every Python and C file of the
    project's packages (names and contents) and the generated tree's manifest (the hash of each
    generated file). The same for a checkout and a wheel of one commit; computed once per
    process, for the code it has loaded."""
    from stepmpc.paths import MANIFEST, generated_dir

    files: dict[Path, str] = {}
    for package in CODE_PACKAGES:
        for directory in importlib.util.find_spec(package).submodule_search_locations:
            for folder, _, names in os.walk(directory, followlinks=True):  # a package may be a link
                for name in names:
                    path = Path(folder) / name
                    relative = path.relative_to(directory)
                    # stepmpc/data/ of a wheel: the configuration and generated tree, hashed apart
                    if path.suffix in CODE_SUFFIXES and "__pycache__" not in relative.parts \
                            and relative.parts[0] != "data":
                        files[path.resolve()] = f"{package}/{relative.as_posix()}"
    digest = hashlib.sha256()
    for path, name in sorted(files.items(), key=lambda item: item[1]):
        digest.update(name.encode() + b"\0" + path.read_bytes() + b"\0")
    digest.update(b"generated\0" + (generated_dir() / MANIFEST).read_bytes())
    return digest.hexdigest()[:16]


def config_hash(config_dir: str | None = None) -> str:
    """sha256 (16 hex digits) of every TOML file of the config directory (`config_dir`, else the
    one stepmpc.config finds), names and contents; 'missing <dir>' where there is none."""
    from stepmpc.config import config_dir as resolve

    directory = resolve(config_dir)
    if not directory.is_dir():
        return f"missing {directory}"
    digest = hashlib.sha256()
    for path in sorted(directory.rglob("*.toml")):
        digest.update(str(path.relative_to(directory)).encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


def environment(config_dir: str | None = None, threads: int = 1) -> dict[str, Any]:
    """What a worker must share with the submitter: code and configuration hashes, one thread;
    and, to name the code in a refusal, its version (experiments.manifest.code_version)."""
    return {"code": code_hash(), "version": _code_version(), "config": config_hash(config_dir), "threads": threads}


@functools.cache
def _code_version() -> str:
    from .manifest import code_version

    return code_version()


def _worker_environment(config_dir: str | None, dask_worker=None) -> dict[str, Any]:
    """`environment` of the Dask worker this runs on (`Client.run` passes `dask_worker`)."""
    if dask_worker is None:
        from distributed import get_worker

        dask_worker = get_worker()
    return environment(config_dir, dask_worker.state.nthreads)


def mismatch(worker: str, found: dict[str, Any], expected: dict[str, Any]) -> str | None:
    """One line on how worker `worker`'s environment differs from this one, or None."""
    differences = []
    if found["code"] != expected["code"]:
        differences.append(f"code {found['version']} {found['code']} (here {expected['version']} {expected['code']})")
    if found["config"] != expected["config"]:
        differences.append(f"config {found['config']} (here {expected['config']})")
    if found["threads"] != expected["threads"]:
        differences.append(f"{found['threads']} threads (start it with --nthreads 1)")
    if not differences:
        return None
    return f"worker {worker} refused: " + ", ".join(differences)


def pack_files(directory: Path) -> bytes:
    """Every file under `directory` as zip bytes (paths relative to it)."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_STORED) as archive:  # the logs are compressed .npz already
        for path in sorted(directory.rglob("*")):
            if path.is_file():
                archive.write(path, path.relative_to(directory).as_posix())
    return buffer.getvalue()


def unpack_files(files: bytes, out_dir: Path) -> None:
    """Write the files of `pack_files` under `out_dir`, replacing any of the same name."""
    with zipfile.ZipFile(io.BytesIO(files)) as archive:
        archive.extractall(out_dir)


def _sees_campaign(out_dir: Path, token: str) -> bool:
    """Whether this machine sees the submitter's campaign directory (this run's token in it)."""
    try:
        return json.loads((out_dir / CAMPAIGN_FILE).read_text()).get("token") == token
    except (OSError, ValueError):
        return False


def run_job(worker: Callable[[Job, Path], dict], job: Job, out_dir: Path, token: str) -> tuple[dict, bytes | None]:
    """Run `job` on this machine: into `out_dir` if it sees the campaign's directory, else into
    a scratch directory whose files come back zipped. An exception is the job's result."""
    def call(directory: Path) -> dict:
        try:
            return worker(job, directory)
        except Exception as err:  # a failed job is recorded, not fatal to the campaign
            return {"error": f"{type(err).__name__}: {err}"}

    if _sees_campaign(out_dir, token):
        return call(out_dir), None
    with tempfile.TemporaryDirectory(prefix=f"stepmpc-{job.key}-") as scratch:
        result = call(Path(scratch))
        return result, pack_files(Path(scratch))


def take_cpu_pair(cpus: list[int], slot_dir: Path) -> tuple[tuple[int, int], int] | None:
    """The CPU pair of the first free slot of this machine: slot i of n = len(cpus) is CPUs
    cpus[i] and cpus[(i + 1) % n], held by an exclusive lock on `slot_dir/slot-<i>.lock` for as
    long as the returned file descriptor stays open (the process lives). None if every slot is
    taken or there are fewer than two CPUs. Returns (pair, descriptor)."""
    import fcntl

    if len(cpus) < 2:
        return None
    slot_dir.mkdir(parents=True, exist_ok=True)
    for slot in range(len(cpus)):
        descriptor = os.open(slot_dir / f"slot-{slot}.lock", os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(descriptor)
            continue
        return (cpus[slot], cpus[(slot + 1) % len(cpus)]), descriptor
    return None


@functools.cache
def _worker_cpus() -> tuple[int, int] | None:
    """This worker process's CPU pair for its sessions (`take_cpu_pair` over the CPUs it may
    use), taken once: a session pins its emulator and runtime to the first two CPUs it may use
    (stepmpc.app.session), so without a pair each, the sessions of every worker of a machine
    would share its first two cores."""
    if not hasattr(os, "sched_getaffinity"):
        return None
    taken = take_cpu_pair(sorted(os.sched_getaffinity(0)), Path(tempfile.gettempdir()) / "stepmpc-cpu-slots")
    return None if taken is None else taken[0]  # the descriptor stays open: the slot is this process's


def _dask_task(job: Job, worker: Callable[[Job, Path], dict], out_dir: str, token: str,
               expected: dict[str, Any], config_dir: str | None) -> tuple[dict, bytes | None]:
    """A job as a Dask task: the environment checked, the start announced, the job run."""
    from distributed import get_worker

    dask_worker = get_worker()
    refused = mismatch(dask_worker.address, _worker_environment(config_dir, dask_worker), expected)
    if refused:
        raise EnvironmentMismatch(refused)
    cpus = _worker_cpus()
    if cpus is not None:  # on the thread that runs the job: what its session's processes inherit
        os.sched_setaffinity(0, cpus)
    dask_worker.log_event(EVENT_TOPIC, {"token": token, "key": job.key})
    return run_job(worker, job, Path(out_dir), token)


def dask_setup(worker: Any) -> None:
    """Dask's preload hook, run in each worker process of the local cluster as it starts
    (`LocalCluster(preload=[this module])`): Ctrl-C reaches every process of the terminal, and the
    submitter stops its workers itself, so a worker swallows it rather than print a traceback. A
    handler, not SIG_IGN: a session's processes, started later, keep the default and stop too."""
    signal.signal(signal.SIGINT, lambda number, frame: None)


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


class ProgressBar:
    """The campaign's progress: a bar redrawn in place on a terminal, a line per finished job
    elsewhere (a log file). Jobs done (with a result), failed (an error), running (started on a
    worker, not finished) and the time left at this run's rate so far."""

    WIDTH = 24

    def __init__(self, stream: TextIO | None, total: int, done: int, failed: int):
        self.stream, self.total, self.done, self.failed = stream, total, done, failed
        self.finished_before = done + failed
        self.running: set[str] = set()
        self.start = time.monotonic()
        self.lock = threading.Lock()
        self.in_place = stream is not None and stream.isatty()

    def started(self, key: str) -> None:
        with self.lock:
            self.running.add(key)
            if self.in_place:
                self.show()

    def finished(self, key: str, failed: bool) -> None:
        with self.lock:
            self.running.discard(key)
            self.failed += failed
            self.done += not failed
            self.show(key)

    def show(self, last_key: str | None = None) -> None:
        if self.stream is None:
            return
        finished = self.done + self.failed
        ran = finished - self.finished_before
        filled = round(self.WIDTH * finished / self.total) if self.total else self.WIDTH
        line = (f"[{'#' * filled}{'.' * (self.WIDTH - filled)}] {self.done}/{self.total} done, "
                f"{self.failed} failed, {len(self.running)} running")
        if ran and finished < self.total:
            line += f", about {_duration((time.monotonic() - self.start) / ran * (self.total - finished))} left"
        if last_key:
            line += f" (last: {last_key})"
        if self.in_place:  # one terminal row, or the carriage return would redraw only its last
            end = "\n" if finished == self.total else ""
            line = line[:shutil.get_terminal_size().columns - 1]
            print(f"\r\033[K{line}", end=end, file=self.stream, flush=True)
        else:
            print(line, file=self.stream, flush=True)

    def close(self) -> None:
        if self.in_place and self.done + self.failed < self.total:
            print(file=self.stream, flush=True)


@contextmanager
def _client(scheduler: str | None, processes: int | None, jobs: int) -> Iterator[Any]:
    """A Dask client: of the cluster at `scheduler`, else of a local cluster of `processes`
    single-threaded worker processes (default one per core; never more than `jobs`)."""
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError, ValueError) as err:
            raise CampaignError(f"cannot reach the Dask scheduler at {scheduler}: {err}") from None
        with client:
            yield client
        return
    workers = min(processes or os.cpu_count() or 1, jobs)
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=logging.CRITICAL, preload=[__name__]) as cluster, Client(cluster) as client:
        yield client


def _check_workers(client: Any, expected: dict[str, Any], config_dir: str | None) -> None:
    """Refuse (EnvironmentMismatch) a cluster with a worker whose environment differs."""
    try:
        client.wait_for_workers(1, timeout=WORKER_WAIT_S)
    except TimeoutError:
        raise CampaignError(f"no Dask worker joined the scheduler within {WORKER_WAIT_S:g} s") from None
    try:
        found = client.run(_worker_environment, config_dir)
    except Exception as err:  # e.g. a worker without stepmpc installed cannot even run the check
        raise CampaignError(f"a Dask worker cannot run the campaign's code: {type(err).__name__}: {err}") from None
    for address, environment_found in sorted(found.items()):
        refused = mismatch(address, environment_found, expected)
        if refused:
            raise EnvironmentMismatch(refused)


def run_campaign(jobs: Iterable[Job], worker: Callable[[Job, Path], dict], out_dir: Path,
                 processes: int | None = None, progress: TextIO | None = sys.stderr, *,
                 scheduler: str | None = None, config_dir: str | None = None) -> dict[str, dict]:
    """Run every job without a result in `out_dir` on Dask (module docstring): on a local
    cluster of `processes` workers (default one per core), or on the cluster whose scheduler is
    at `scheduler`; `config_dir` is the jobs' config directory (None: the default), whose hash
    every worker must share. Returns every result by key, those of earlier runs included.
    Raises CampaignError when the cluster cannot run the campaign."""
    from distributed import as_completed
    from distributed.client import FutureCancelledError
    from distributed.scheduler import KilledWorker

    jobs = list(jobs)
    keys = [job.key for job in jobs]
    if len(set(keys)) != len(keys):
        raise ValueError("job keys must be unique")
    out_dir = Path(out_dir).resolve()  # as the workers are to find it, whatever their directory
    token = secrets.token_hex(8)
    _write_atomic(out_dir / CAMPAIGN_FILE,
                  {"token": token, "jobs": [{"key": j.key, "params": j.params} for j in jobs]})
    results: dict[str, dict] = {}
    todo = []
    for job in jobs:
        path = result_path(out_dir, job.key)
        stored = json.loads(path.read_text())["result"] if path.exists() else None
        if stored is None or "error" in stored:
            todo.append(job)
        else:
            results[job.key] = stored
    bar = ProgressBar(progress, len(jobs), len(results), 0)
    if not todo:
        bar.show()
        return {key: results[key] for key in keys}

    def store(job: Job, result: dict, files: bytes | None) -> None:
        if files is not None:
            unpack_files(files, out_dir)
        _write_atomic(result_path(out_dir, job.key), {"job": job.params, "result": result, "code": code})
        results[job.key] = result
        bar.finished(job.key, "error" in result)

    expected = environment(config_dir)
    code = {name: expected[name] for name in ("code", "version", "config")}  # what made each result
    with _client(scheduler, processes, len(todo)) as client:
        _check_workers(client, expected, config_dir)
        bar.show()
        by_task = {f"{job.key}-{token}": job for job in todo}  # unique on a shared scheduler

        def started(event: tuple[float, dict]) -> None:
            _, announced = event
            if announced["token"] == token:
                bar.started(announced["key"])

        client.subscribe_topic(EVENT_TOPIC, started)
        waiting = iter(by_task.items())
        finished = as_completed()

        def send_while_threads_free() -> None:
            """Jobs for the worker threads free now (workers come and go), and always one when
            none is out: the loop below ends when none is, and a job waits for a worker to join."""
            in_flight = finished.count()
            room = max(sum(client.nthreads().values()) - in_flight, 0 if in_flight else 1)
            for task, job in itertools.islice(waiting, room):
                finished.add(client.submit(_dask_task, job, worker, str(out_dir), token, expected, config_dir,
                                           key=task, pure=False))

        send_while_threads_free()
        try:
            for future in finished:
                job = by_task[future.key]
                try:
                    result, files = future.result()
                except EnvironmentMismatch:
                    raise
                except KilledWorker as err:
                    result, files = {"error": f"KilledWorker: {err}"}, None
                except FutureCancelledError as err:
                    raise CampaignError(f"the Dask cluster dropped job {job.key} ({err}); rerun the command "
                                        "to resume (finished jobs are kept)") from None
                except Exception as err:  # the task itself failed on the worker (e.g. its result did not pickle)
                    result, files = {"error": f"{type(err).__name__}: {err}"}, None
                store(job, result, files)
                send_while_threads_free()
        finally:
            client.unsubscribe_topic(EVENT_TOPIC)
            bar.close()
    return {key: results[key] for key in keys}
