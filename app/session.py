"""`stepmpc session`: the emulator and the runtime as two processes linked over Zenoh.

The session picks a free loopback endpoint, starts `stepmpc sim` (listening there) and
`stepmpc runtime` (connecting there), shows progress from the emulator's tools-only ground-truth
key, and stops both cleanly: when the emulator ends the scenario (its duration or a fall), when
either process dies, or on Ctrl-C. On two or more CPUs the emulator and the runtime each get a
CPU of their own (`--cpu`); with `--realtime` both also run as realtime processes
(`stepmpc.realtime`, `[hardware.realtime]`). It then writes into the output directory:

    session.mcap   the session log: the link's messages, the runtime's channels and the viewers'
                   (stepmpc.app.session_mcap), written from the two logs below; the summary and
                   the plots read it
    emulator.npz   the emulator's own log (stepmpc.session_log)
    runtime.npz    the runtime's own log (estimate and compute times; stepmpc.runtime.node)
    summary.json   the figures of stepmpc.app.summary, and how each process ended (`processes`)
    *.png          plots (stepmpc.app.plots)
    sim.out, runtime.out   each process's standard output; sim.err, runtime.err its standard error

`summary.json` is written whatever happened, with what there is: without the emulator's log
only the processes' endings (`run_session` then raises SessionError, the command says so on one
line). `processes` names each process's `exit_code`, the `signal` that ended it (or null),
whether the session stopped it (`stopped_by_session`: "SIGINT", "SIGKILL" after STOP_GRACE_S, or
null), and its `last_words` (the last line of its standard error); `first_to_end` which one
ended first. STOP_GRACE_S is long because a process stopped on a loaded machine may need it to
write its log: at load 16 on 2 cores a runtime had not finished 10 s after its SIGINT. Each log
is complete or absent (stepmpc.session_log.write_atomically); `lost_logs` names each log missing,
with why on one line (cut short: its process was killed while writing it, the partial file
removed; or not written: how its process ended), and the session goes on without it. The command
exits non-zero when the robot did not survive, a process failed (`process_failed`: a non-zero
exit code, or a signal the session did not send) or a log was lost.

Model mismatch: `--sim-set SECTION.KEY=VALUE` (as `stepmpc --set`, repeatable) changes the
configuration of the emulator only, on top of any `--set`: the robot it emulates (torso mass,
link inertias, friction: `robot.link[0].mass=9.37`, `hardware.contact.lateral_friction=0.6`) or
its faults (`hardware.faults.sensor.loss=0.05`), while the runtime keeps the nominal model. The
summary's `sim_overrides` lists them.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from stepmpc.commandline import check_seed
from stepmpc.config import ConfigError
from stepmpc.session_log import partial_path

STOP_GRACE_S = 60.0  # s a process gets to exit (and write its log) after SIGINT before it is killed


class SessionError(RuntimeError):
    """The session could not produce its figures (the emulator left no log); summary.json says
    how the processes ended."""


def register(subparsers: argparse._SubParsersAction) -> None:
    from stepmpc.runtime.stepping import STRATEGIES

    session = subparsers.add_parser("session", help="run a scenario: emulator and runtime linked over Zenoh")
    session.add_argument("--scenario", default="default", metavar="NAME",
                         help="config/scenarios/NAME.toml or a path (default: default)")
    session.add_argument("--controller", choices=STRATEGIES, default="lmpc", help="stepping strategy (default lmpc)")
    session.add_argument("--gui", action="store_true", help="open the emulator's PyBullet window")
    session.add_argument("--live", action="store_true",
                         help="serve a live 3D view (Rerun's web viewer, `stepmpc live`), kept up after the run until Ctrl-C")
    session.add_argument("--realtime", action="store_true", help="pace by the wall clock, the LMPC on a worker thread (default: lockstep)")
    session.add_argument("--seed", type=int, default=0, help="seed of every noise source (default 0)")
    session.add_argument("--duration", type=float, default=None, metavar="S",
                         help="seconds to run (default: the scenario's)")
    session.add_argument("--oracle", action="store_true", help="emulator also publishes noisy base state (comparison)")
    session.add_argument("--out", metavar="DIR", default=None, help="output directory (default: sessions/SCENARIO-CONTROLLER-sSEED)")
    session.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    session.add_argument("--quiet", action="store_true", help="no progress display")
    session.add_argument("--sim-set", metavar="SECTION.KEY=VALUE", action="append", default=[], dest="sim_overrides",
                         help="override a configuration value of the emulator only (model mismatch, faults; "
                              "TOML syntax, repeatable), e.g. --sim-set robot.link[0].mass=9.37")
    session.set_defaults(func=run_session_command)


def _stepmpc(config_dir: str | None, *args: str) -> list[str]:
    command = [sys.executable, "-m", "stepmpc.app.cli"]
    if config_dir:
        command += ["--config", str(config_dir)]
    return command + list(args)


class _Progress:
    """A one-line progress display fed by the ground-truth key (tools only)."""

    def __init__(self, link, endpoint: str, duration: float, stream):
        from stepmpc.link import keys, observer_session, subscribe
        from stepmpc.messages import GroundTruth, decode

        self.duration, self.stream = duration, stream
        self.latest = None
        self.session = observer_session(link, [endpoint])
        robot_id = link.robot_id

        def keep(data: bytes) -> None:
            try:
                self.latest = decode(GroundTruth, data, robot_id)
            except ValueError:
                pass

        self.subscriber = subscribe(self.session, keys(robot_id).ground_truth, keep)

    def show(self) -> None:
        truth = self.latest
        if truth is None or self.stream is None:
            return
        x, y, z = truth.base_position
        vx, vy, _ = truth.com_velocity
        print(f"\r  t {truth.hw_time:6.2f}/{self.duration:.1f} s   base x {x:6.2f} y {y:6.2f} z {z:5.3f} m   "
              f"CoM velocity {vx:5.2f} {vy:5.2f} m/s", end="", file=self.stream, flush=True)

    def close(self) -> None:
        self.subscriber.undeclare()
        self.session.close()
        if self.stream is not None and self.latest is not None:
            print(file=self.stream)


def _stop(process: subprocess.Popen) -> str | None:
    """SIGINT, then SIGKILL after STOP_GRACE_S; which signal ended it (None: it had ended)."""
    if process.poll() is not None:
        return None
    process.send_signal(signal.SIGINT)
    try:
        process.wait(STOP_GRACE_S)
        return "SIGINT"
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
        return "SIGKILL"


def _ending(process: subprocess.Popen, stopped_by_session: str | None, stderr: Path) -> dict:
    """How a process ended (module docstring, `processes`)."""
    code = process.returncode
    lines = [line.strip() for line in stderr.read_text(errors="replace").splitlines() if line.strip()]
    return {"exit_code": code, "signal": signal.Signals(-code).name if code is not None and code < 0 else None,
            "stopped_by_session": stopped_by_session, "last_words": lines[-1] if lines else None}


def _failed(ending: dict) -> bool:
    """A non-zero exit code, or a signal the session did not send (the runtime exits 1 when it
    disarmed itself as unhealthy: that is the robot's outcome, not a failed process)."""
    if ending["signal"] is not None:
        return ending["signal"] != ending["stopped_by_session"]
    return ending["exit_code"] != 0


def _how_it_ended(ending: dict) -> str:
    """`ending`'s signal ("signal SIGKILL") or exit code ("exit code 1"), for one line."""
    return f"signal {ending['signal']}" if ending["signal"] else f"exit code {ending['exit_code']}"


def _lost_log(path: Path, process: str, ending: dict) -> str | None:
    """Why the log `path` of `process` ("emulator", "runtime"; its `ending`) is missing, on one
    line; None when it is there. Its partial file (stepmpc.session_log.partial_path) means the
    process was ended while writing it: the partial file is removed."""
    if path.exists():
        return None
    partial = partial_path(path)
    if not partial.exists():
        return f"not written: the {process} ended ({_how_it_ended(ending)}; its last words: {ending['last_words']})"
    partial.unlink()
    how = (f"was killed by the session (SIGKILL, {STOP_GRACE_S:g} s after its SIGINT)"
           if ending["stopped_by_session"] == "SIGKILL" else f"ended ({_how_it_ended(ending)})")
    return f"cut short (removed): the {process} {how} while writing it"


def _sim_outcome(sim_output: Path) -> dict:
    """The emulator's closing JSON line (its outcome, `wall_time_s` from arming to the end, and
    in realtime its `scheduling`); {} when it left none."""
    lines = sim_output.read_text().strip().splitlines()
    try:
        outcome = json.loads(lines[-1]) if lines else {}
    except json.JSONDecodeError:
        return {}
    return outcome if isinstance(outcome, dict) else {}


def run_session(scenario: str, controller: str = "lmpc", seed: int = 0, out_dir: Path | None = None,
                gui: bool = False, realtime: bool = False, duration: float | None = None, oracle: bool = False,
                config_dir: str | None = None, plots: bool = True, progress=sys.stderr,
                sim_overrides: list[str] = (), on_link=None) -> dict:
    """Run one session (see module docstring) and return its summary. `sim_overrides`:
    `SECTION.KEY=VALUE` for the emulator only (model mismatch, faults). `on_link(endpoint)`, if
    given, is called once the emulator is started, with the endpoint it listens on (the live view
    connects there)."""
    from stepmpc.codegen.build import shared_library
    from stepmpc.config import OVERRIDES_ENV, active_overrides, load_config
    from stepmpc.config.scenario import load_scenario
    from stepmpc.link import free_endpoint
    from stepmpc.session_log import read_log

    from .session_mcap import SESSION_LOG, read_session, write_session_mcap
    from .summary import summarize, write_summary

    config = load_config(config_dir)
    sim_overrides = list(sim_overrides)
    sim_config = active_overrides() + sim_overrides  # the emulator's: the session's, then its own
    load_config(config_dir, sim_config)  # refuse a bad --sim-set before starting anything
    loaded = load_scenario(scenario, config_dir)  # refuse a bad scenario before starting anything
    check_seed(seed)
    if duration is not None and not duration > 0:
        raise ConfigError("command line", "--duration", f"must be > 0 s (got {duration})")
    out = Path(out_dir or Path("sessions") / f"{loaded.name}-{controller}-s{seed}")
    out.mkdir(parents=True, exist_ok=True)
    for stale in ("emulator.npz", "runtime.npz", "summary.json", "sim.err", "runtime.err", SESSION_LOG):
        (out / stale).unlink(missing_ok=True)
        partial_path(out / stale).unlink(missing_ok=True)
    endpoint = free_endpoint(config.hardware.link)  # tls/ when the link has certificates
    sim_args = ["sim", "--scenario", scenario, "--seed", str(seed), "--log", str(out / "emulator.npz"),
                "--listen", endpoint]
    sim_args += ["--gui"] * gui + ["--realtime"] * realtime + ["--oracle"] * oracle
    if duration is not None:
        sim_args += ["--duration", str(duration)]
    # The runtime follows the scenario's velocity schedule on its packets' clock: the command key's
    # messages are not ordered with the packets, and a lockstep run must not depend on them.
    runtime_args = ["runtime", "--controller", controller, "--connect", endpoint, "--log", str(out / "runtime.npz"),
                    "--scenario", scenario]
    # The runtime loads the generated solvers' libraries and never builds them: build them now if stale.
    if controller == "lmpc":
        runtime_args += ["--lmpc-library", str(shared_library("native"))]
    if config.tsc.implementation == "generated":
        runtime_args += ["--tsc-library", str(shared_library("native", solver="tsc"))]
    # Paced by the wall clock: the LMPC must not hold up a tick, and both processes run as realtime ones.
    runtime_args += ["--lmpc-thread", "--realtime"] * realtime
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    if len(cpus) >= 2:  # a core each: neither process waits for, or is moved off, a core (lockstep too)
        sim_args += ["--cpu", str(cpus[0])]
        runtime_args += ["--cpu", str(cpus[1])]
    start = time.perf_counter()
    stopped: dict[str, str | None] = {"sim": None, "runtime": None}
    first_to_end = None
    interrupted = False
    with (open(out / "sim.out", "w") as sim_out, open(out / "sim.err", "w") as sim_err,
          open(out / "runtime.out", "w") as runtime_out, open(out / "runtime.err", "w") as runtime_err):
        sim = subprocess.Popen(_stepmpc(config_dir, *sim_args), stdout=sim_out, stderr=sim_err,
                               env={**os.environ, OVERRIDES_ENV: json.dumps(sim_config)})
        if on_link is not None:
            on_link(endpoint)
        runtime = subprocess.Popen(_stepmpc(config_dir, *runtime_args), stdout=runtime_out, stderr=runtime_err)
        watcher = None
        try:
            watcher = _Progress(config.hardware.link, endpoint, duration or loaded.duration, progress)
            while sim.poll() is None and runtime.poll() is None:
                watcher.show()
                time.sleep(0.25)
            first_to_end = "sim" if sim.poll() is not None else "runtime"
            # The runtime is stopped once the emulator has ended; a runtime that ended first
            # (crashed, or disarmed as unhealthy) leaves the emulator damping its drives: stop it.
            if sim.poll() is None:
                time.sleep(0.5)
                stopped["sim"] = _stop(sim)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            for name, process in (("runtime", runtime), ("sim", sim)):
                stopped[name] = _stop(process) or stopped[name]
            if watcher is not None:
                watcher.close()
    wall = time.perf_counter() - start
    processes = {"sim": _ending(sim, stopped["sim"], out / "sim.err"),
                 "runtime": _ending(runtime, stopped["runtime"], out / "runtime.err")}
    lost_logs = {log: why for log, process, ending in (("emulator.npz", "emulator", processes["sim"]),
                                                       ("runtime.npz", "runtime", processes["runtime"]))
                 if (why := _lost_log(out / log, process, ending)) is not None}
    ended = {"processes": processes, "first_to_end": first_to_end,
             "process_failed": any(_failed(e) for e in processes.values()),
             "exit_codes": {"sim": sim.returncode, "runtime": runtime.returncode}, "lost_logs": lost_logs}
    if not (out / "emulator.npz").exists():
        write_summary({"scenario": loaded.name, "controller": controller, "seed": seed, "survived": None,
                       "end": "the emulator left no log", **ended}, out / "summary.json")
        if interrupted:
            raise KeyboardInterrupt
        sim_end = processes["sim"]
        raise SessionError(f"the emulator left no log ({_how_it_ended(sim_end)}; its last words: "
                           f"{sim_end['last_words']}); see "
                           f"{out / 'sim.err'} and {out / 'summary.json'}")
    runtime_log = None
    if (out / "runtime.npz").exists():
        with np.load(out / "runtime.npz", allow_pickle=False) as data:
            runtime_log = {name: data[name] for name in data.files}
    write_session_mcap(out / SESSION_LOG, read_log(out / "emulator.npz"), runtime_log, config)
    session_log = read_session(out / SESSION_LOG)
    emulator_log, runtime_log = session_log.emulator, session_log.runtime
    sim_outcome = _sim_outcome(out / "sim.out")
    summary = summarize(emulator_log, runtime_log, controller, sim_outcome.get("wall_time_s") or wall, config)
    summary.update(ended)
    if sim_overrides:
        summary["sim_overrides"] = sim_overrides
    if realtime:  # what each process got of [hardware.realtime] (a refused priority runs unprivileged)
        runtime_meta = json.loads(str(runtime_log["meta"])) if runtime_log is not None else {}
        summary["scheduling"] = {"emulator": sim_outcome.get("scheduling"), "runtime": runtime_meta.get("scheduling")}
    write_summary(summary, out / "summary.json")
    if interrupted:
        raise KeyboardInterrupt
    if plots:
        from .plots import session_plots

        session_plots(out, config)
    return summary


def run_session_command(args) -> int:
    from stepmpc.commandline import LiveView

    with LiveView(args.config, args.scenario, sys.stderr) if args.live else contextlib.nullcontext() as live:
        try:
            summary = run_session(args.scenario, args.controller, args.seed, args.out, args.gui, args.realtime,
                                  args.duration, args.oracle, args.config, plots=not args.no_plots,
                                  progress=None if args.quiet else sys.stderr, sim_overrides=args.sim_overrides,
                                  on_link=live and live.start)
        except SessionError as err:
            print(f"stepmpc session: {err}", file=sys.stderr)
            return 1
        print(json.dumps(summary, indent=2), flush=True)
        for name, ending in summary["processes"].items():
            if _failed(ending):
                print(f"stepmpc session: the {'emulator' if name == 'sim' else 'runtime'} failed "
                      f"({_how_it_ended(ending)}; its last words: {ending['last_words']})", file=sys.stderr)
        for log, why in summary["lost_logs"].items():
            print(f"stepmpc session: {log} lost: {why}", file=sys.stderr)
        if live:
            live.hold()
    return 0 if summary["survived"] and not summary["process_failed"] and not summary["lost_logs"] else 1
