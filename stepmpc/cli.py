"""The `stepmpc` command.

Each package contributes its subcommands through a `register(subparsers)` function in its own
`cli` module, listed in COMMAND_MODULES; this module only dispatches. A command's handler takes
the parsed arguments and returns the process exit code.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import signal
import sys

from .config import ConfigError

COMMAND_MODULES = [
    "stepmpc.commands",
    "stepmpc.codegen.cli",
    "stepmpc.sim.cli",
    "stepmpc.runtime.cli",
    "stepmpc.session",
    "stepmpc.experiments.cli",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stepmpc",
        description="Humanoid walking with footstep adaptation via linear MPC (Ding et al. 2022).",
    )
    parser.add_argument("--config", metavar="DIR", default=None,
                        help="configuration directory (default: $STEPMPC_CONFIG or the repository's config/)")
    parser.add_argument("--set", metavar="SECTION.KEY=VALUE", action="append", default=[], dest="overrides",
                        help="override a configuration value (TOML syntax, repeatable), e.g. "
                             "--set gait.adaptive_frequency.enabled=false; processes a session starts inherit it")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module_name in COMMAND_MODULES:
        importlib.import_module(module_name).register(subparsers)
    return parser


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


def bench_subparsers(subparsers: argparse._SubParsersAction) -> argparse._SubParsersAction:
    """The `bench` command group's subparsers, created by whichever module asks first, so that
    several packages can each add `bench <name>` without conflicting."""
    group = getattr(subparsers, "_stepmpc_bench", None)
    if group is None:
        bench = subparsers.add_parser("bench", help="benchmarks (not tests): timings as JSON")
        group = bench.add_subparsers(dest="bench_command", metavar="BENCHMARK", required=True)
        subparsers._stepmpc_bench = group
    return group


def main(argv: list[str] | None = None) -> int:
    if hasattr(signal, "SIGPIPE"):
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)  # `stepmpc ... | head` ends quietly
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.overrides:
            from .config import OVERRIDES_ENV, active_overrides, parse_override

            for text in args.overrides:
                parse_override(text)
            os.environ[OVERRIDES_ENV] = json.dumps(active_overrides() + args.overrides)
        return int(args.func(args) or 0)
    except ConfigError as err:
        print(f"stepmpc: configuration error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("stepmpc: interrupted", file=sys.stderr)
        return 130


def print_json(obj) -> None:
    """Print one JSON object on stdout (the machine-readable output of every --json command)."""
    print(json.dumps(obj, indent=2, sort_keys=False))


if __name__ == "__main__":
    sys.exit(main())
