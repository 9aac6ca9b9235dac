"""Command-line helpers shared by every package's commands (each package's `cli` module
registers its subcommands with the `stepmpc` command of `stepmpc.app.cli`; none imports it).
"""

from __future__ import annotations

import argparse
import atexit
import json
import os

from .config import ConfigError


def add_cpu_argument(parser: argparse.ArgumentParser) -> None:
    """`--cpu N`: run the process on one CPU (see `pin_to_cpu`)."""
    parser.add_argument("--cpu", type=int, default=None, metavar="N",
                        help="run on CPU N only (Linux affinity, threads included; default: any)")


def pin_to_cpu(cpu: int | None) -> None:
    """Restrict this process, and the threads it starts later, to CPU `cpu` (None: leave it).
    A realtime process that the scheduler moves between cores starts each tick on cold caches;
    on a robot computer the controller gets a core of its own the same way."""
    if cpu is None:
        return
    if not hasattr(os, "sched_setaffinity"):
        raise ConfigError("command line", "--cpu", "CPU affinity is not available on this platform")
    allowed = sorted(os.sched_getaffinity(0))
    if cpu not in allowed:
        raise ConfigError("command line", "--cpu", f"CPU {cpu} is not available to this process (allowed: {allowed})")
    os.sched_setaffinity(0, {cpu})


def check_seed(seed: int, flag: str = "--seed") -> int:
    """A noise seed given on the command line: an integer >= 0 (NumPy's generators take no other)."""
    if seed < 0:
        raise ConfigError("command line", flag, f"must be >= 0 (got {seed})")
    return seed


def bench_subparsers(subparsers: argparse._SubParsersAction) -> argparse._SubParsersAction:
    """The `bench` command group's subparsers, created by whichever module asks first, so that
    several packages can each add `bench <name>` without conflicting."""
    group = getattr(subparsers, "_stepmpc_bench", None)
    if group is None:
        bench = subparsers.add_parser("bench", help="benchmarks (not tests): timings as JSON")
        group = bench.add_subparsers(dest="bench_command", metavar="BENCHMARK", required=True)
        subparsers._stepmpc_bench = group
    return group


def print_json(obj) -> None:
    """Print one JSON object on stdout (the machine-readable output of every --json command)."""
    print(json.dumps(obj, indent=2, sort_keys=False))


LIVE_WEB_PORT, LIVE_GRPC_PORT = 9090, 9876  # the live view's page and data stream (`stepmpc live`)


def live_view_url(web_port: int = LIVE_WEB_PORT, grpc_port: int = LIVE_GRPC_PORT) -> str:
    """The address of the web viewer that `stepmpc live` or `stepmpc view` serves."""
    return f"http://127.0.0.1:{web_port}/?url=rerun%2Bhttp://127.0.0.1:{grpc_port}/proxy"


class LiveView:
    """`stepmpc live` in a process of its own (it adds nothing to the tick of the emulator or the
    runtime), following an emulator: `start(endpoint)` once the emulator listens there, `hold()`
    once the run is over (the view still shows all of it) until Ctrl-C; leaving the `with` block
    stops it. Its output goes to `stream`."""

    def __init__(self, config_dir: str | None, scenario: str, stream):
        self.config_dir, self.scenario, self.stream = config_dir, scenario, stream
        self.process = None

    def __enter__(self) -> "LiveView":
        return self

    def start(self, endpoint: str) -> None:
        import subprocess
        import sys

        command = [sys.executable, "-m", "stepmpc.app.cli"] + (["--config", str(self.config_dir)] if self.config_dir else [])
        command += ["live", "--connect", endpoint.replace("0.0.0.0", "127.0.0.1"), "--scenario", self.scenario]
        self.process = subprocess.Popen(command, stdout=subprocess.DEVNULL)
        atexit.register(self.stop)  # also when the run ends in an error
        print(f"live view: {live_view_url()}", file=self.stream, flush=True)

    def hold(self) -> None:
        import signal

        if self.process is None:
            return
        print(f"live view still at {live_view_url()} (Ctrl-C to stop it)", file=self.stream, flush=True)
        # Ctrl-C and SIGTERM end the hold (whatever the run had them do, e.g. `stepmpc sim`'s request_stop).
        previous = {sig: signal.signal(sig, signal.default_int_handler) for sig in (signal.SIGINT, signal.SIGTERM)}
        try:
            self.process.wait()
        except KeyboardInterrupt:
            pass
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)

    def __exit__(self, *exc) -> None:
        self.stop()

    def stop(self) -> None:
        import signal
        import subprocess

        if self.process is not None and self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)  # `stepmpc live` ends on it as on Ctrl-C
            try:
                self.process.wait(10.0)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
