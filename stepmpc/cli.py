"""The `stepmpc` command.

Each package contributes its subcommands through a `register(subparsers)` function in its own
`cli` module, listed in COMMAND_MODULES; this module only dispatches. A command's handler takes
the parsed arguments and returns the process exit code.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys

from .config import ConfigError

COMMAND_MODULES = [
    "stepmpc.commands",
    "stepmpc.codegen.cli",
    "stepmpc.sim.cli",
    "stepmpc.runtime.cli",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stepmpc",
        description="Humanoid walking with footstep adaptation via linear MPC (Ding et al. 2022).",
    )
    parser.add_argument("--config", metavar="DIR", default=None,
                        help="configuration directory (default: $STEPMPC_CONFIG or the repository's config/)")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module_name in COMMAND_MODULES:
        importlib.import_module(module_name).register(subparsers)
    return parser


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
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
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
