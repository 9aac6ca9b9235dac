"""The controller process on the Zenoh link (`stepmpc runtime`).

It sees the robot only through a `stepmpc.hardware.Hardware`: sensor packets in, joint commands
and arm requests out, the walking command as a function of each packet's hardware time (a fixed
one, or a scenario's schedule: `stepmpc.hardware.scenario_velocity`; deterministic) or else the hardware's, bound
to each packet. `serve` runs it on the Zenoh link (`stepmpc.link.HardwareClient`); tests and benchmarks run
the same node on the emulator in-process (`stepmpc.sim.inprocess.InProcessHardware`). It never
imports the emulator or PyBullet: against the real robot it runs unchanged.

Health and the watchdog. The node arms the drives once its first packet is in, and answers every
packet with one command. It stops answering, and disarms, when the controller is unhealthy
(`max_consecutive_failures` TSC failures in a row, or a non-finite command): the hardware's
watchdog then puts the joints in damping. The log's meta says why (`disarm_reason`) and when
(`disarm_time`, the hardware time of the packet that was not answered). If the watchdog trips while the controller is healthy
(a stall of this process, say), the node re-arms and counts it.

Refused commands. Each packet reports the last command the drives applied (`last_command_seq`):
the command answering packet s is applied by packet s + latency_ticks + 1, and the node allows
APPLY_SLACK_TICKS more (in realtime one arrives a tick late). A command the drives did not apply
by then (while armed) is counted in `unapplied_commands`, and the node says so on one line when
that starts and when it ends: the hardware is refusing its commands (README, "Faults"), or they
arrive too late.

The node ends (`RuntimeStats.end`) on SIGINT/SIGTERM ("stopped"), when no sensor packet has
come for `idle_timeout` s ("silent": the hardware stopped or went away) or none at all for
`first_packet_timeout` s ("unreachable"), when the drives report disarmed after being armed
without this node asking ("disarmed by the hardware": an operator, or anyone on the link), or
when it disarms as unhealthy ("unhealthy"); and writes its log: per answered packet, the
estimate and the compute times.

Tools. On the link (`serve`), the node also puts its estimate and its LMPC plan (an
EstimateAndPlan: estimated base pose and joints, CoM, capture point, stance side, the swing
foot's target, the plan's next two steps) on the tools-only estimate_plan key at the telemetry
rate, after the tick's command is out, dropped rather than waited for when the link is
congested: `stepmpc live` draws it. The hardware routes it and never reads it.

Realtime (`serve(realtime=True)`, `stepmpc runtime --realtime`): the process runs as
`stepmpc.realtime` describes with `[hardware.realtime]`: the tick on SCHED_FIFO, Zenoh's threads
one above, the controller's worker threads one below, the garbage collector between ticks
(after the answer is out).
"""

from __future__ import annotations

import collections
import contextlib
import signal
import sys
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from stepmpc.finite import all_finite
from stepmpc.hardware import Hardware
from stepmpc.messages import ArmAction, DriveMode, EstimateAndPlan, MessageError, VelocityCommand
from stepmpc.model import SIDES
from stepmpc.realtime import RealtimeProcess
from stepmpc.session_log import write_atomically

from .controller import Controller
from .stepping import capture_point

APPLY_SLACK_TICKS = 2  # ticks beyond the latency a sent command may take to show as applied


@dataclass
class RuntimeStats:
    """What the session summary takes from the runtime (times in microseconds)."""

    answered: int = 0
    rejected_packets: int = 0  # packets that could not be decoded, or the controller refused
    rearms: int = 0
    skipped_packets: int = 0  # packets passed over because a newer one had arrived (fell behind)
    disarmed_unhealthy: bool = False
    disarm_reason: str | None = None  # why the node disarmed: "N TSC failures in a row", "non-finite command"
    disarm_time: float | None = None  # hw_time of the packet it disarmed at, s
    unapplied_commands: int = 0  # commands the armed drives did not apply (see the module text)
    end: str | None = None  # how the run ended: stopped, silent, unreachable, disarmed by the hardware, unhealthy
    tick_us: list[float] = field(default_factory=list)  # whole controller step
    after_step_us: list[float] = field(default_factory=list)  # Controller.after_step, once the command is out


class RuntimeNode:
    """The controller behind a `Hardware`. `velocity(hw_time)` gives the walking command at each
    packet's hardware time, s (None: the hardware's, bound to each packet; see
    `stepmpc.hardware`); `lmpc_thread`, `lmpc_library`, `tsc_library` as `Controller`'s;
    `realtime`: the process's realtime settings, already started (None: none; see `serve`);
    `idle_timeout`, `first_packet_timeout` (s): the silences that end it (module text); `say(line)`
    tells the operator what the node noticed (default: on stderr); `publish_estimate_plan(msg)`,
    if given, gets an EstimateAndPlan at the telemetry rate (every packet whose seq is a multiple
    of `ticks_per_telemetry`), after that packet's answer is out (the live view; module text)."""

    def __init__(self, config, strategy: str, hardware: Hardware,
                 velocity: Callable[[float], VelocityCommand] | None = None,
                 idle_timeout: float = 3.0, max_consecutive_failures: int = 50, lmpc_thread: bool = False,
                 lmpc_library=None, tsc_library=None, realtime: RealtimeProcess | None = None,
                 first_packet_timeout: float = 30.0, say: Callable[[str], None] | None = None,
                 publish_estimate_plan: Callable[[EstimateAndPlan], None] | None = None):
        self.config = config
        self.publish_estimate_plan = publish_estimate_plan
        self._ticks_per_telemetry = config.hardware.ticks_per_telemetry
        self.realtime = realtime
        with realtime.worker_threads() if realtime is not None else contextlib.nullcontext():
            self.controller = Controller(config, strategy, lmpc_thread, lmpc_library, tsc_library)
        self.hardware = hardware
        self.velocity_schedule = velocity
        self.idle_timeout = idle_timeout
        self.first_packet_timeout = first_packet_timeout
        self.say = say or (lambda line: print(f"stepmpc runtime: {line}", file=sys.stderr, flush=True))
        self._apply_horizon = config.hardware.latency_ticks + 1 + APPLY_SLACK_TICKS
        self._unapplied_since: int | None = None  # seq of the first command of a run not applied
        self._sent: collections.deque[int] = collections.deque()  # commands sent while armed, not yet checked
        self.max_consecutive_failures = max_consecutive_failures
        self.stats = RuntimeStats()
        self.rows: dict[str, list[np.ndarray]] = {}
        self.plans: dict[str, list[np.ndarray]] = {}  # each LMPC plan adopted, when first used
        self._plan_time: float | None = None
        self._stop = False

    def request_stop(self, *_args) -> None:
        self._stop = True

    def _velocity(self, packet) -> VelocityCommand:
        if self.velocity_schedule is not None:
            return self.velocity_schedule(packet.hw_time)
        return self.hardware.velocity_command() or VelocityCommand()

    def _unhealthy(self, tsc_failed: bool, command) -> str | None:
        """Why the controller is unhealthy after this tick, or None when it is healthy."""
        self._consecutive = (self._consecutive + 1) if tsc_failed else 0
        # One check over the three arrays the drives apply (np.all's wrapper, three times, cost
        # some 10 us a tick with cold caches, between the step and the send).
        if not all_finite(np.concatenate((command.tau_ff, command.qd_des, command.kd))):
            return "non-finite command"
        if self._consecutive >= self.max_consecutive_failures:
            return f"{self._consecutive} TSC failures in a row"
        return None

    def run(self) -> RuntimeStats:
        """Serve packets until the hardware goes quiet or a stop is requested."""
        self._consecutive = 0
        realtime = self.realtime
        with realtime.tick_loop() if realtime is not None else contextlib.nullcontext():
            self._serve_packets(realtime.between_ticks if realtime is not None else lambda: None)
        self.stats.rejected_packets += self.controller.counters.rejected_packets + self.hardware.rejected_messages
        self.stats.skipped_packets = self.hardware.skipped_packets
        return self.stats

    def _serve_packets(self, between_ticks: Callable[[], None]) -> None:
        """The loop of `run`; `between_ticks()` once the answer to a packet is out."""
        armed_once = seen_armed = received = False
        while not self._stop:
            try:
                packet = self.hardware.next_packet(timeout=self.idle_timeout if received else self.first_packet_timeout)
            except TimeoutError as err:
                if self._stop:  # asked to stop while waiting: the silence is the hardware stopping too
                    break
                self.stats.end = "silent" if received else "unreachable"
                self.say(f"{err}: the hardware went silent" if received else f"{err}: the hardware cannot be reached")
                return
            except MessageError:
                self.stats.rejected_packets += 1
                continue
            received = True
            if packet.drive_mode == DriveMode.DISARMED and seen_armed:
                self.stats.end = "disarmed by the hardware"
                self.say(f"the drives report disarmed at packet {packet.seq} (hw_time {packet.hw_time:.3f} s), "
                         "not asked by this runtime: stopping")
                return
            seen_armed = seen_armed or packet.drive_mode == DriveMode.ARMED
            if not armed_once or (packet.drive_mode == DriveMode.DAMPING and not self.stats.disarmed_unhealthy):
                self.hardware.arm(ArmAction.ARM)
                self.stats.rearms += int(armed_once)
                armed_once = True
            self._check_applied(packet)
            failures_before = self.controller.counters.qp_failures
            start = time.perf_counter_ns()
            command = self.controller.step(packet, self._velocity(packet))
            self.stats.tick_us.append((time.perf_counter_ns() - start) * 1e-3)
            tsc_failed = self.controller.counters.qp_failures > failures_before
            reason = self._unhealthy(tsc_failed, command)
            if reason is not None:
                self.hardware.arm(ArmAction.DISARM)
                self.stats.disarmed_unhealthy = True
                self.stats.disarm_reason, self.stats.disarm_time = reason, float(packet.hw_time)
                self.stats.end = "unhealthy"
                return
            self.hardware.send(command)
            start = time.perf_counter_ns()
            self.controller.after_step()
            self.stats.after_step_us.append((time.perf_counter_ns() - start) * 1e-3)
            if packet.drive_mode == DriveMode.ARMED:
                self._sent.append(command.seq)
            self.stats.answered += 1
            self._record(packet, tsc_failed)
            if (self.publish_estimate_plan is not None and packet.seq % self._ticks_per_telemetry == 0
                    and self.controller.state is not None):  # none before the first packet it could use
                self.publish_estimate_plan(self.estimate_and_plan(packet))
            between_ticks()
        self.stats.end = "stopped"

    def _check_applied(self, packet) -> None:
        """Count, and report, the commands sent while armed that `packet` shows were not applied
        in time (module text, "Refused commands")."""
        if packet.drive_mode != DriveMode.ARMED:  # damping or disarmed: nothing is applied, none expected
            self._sent.clear()
            return
        while self._sent and self._sent[0] <= packet.seq - self._apply_horizon:
            seq = self._sent.popleft()
            if packet.last_command_seq < seq:
                self.stats.unapplied_commands += 1
                if self._unapplied_since is None:
                    self._unapplied_since = seq
                    self.say(f"the hardware did not apply command {seq} within {self._apply_horizon} ticks (packet "
                             f"{packet.seq} reports command {packet.last_command_seq} as the last applied): it is "
                             "refusing this runtime's commands, or they arrive late")
            elif self._unapplied_since is not None:
                self.say(f"the hardware applies this runtime's commands again from command {seq} (the first "
                         f"not applied: {self._unapplied_since})")
                self._unapplied_since = None

    def _record(self, packet, tsc_failed: bool) -> None:
        controller = self.controller
        state = controller.state
        if state is None:
            return
        target = controller.step_target
        row = {"seq": packet.seq, "hw_time": packet.hw_time, "com_position": state.com,
               "com_velocity": state.com_velocity, "rotation": state.rotation,
               "gait_frequency_scale": controller.k,
               "step_target": np.full(3, np.nan) if target is None else target,
               "stance_side": self._stance_side(),
               "sole": [state.sole[side] for side in SIDES], "yaw_ref": controller.yaw_ref,
               "tsc_failed": tsc_failed, "tsc_status": controller.tsc.last_status.code, "q": state.q}
        for name, value in row.items():
            self.rows.setdefault(name, []).append(np.array(value, dtype=float))
        planner = self._lmpc_planner()
        if planner is not None and planner.plan_time != self._plan_time:
            self._plan_time = planner.plan_time
            plan = planner.plan
            for name, value in (("time", planner.plan_time), ("com", plan.x[:, 0:3]), ("step1", plan.step1),
                                ("step2", plan.step2)):
                self.plans.setdefault(name, []).append(np.array(value, dtype=float))

    def _lmpc_planner(self):
        """The LMPC's planner once it has a plan (`plan`, `plan_time`), else None (no plan yet;
        the capture-point strategies have no planner)."""
        planner = getattr(self.controller.stepping, "planner", None)
        return planner if planner is not None and planner.plan is not None else None

    def _stance_side(self) -> int:
        """The gait's stance foot as the logs and EstimateAndPlan carry it: 0 left, 1 right, -1 standing."""
        stance = self.controller.gait.phase().stance
        return -1 if stance is None else SIDES.index(stance)

    def estimate_and_plan(self, packet) -> EstimateAndPlan:
        """The controller's estimate and stepping plan after answering `packet` (see
        EstimateAndPlan): what the log's estimate row and the latest plan row hold."""
        controller = self.controller
        state = controller.state
        target = controller.step_target
        xi = capture_point(state.com, state.com_velocity, controller.supervisor.geometry.com_height)
        msg = EstimateAndPlan(seq=packet.seq, hw_time=packet.hw_time, base_position=state.q[0:3],
                              base_quat_xyzw=state.q[3:7], joint_position=state.q[7:], com_position=state.com,
                              com_velocity=state.com_velocity,
                              capture_point=np.array([xi[0], xi[1], min(sole[2] for sole in state.sole.values())]),
                              stance_side=self._stance_side())
        if target is not None:
            msg.has_step_target, msg.step_target = True, target
        planner = self._lmpc_planner()
        if planner is not None:
            msg.has_plan, msg.plan_time = True, planner.plan_time
            msg.plan_steps = np.stack([planner.plan.step1, planner.plan.step2])
        return msg

    def log_arrays(self) -> dict[str, np.ndarray]:
        """The runtime's log streams (see `write_log`)."""
        counters = self.controller.counters
        arrays = {f"estimate/{name}": np.array(values) for name, values in self.rows.items()}
        for name in ("seq", "stance_side", "tsc_status"):
            if f"estimate/{name}" in arrays:
                arrays[f"estimate/{name}"] = arrays[f"estimate/{name}"].astype(np.int64)
        if "estimate/tsc_failed" in arrays:
            arrays["estimate/tsc_failed"] = arrays["estimate/tsc_failed"].astype(bool)
        arrays.update({f"plan/{name}": np.array(values) for name, values in self.plans.items()})
        arrays.update({"timing/tick_us": np.array(self.stats.tick_us), "timing/tsc_us": np.array(counters.tsc_us),
                       "timing/lmpc_solve_us": np.array(counters.lmpc_solve_us),
                       "timing/lmpc_solve_at": np.array(counters.lmpc_solve_at, dtype=float)})
        arrays.update(terrain_arrays(self.controller.terrain.history))
        return arrays

    def write_log(self, path) -> None:
        """Write the runtime log, a NumPy .npz: estimate/* one row per answered packet (seq,
        hw_time s, com_position m world, com_velocity m/s world, rotation base->world,
        gait_frequency_scale K of eq. 15, step_target: the planned step of the swing foot, m
        world, NaN when none, kept from the last walking tick while standing; stance_side: the
        gait's stance foot, 0 left, 1 right, -1 standing; sole: the estimated sole points, left
        and right, m world; yaw_ref: the heading reference, rad from world x; tsc_failed: the TSC
        QP failed this tick; tsc_status: its solver's status code, `TaskSpaceController.last_status`,
        OSQP's or DAQP's as meta's tsc_solver says; q: the estimated Pinocchio configuration (25)),
        plan/* one row per LMPC plan adopted, at the first tick it was there (time: the plan's
        start, s; com (N + 1, 3): its CoM path, m world; step1, step2: its next two steps, m
        world), timing/* (lmpc_solve_at: the state time each solve started from, s)
        compute samples in microseconds, terrain/* one row per terrain plane estimate
        (`terrain_arrays`), and meta (JSON: strategy, counters, disarmed_unhealthy with
        disarm_reason and disarm_time (s), tsc_solver: the TSC's QP solver, "osqp" or "daqp",
        tsc_implementation: "python" or "generated" (config/tsc.toml), the terrain estimates
        rejected as too steep, scheduling: what a realtime process got, `RealtimeProcess.scheduling`,
        or null). Written at `path` exactly, complete or not at all (stepmpc.session_log.write_atomically):
        a runtime killed while writing it leaves no cut-short log."""
        import json

        counters = self.controller.counters
        meta = {"strategy": self.controller.strategy, "answered": self.stats.answered,
                "rejected_packets": self.stats.rejected_packets, "rearms": self.stats.rearms,
                "skipped_packets": self.stats.skipped_packets,
                "disarmed_unhealthy": self.stats.disarmed_unhealthy, "disarm_reason": self.stats.disarm_reason,
                "disarm_time": self.stats.disarm_time, "unapplied_commands": self.stats.unapplied_commands,
                "end": self.stats.end, "qp_failures": counters.qp_failures, "qp_relaxed": counters.qp_relaxed,
                "lmpc_failures": counters.lmpc_failures, "touchdowns": counters.touchdowns,
                "tsc_solver": self.controller.tsc.last_status.backend,
                "tsc_implementation": self.config.tsc.implementation,
                "terrain_rejected": self.controller.terrain.rejected,
                "scheduling": None if self.realtime is None else self.realtime.scheduling}
        arrays = self.log_arrays()
        with write_atomically(path) as stream:
            np.savez_compressed(stream, meta=np.array(json.dumps(meta, sort_keys=True)), **arrays)

    def close(self) -> None:
        """Stop the controller's threads and close the hardware."""
        self.controller.close()
        self.hardware.close()


def terrain_arrays(history) -> dict[str, np.ndarray]:
    """The terrain estimates (`TerrainEstimator.history`) as log streams: terrain/time (s),
    side (0 left, 1 right), normal (world) and offset (m) of the plane {c : normal . c = offset},
    sole (the sole point that gave it, m, world), heading (the foot's, rad from world x) and slope
    (the plane's along the heading, rad, positive uphill)."""
    return {"terrain/time": np.array([h.time for h in history], dtype=float),
            "terrain/side": np.array([SIDES.index(h.side) for h in history], dtype=np.int64),
            "terrain/normal": np.array([h.plane.normal for h in history], dtype=float).reshape(-1, 3),
            "terrain/offset": np.array([h.plane.offset for h in history], dtype=float),
            "terrain/sole": np.array([h.sole for h in history], dtype=float).reshape(-1, 3),
            "terrain/heading": np.array([h.heading for h in history], dtype=float),
            "terrain/slope": np.array([h.slope for h in history], dtype=float)}


def serve(config, strategy: str, connect=None, velocity=None, log_path=None, lmpc_thread: bool = False,
          lmpc_library=None, tsc_library=None, realtime: bool = False) -> RuntimeStats:
    """Run a RuntimeNode on the Zenoh link until the hardware stops or SIGINT/SIGTERM; write its
    log to `log_path`; `velocity(hw_time)` as RuntimeNode's; `lmpc_thread`: the LMPC on a worker
    thread; `lmpc_library`, `tsc_library`: the generated solvers' shared libraries (see
    `Controller`); `realtime`: run as a realtime process (`[hardware.realtime]`, module text)."""
    from stepmpc.link import LOCKSTEP_POLL_S, HardwareClient

    process = None
    if realtime:
        process = RealtimeProcess(config.hardware.realtime, "stepmpc runtime")
        process.start()
    with process.io_threads() if process is not None else contextlib.nullcontext():
        # The first Zenoh session starts Zenoh's threads; a lockstep wait for a packet polls first.
        client = HardwareClient(config.hardware.link, connect, poll=0.0 if realtime else LOCKSTEP_POLL_S)
    try:
        node = RuntimeNode(config, strategy, client, velocity, lmpc_thread=lmpc_thread, lmpc_library=lmpc_library,
                           tsc_library=tsc_library, realtime=process,
                           publish_estimate_plan=client.publish_estimate_plan)
    except BaseException:
        client.close()
        raise
    previous = {sig: signal.signal(sig, node.request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        stats = node.run()
        if log_path:
            node.write_log(log_path)
        return stats
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        node.close()


def constant_velocity(command: VelocityCommand) -> Callable[[float], VelocityCommand]:
    """The same walking command at every packet."""
    return lambda hw_time: command
