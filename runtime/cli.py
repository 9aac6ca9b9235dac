"""Command `stepmpc bench controller`: the controller's per-tick compute in a closed loop."""

from __future__ import annotations

import argparse
import sys

from stepmpc.cli import bench_subparsers, print_json
from stepmpc.config import load_config

from .stepping import STRATEGIES


def register(subparsers: argparse._SubParsersAction) -> None:
    bench = bench_subparsers(subparsers).add_parser(
        "controller", help="time Controller.step (estimator, gait, LMPC, TSC) against the emulator, lockstep")
    bench.add_argument("--scenario", default="walk", help="scenario name in config/scenarios (default: walk)")
    bench.add_argument("--seconds", type=float, default=10.0, help="simulated time, s (default: 10)")
    bench.add_argument("--strategy", choices=STRATEGIES, default="cp-bounded", help="stepping strategy")
    bench.set_defaults(func=run_bench)


def run_bench(args) -> int:
    from .bench import run

    if not args.seconds > 0.0:
        print(f"stepmpc bench controller: --seconds must be > 0 (got {args.seconds})", file=sys.stderr)
        return 2
    print_json(run(load_config(args.config), args.scenario, args.seconds, args.strategy))
    return 0
