"""Commands `stepmpc bench lmpc`, `stepmpc bench controller`, `stepmpc bench loop` and `stepmpc
bench tsc`: the benchmarks that drive more than one package (the generated C against its Python
reference; the controller against the emulator; the whole stack in lockstep; the TSC's QPs of a
lockstep run through its solvers and a peer). `stepmpc bench link` is the
emulator's own (`stepmpc.sim.cli`). Benchmarks print figures; no test asserts a timing."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from stepmpc.commandline import add_cpu_argument, bench_subparsers, pin_to_cpu, print_json
from stepmpc.config import load_config


def register(subparsers: argparse._SubParsersAction) -> None:
    from stepmpc.runtime.stepping import STRATEGIES

    group = bench_subparsers(subparsers)
    lmpc = group.add_parser("lmpc", help="time the generated LMPC against references")
    lmpc.add_argument("--json", action="store_true", help="print one JSON object (the only output form)")
    lmpc.add_argument("--problems", type=int, default=1000, help="problems in the sequence (>= 1000)")
    lmpc.set_defaults(func=run_bench_lmpc)

    controller = group.add_parser(
        "controller", help="time the runtime node (estimator, gait, LMPC, TSC) against the in-process emulator")
    controller.add_argument("--scenario", default="walk", help="scenario name in config/scenarios (default: walk)")
    controller.add_argument("--seconds", type=float, default=10.0, help="simulated time, s (default: 10)")
    controller.add_argument("--strategy", choices=STRATEGIES, default="cp-bounded",
                            help="stepping strategy (lmpc: the walk twice, the LMPC inside the tick as in "
                                 "lockstep, then on its worker thread as in the realtime runtime)")
    controller.set_defaults(func=run_bench_controller)

    loop = group.add_parser(
        "loop", help="the whole stack in lockstep: real-time factor and the runtime's per-tick compute")
    loop.add_argument("--json", action="store_true", help="print one JSON object (the only output form)")
    loop.add_argument("--scenario", default="walk", metavar="NAME", help="scenario (default walk)")
    loop.add_argument("--controller", choices=STRATEGIES, default="lmpc", help="stepping strategy (default lmpc)")
    loop.add_argument("--seconds", type=float, default=8.0, help="simulated seconds (default 8)")
    loop.set_defaults(func=run_bench_loop)

    tsc = group.add_parser(
        "tsc", help="the TSC's QPs of short lockstep runs through OSQP, DAQP and proxsuite: time, accuracy, failures")
    tsc.add_argument("--json", action="store_true", help="print one JSON object (the only output form)")
    tsc.add_argument("--scenario", action="append", metavar="NAME", dest="scenarios",
                     help="a scenario to record (repeatable; default: walk and push)")
    tsc.add_argument("--seconds", type=float, default=6.0, help="simulated seconds of each scenario (default 6)")
    tsc.add_argument("--controller", choices=STRATEGIES, default="lmpc", help="stepping strategy (default lmpc)")
    add_cpu_argument(tsc)
    tsc.set_defaults(func=run_bench_tsc)


def run_bench_lmpc(args) -> int:
    from .bench_lmpc import run

    if args.problems < 1000:
        print("stepmpc bench lmpc: --problems must be >= 1000", file=sys.stderr)
        return 2
    print_json(run(load_config(args.config), args.problems))
    return 0


def run_bench_controller(args) -> int:
    from .bench_controller import run

    if not args.seconds > 0.0:
        print(f"stepmpc bench controller: --seconds must be > 0 (got {args.seconds})", file=sys.stderr)
        return 2
    print_json(run(load_config(args.config), args.scenario, args.seconds, args.strategy))
    return 0


def run_bench_loop(args) -> int:
    """`stepmpc bench loop`: one lockstep session, its real-time factor and compute figures."""
    import platform
    import tempfile

    from stepmpc.session_log import read_log

    from .session import run_session

    if not args.seconds > 0:
        print(f"stepmpc bench loop: --seconds must be > 0 (got {args.seconds})", file=sys.stderr)
        return 2
    hardware = load_config(args.config).hardware
    with tempfile.TemporaryDirectory() as out:
        summary = run_session(args.scenario, args.controller, out_dir=Path(out), duration=args.seconds,
                              config_dir=args.config, plots=False, progress=None)
        loop = read_log(Path(out) / "emulator.npz").meta.get("lockstep_loop")  # overlapped or serial
    print_json({
        "scenario": args.scenario, "controller": args.controller, "lockstep_loop": loop,
        "simulated_s": summary["duration_s"],
        "survived": summary["survived"], "realtime_factor": summary["realtime_factor"],
        "runtime_tick_us": summary["runtime_tick_us"], "tsc_us": summary["tsc_us"],
        "lmpc_solve_us": summary["lmpc_solve_us"], "tick_rate_hz": hardware.tick_rate,
        "tick_budget_us": 1e6 / hardware.tick_rate, "machine": f"{platform.machine()}, {os.cpu_count()} cores",
    })
    return 0


def run_bench_tsc(args) -> int:
    """`stepmpc bench tsc`: see `stepmpc.app.bench_tsc`."""
    from .bench_tsc import run

    if not args.seconds > 0:
        print(f"stepmpc bench tsc: --seconds must be > 0 (got {args.seconds})", file=sys.stderr)
        return 2
    pin_to_cpu(args.cpu)
    print_json(run(load_config(args.config), args.scenarios or ["walk", "push"], args.seconds, args.controller))
    return 0
