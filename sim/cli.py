"""Commands `stepmpc sim`, `stepmpc router`, `stepmpc bench link` and `stepmpc rotor-inertia`."""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import sys
import time

from stepmpc.commandline import LiveView, add_cpu_argument, bench_subparsers, check_seed, pin_to_cpu, print_json
from stepmpc.config import ConfigError, load_config
from stepmpc.realtime import RealtimeProcess


def register(subparsers: argparse._SubParsersAction) -> None:
    sim = subparsers.add_parser("sim", help="run the hardware emulator on the Zenoh link")
    sim.add_argument("--scenario", required=True, metavar="NAME",
                     help="config/scenarios/NAME.toml, or a path to a scenario TOML")
    sim.add_argument("--gui", action="store_true", help="open a PyBullet window")
    sim.add_argument("--realtime", action="store_true",
                     help="pace by the wall clock, as a realtime process ([hardware.realtime]; default: lockstep)")
    sim.add_argument("--seed", type=int, default=0, help="seed of every noise source (default 0)")
    sim.add_argument("--log", metavar="PATH", default=None,
                     help="session log (.npz; default sessions/SCENARIO-seedSEED-TIMING.npz)")
    sim.add_argument("--oracle", action="store_true", help="also publish the base state with Gaussian noise")
    sim.add_argument("--listen", metavar="ENDPOINT", action="append", default=None,
                     help="Zenoh endpoint to listen on, e.g. tcp/127.0.0.1:7447 (default: [link] listen)")
    sim.add_argument("--connect", metavar="ENDPOINT", action="append", default=[],
                     help="also connect to this endpoint, e.g. a `stepmpc router` (repeatable)")
    sim.add_argument("--duration", type=float, default=None, help="seconds to run (default: the scenario's)")
    sim.add_argument("--live", action="store_true",
                     help="serve a live 3D view (Rerun's web viewer, `stepmpc live`), kept up after the run until Ctrl-C")
    add_cpu_argument(sim)
    sim.set_defaults(func=run_sim)

    router = subparsers.add_parser("router", help="run a Zenoh router for setups of several machines")
    router.add_argument("--listen", metavar="ENDPOINT", action="append", default=None,
                        help="endpoint to listen on (repeatable; default tcp/127.0.0.1:7447)")
    router.set_defaults(func=run_router)

    link = bench_subparsers(subparsers).add_parser(
        "link", help="Zenoh round trip vs a plain TCP socket, physics steps/s, lockstep real-time factor")
    link.add_argument("--json", action="store_true", help="print one JSON object (the only output form)")
    link.add_argument("--samples", type=int, default=2000, help="round trips per transport (>= 100)")
    link.add_argument("--seconds", type=float, default=4.0, help="simulated seconds of the lockstep run")
    link.set_defaults(func=run_bench_link)

    rotor = subparsers.add_parser("rotor-inertia", help="measured effect of each emulator rotor-inertia mode")
    rotor.add_argument("--json", action="store_true", help="print one JSON object")
    rotor.set_defaults(func=run_rotor)


def run_sim(args) -> int:
    if args.gui and sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
        # PyBullet would end the process itself ("cannot connect to X server").
        print("stepmpc sim: --gui needs a display (DISPLAY is not set)", file=sys.stderr)
        return 2
    from stepmpc.config.scenario import load_scenario

    from .emulator import Emulator
    from .node import EmulatorNode

    config = load_config(args.config)
    scenario = load_scenario(args.scenario, args.config)
    check_seed(args.seed)
    pin_to_cpu(args.cpu)
    if args.duration is not None and not args.duration > 0:
        raise ConfigError("command line", "--duration", f"must be > 0 s (got {args.duration})")
    # SIGTERM ends the process as SIGINT does, and both do so even when it was started with
    # SIGINT ignored (a shell's background job: the session's SIGINT went unheard, the log was lost).
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.default_int_handler)
    emulator = Emulator(config, scenario, seed=args.seed, gui=args.gui)
    realtime = None
    if args.realtime:
        realtime = RealtimeProcess(config.hardware.realtime, "stepmpc sim")
        realtime.start()
    try:
        with realtime.io_threads() if realtime is not None else contextlib.nullcontext():  # the node's Zenoh session
            node = EmulatorNode(emulator, lockstep=not args.realtime, oracle=args.oracle, listen=args.listen,
                                connect=args.connect, realtime=realtime)
    except BaseException:
        emulator.close()
        raise
    for sig in (signal.SIGINT, signal.SIGTERM):  # from now on: end the run, with its log
        signal.signal(sig, node.request_stop)
    live = LiveView(args.config, args.scenario, sys.stderr) if args.live else contextlib.nullcontext()
    try:
        if args.live:
            live.start((args.listen or config.hardware.link.listen)[0])
        timing = "realtime" if args.realtime else f"lockstep ({node.recorder.meta['lockstep_loop']} loop)"
        print(f"stepmpc sim: scenario {scenario.name}, {timing}, seed "
              f"{args.seed}, state source for the controller: {'oracle + sensors' if args.oracle else 'sensors only'}; "
              f"waiting for an arm request on {node.keys.arm}", flush=True)
        outcome = node.run(args.duration)
        log = args.log or f"sessions/{scenario.name}-seed{args.seed}-{'realtime' if args.realtime else 'lockstep'}.npz"
        node.recorder.write(log)
    finally:
        node.close()
    outcome["state_source"] = "oracle" if args.oracle else "sensors"
    outcome["wall_time_s"] = node.run_wall_time
    if realtime is not None:
        outcome["scheduling"] = realtime.scheduling
    outcome["log"] = log
    print(json.dumps(outcome), flush=True)
    with live:
        if args.live:
            live.hold()
    return 1 if outcome["end"] in ("no arm request", "controller gone") else 0


def run_router(args) -> int:
    from stepmpc.link import open_session

    listen = args.listen or ["tcp/127.0.0.1:7447"]
    session = open_session("router", listen, (), load_config(args.config).hardware.link.low_latency)
    print(f"stepmpc router: listening on {', '.join(listen)} (Ctrl-C to stop)", flush=True)
    try:
        while True:
            time.sleep(1.0)
    finally:
        session.close()


def run_bench_link(args) -> int:
    from .bench import run

    if args.samples < 100:
        print("stepmpc bench link: --samples must be >= 100", file=sys.stderr)
        return 2
    print_json(run(load_config(args.config), args.samples, args.seconds, args.config))
    return 0


def run_rotor(args) -> int:
    from .rotor import rotor_inertia_effect, standing_error

    config = load_config(args.config)
    result = rotor_inertia_effect(config.robot)
    for mode, entry in result["modes"].items():
        entry["standing_joint_error_rad"] = standing_error(config, mode)
    if args.json:
        print_json(result)
        return 0
    print("joint acceleration per unit torque step, PyBullet / Pinocchio with armature (1 = exact), "
          "nominal stance, floating base")
    print(f"  {'joint':<22}" + "".join(f"{m:>11}" for m in result["modes"]))
    for i, name in enumerate(result["joints"]):
        print(f"  {name:<22}" + "".join(f"{v['ratio'][i]:11.2f}" for v in result["modes"].values()))
    print(f"  {'worst factor':<22}" + "".join(f"{v['worst_factor']:11.2f}" for v in result["modes"].values()))
    print(f"  {'PD stand error [rad]':<22}" + "".join(f"{v['standing_joint_error_rad']:11.3f}"
                                                     for v in result["modes"].values()))
    print("  (largest joint error over the last 0.5 s of 2 s standing under joint PD kp 600, kd 10)")
    return 0
