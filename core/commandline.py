"""Command-line helpers shared by every package's commands (each package's `cli` module
registers its subcommands with the `stepmpc` command of `stepmpc.app.cli`; none imports it).
"""

from __future__ import annotations

import argparse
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
