"""Command `stepmpc runtime`: the controller process on the Zenoh link."""

from __future__ import annotations

import argparse
import json
import math

from stepmpc.commandline import add_cpu_argument, pin_to_cpu
from stepmpc.config import ConfigError, load_config
from stepmpc.messages import VelocityCommand


def register(subparsers: argparse._SubParsersAction) -> None:
    from .stepping import STRATEGIES

    runtime = subparsers.add_parser("runtime", help="run the walking controller against the hardware link")
    runtime.add_argument("--controller", choices=STRATEGIES, default="lmpc",
                         help="stepping strategy (default lmpc; cp-* are the paper's capture-point baselines)")
    runtime.add_argument("--connect", metavar="ENDPOINT", action="append", default=None,
                         help="Zenoh endpoint of the hardware, e.g. tcp/127.0.0.1:7447 (default: [link] connect)")
    runtime.add_argument("--forward", type=float, default=None, metavar="M_PER_S",
                         help="fixed forward velocity command, m/s (default: the command key)")
    runtime.add_argument("--lateral", type=float, default=0.0, metavar="M_PER_S",
                         help="with --forward: lateral velocity, m/s, positive left")
    runtime.add_argument("--yaw-rate", type=float, default=0.0, metavar="RAD_PER_S",
                         help="with --forward: yaw rate, rad/s, positive counter-clockwise")
    runtime.add_argument("--scenario", metavar="NAME", default=None,
                         help="follow this scenario's velocity schedule at each packet's hardware time (name "
                         "or path; deterministic in lockstep; default: the command key)")
    runtime.add_argument("--log", metavar="PATH", default=None, help="runtime log (.npz; default: none)")
    runtime.add_argument("--lmpc-thread", action="store_true",
                         help="solve the LMPC on a worker thread beside the tick, as on the robot (for realtime "
                         "hardware; default: inside the tick, deterministic)")
    runtime.add_argument("--realtime", action="store_true",
                         help="run as a realtime process: [hardware.realtime] scheduling (SCHED_FIFO) and garbage "
                         "collection between ticks (for hardware paced by the wall clock; default: neither)")
    runtime.add_argument("--lmpc-library", metavar="PATH", default=None,
                         help="the LMPC's shared library (default: the one `stepmpc build` built from generated/)")
    runtime.add_argument("--tsc-library", metavar="PATH", default=None,
                         help="the generated TSC's shared library, with [tsc] implementation = \"generated\" "
                         "(default: the one `stepmpc build` built from generated/)")
    add_cpu_argument(runtime)
    runtime.set_defaults(func=run_runtime)


def fixed_velocity(args) -> VelocityCommand | None:
    """The velocity command fixed on the command line, or None to follow the command key."""
    if args.forward is None:
        if args.lateral or args.yaw_rate:
            raise ConfigError("command line", "--lateral/--yaw-rate", "need --forward (use --forward 0)")
        return None
    for flag, value in (("--forward", args.forward), ("--lateral", args.lateral), ("--yaw-rate", args.yaw_rate)):
        if not math.isfinite(value):
            raise ConfigError("command line", flag, f"must be finite (got {value})")
    return VelocityCommand(forward=args.forward, lateral=args.lateral, yaw_rate=args.yaw_rate)


def run_runtime(args) -> int:
    from stepmpc.config.scenario import load_scenario
    from stepmpc.hardware import scenario_velocity

    from .node import constant_velocity, serve

    config = load_config(args.config)
    fixed = fixed_velocity(args)
    if fixed is not None and args.scenario is not None:
        raise ConfigError("command line", "--scenario", "give either --forward or --scenario")
    if fixed is not None:
        velocity, source = constant_velocity(fixed), str(fixed)
    elif args.scenario is not None:
        velocity, source = scenario_velocity(load_scenario(args.scenario, args.config)), f"scenario {args.scenario}"
    else:
        velocity, source = None, "the command key"
    pin_to_cpu(args.cpu)
    print(f"stepmpc runtime: controller {args.controller}, velocity from {source}", flush=True)
    stats = serve(config, args.controller, args.connect, velocity, args.log, args.lmpc_thread, args.lmpc_library,
                  args.tsc_library, args.realtime)
    print(json.dumps({"answered": stats.answered, "rejected_packets": stats.rejected_packets,
                      "rearms": stats.rearms, "disarmed_unhealthy": stats.disarmed_unhealthy,
                      "unapplied_commands": stats.unapplied_commands, "end": stats.end}), flush=True)
    return 0 if stats.end == "stopped" else 1
