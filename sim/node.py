"""The emulator as a separate process on the Zenoh link (`stepmpc sim`).

Each hardware tick the node publishes, in this order: the velocity command of the scenario
(cmd/velocity; when it changes and at the telemetry rate), the oracle state (oracle mode only,
hw/oracle), the sensor packet (hw/sensor), the status (hw/status; at the telemetry rate and when
the drives or the fall change) and the ground truth (tools/ground_truth; at the telemetry rate).
The session log has every one of them at every tick. Joint commands (hw/command) and
arm requests (hw/arm): Zenoh's own queues hold them (`stepmpc.link.subscribe_queued`: they are
in even while the tick loop holds the GIL, and no Python runs in Zenoh's thread) and the tick loop
takes and decodes them: in lockstep as it waits for the answer to its packet (polling the queues
first: `stepmpc.link.poll_until`), in realtime at each deadline. Anything malformed,
any command the acceptance rules refuse (`stepmpc.sim.emulator`: future, stale, repeated,
invalid) and any arm request with an unknown action is refused, counted by reason (the status,
the outcome's `refusals`) and logged (fault/*), never applied.

Until the first arm request the robot is held at tick 0 (as on a gantry) and packet 0 is
re-published every 50 ms so a late subscriber still gets it. Then:

- lockstep: packet n + 1 goes out once a command with seq >= n has arrived, or after
  `lockstep_timeout` (counted as a deadline miss, and the armed drives damp at once: the
  controller is silent); while waiting, packet n is re-published every 50 ms. When nothing has
  come from the controller for `controller_grace` after that, the run ends ("controller gone")
  and the log is written. A run is deterministic for a given seed. Two loops
  (`HardwareConfig.overlaps`: `[hardware] lockstep_overlap`, where exact):
  - overlapped (the default): tick n's physics runs right after packet n goes out, while the
    runtime computes command n, as in realtime; what answers packet n (its commands and arm
    requests) is taken once tick n is simulated, as arriving at tick n. The rule: everything
    that answers packet n acts from tick n + 1 at the earliest, as a robot's drivers take what
    came during a tick at the next one: a command from tick n + latency_ticks (as in the serial
    loop), an arm, re-arm or disarm request from tick n + 1, the lockstep timeout's damping
    from tick n + 1 (tick n ran with the drives as they were), and tick n's watchdog counts the
    silence up to the commands answering packet n - 1. Packet n + 1 reports the drives' mode
    as it goes out, after what answered packet n (in either loop: the mode tick n + 1 starts
    in), so a re-arm answering packet n shows in packet n + 1 as in the serial loop, and the
    runtime re-arms once. An end found while waiting (interrupted, controller gone) comes after
    tick n: its packet and telemetry are logged, and go out. Only while latency_ticks -
    latency_jitter_ticks >= 1: then no command can act in the tick of the packet it answers,
    and for the commands (every one in time, no re-arm, no lockstep timeout) the physics and
    the log are byte-identical to the serial loop's but for the meta's `lockstep_loop`; an arm
    request's row keeps its `arrival_tick` (the newest packet out when it came), its event the
    tick it acted from.
  - serial (`lockstep_overlap = false`, or a latency that can be 0): the emulator waits for
    the answer to packet n, takes it (an arm request acts at once, at tick n), then simulates
    tick n and sends packet n + 1: a tick is the emulator's and the runtime's time in turn.
- realtime: packet n goes out at wall time n / tick_rate after arming, and tick n's physics is
  simulated right after it (packet n + 1 then waits for its wall time). A command arriving
  before packet n + 1 goes out arrives at tick n; no command answering packet n by then is a
  deadline miss, and the previous command is held. What arrived by then is taken just before
  packet n + 1 goes out, and decoded and handed to the drivers right after (as arriving at tick
  n), so that the packet goes out on time. With `realtime` settings (`stepmpc sim --realtime`:
  `stepmpc.realtime`, `[hardware.realtime]`) the garbage collector runs between tick n's physics
  and the sleep until packet n + 1.

Deadline misses are counted on every tick with the drives armed or damping (in damping the
runtime is expected to re-arm), never while disarmed (nothing is expected).

Faults (`[hardware.faults]`, `stepmpc.sim.faults`): every sensor packet after packet 0 goes out,
and every command reaches the drivers, through the emulator's `link_faults` (lost, duplicated,
reordered). In lockstep the node waits only for the answer to a packet that reached the runtime
(a lost one has none: the tick goes on at once, and counts as a deadline miss), and a packet that
arrives together with a newer one (reordered, duplicated) goes out once the newer one's answer is
in: the runtime, which acts on the newest packet, drops it, and the run stays deterministic.
"""

from __future__ import annotations

import collections
import contextlib
import threading
import time
from dataclasses import asdict, dataclass, field

from stepmpc.config import to_plain
from stepmpc.link import LOCKSTEP_POLL_S, Publisher, hardware_session, keys, poll_until, subscribe_queued, take
from stepmpc.messages import (SCHEMA_VERSION, ArmAction, ArmRequest, DriveMode, EmulatorStatus, JointCommand,
                              MessageError, decode)

from stepmpc.realtime import RealtimeProcess
from stepmpc.session_log import SessionRecorder

from .emulator import Emulator

REPUBLISH_PERIOD = 0.05  # s, re-publication of the pending sensor packet while waiting
ARM_WAIT = 60.0  # s, how long the node waits for the first arm request before giving up
INBOUND_CAPACITY = 1000  # commands (or arm requests) Zenoh holds until the tick loop takes them (2 s of ticks)
ARM_POLL_PERIOD = 0.001  # s, realtime: how often the node looks for the first arm request in Zenoh's queue


@dataclass
class Counters:
    rejected: int = 0  # frames refused undecoded
    refused_arm: int = 0  # arm requests with an unknown action
    deadline_misses: int = 0
    overruns: int = 0  # realtime: ticks the emulator itself started more than one period late
    lock: threading.Lock = field(default_factory=threading.Lock)


class EmulatorNode:
    """An `Emulator` behind the Zenoh link. `listen` overrides the [link] listen endpoints;
    `connect` adds endpoints to connect to (a router); `realtime`: the process's realtime
    settings, already started (realtime pacing only; None: none)."""

    def __init__(self, emulator: Emulator, lockstep: bool = True, oracle: bool = False,
                 listen: list[str] | None = None, connect: list[str] = (), realtime: RealtimeProcess | None = None):
        self.emulator = emulator
        self.lockstep = lockstep
        self.realtime = None if lockstep else realtime
        self.oracle = oracle
        link = emulator.hw.link
        self.robot_id = link.robot_id
        self.keys = keys(self.robot_id)
        self.run_wall_time: float | None = None  # s, from arming to the end of the run
        self.counters = Counters()
        self._last_heard = time.perf_counter()  # when a command or an arm request last came
        self._stop_requested = False  # see request_stop
        self.recorder = SessionRecorder({
            "scenario": emulator.scenario.name, "seed": emulator.seed,
            "terrain": asdict(emulator.scenario.terrain),
            "timing": "lockstep" if lockstep else "realtime", "state_source": "oracle" if oracle else "sensors",
            **({"lockstep_loop": "overlapped" if emulator.hw.overlaps else "serial"} if lockstep else {}),
            "schema_version": SCHEMA_VERSION, "robot_id": self.robot_id, "tick_rate": emulator.hw.tick_rate,
            "physics_rate": emulator.hw.physics_rate, "latency_ticks": emulator.hw.latency_ticks,
            "rotor_inertia": emulator.hw.rotor_inertia,
            **({"faults": to_plain(emulator.hw.faults)} if emulator.hw.faults.active else {})})
        self.session = hardware_session(link, listen, connect)
        self.pub = {name: Publisher(self.session, getattr(self.keys, name), self.robot_id)
                    for name in ("sensor", "status", "oracle", "velocity", "ground_truth")}
        self._published_content: dict[str, object] = {}  # per slow key, the content last published
        self._published_seq = 0  # the newest sensor packet out: commands arrive at its tick
        self._awaited = None  # lockstep: the packet out that the runtime is to answer (None: none went out)
        self._answer_in = False  # lockstep: its answer came over the link (before the link's faults)
        self._late: list = []  # lockstep: packets out once that answer is in (older than it)
        # Arm requests before commands: a re-arm, then the commands that follow it (Zenoh keeps
        # the order of one key's messages, not across keys).
        inbound = ((self.keys.arm, ArmRequest), (self.keys.command, JointCommand))
        self.subs = [subscribe_queued(self.session, key, INBOUND_CAPACITY) for key, _ in inbound]
        self._queued = [(sub, kind) for sub, (_, kind) in zip(self.subs, inbound)]

    def request_stop(self, *_signal) -> None:
        """End the run at the next tick boundary (or while waiting for the first arm request)
        with the outcome "interrupted": a signal handler (`stepmpc sim`: SIGINT, SIGTERM) that,
        unlike a KeyboardInterrupt, never cuts a tick's log rows short."""
        self._stop_requested = True

    # -------------------------------------------------------------- inbound (Zenoh threads)
    def _arrivals(self) -> list[tuple[type, bytes]]:
        """What Zenoh's queues hold now, (kind, wire bytes), not decoded yet."""
        arrivals = []
        for sub, kind in self._queued:
            while (data := take(sub)) is not None:
                arrivals.append((kind, data))
        return arrivals

    def _handle(self, arrivals: list[tuple[type, bytes]]) -> list[JointCommand]:
        """Decode and handle `arrivals` in order: a malformed one is refused and logged (at the
        tick it arrived at: the newest packet out), an arm request acts at once (from the next
        tick simulated); returns the joint commands."""
        commands = []
        for kind, data in arrivals:
            try:
                msg = decode(kind, data, self.robot_id)
            except Exception as err:  # nothing malformed may take the node down
                reason, detail = (err.reason, str(err)) if isinstance(err, MessageError) else (
                    "decode", f"{type(err).__name__}: {err}")
                with self.counters.lock:
                    self.counters.rejected += 1
                self.recorder.fault(self._published_seq, reason, detail)
                continue
            self._last_heard = time.perf_counter()
            if isinstance(msg, ArmRequest):
                # Every request, refused ones too, at the tick it arrived at (the newest packet
                # out); its event below at the tick it acts from (the overlapped loop: the next).
                self.recorder.record("arm", msg, arrival_tick=self._published_seq)
                self._arm_request(msg)
            else:
                commands.append(msg)
        return commands

    def _drain(self, block_until: float | None = None) -> list[JointCommand]:
        """Lockstep: handle what Zenoh's queues hold; with `block_until` (perf_counter s), wait
        for the first arrival up to then, polling first (`stepmpc.link.poll_until`). Returns the
        joint commands, in arrival order (arm requests before commands: one queue per key)."""
        if block_until is None:
            return self._handle(self._arrivals())
        return self._handle(poll_until(self._arrivals, block_until, LOCKSTEP_POLL_S))

    def _arm_request(self, request: ArmRequest) -> None:
        em = self.emulator
        if request.action == ArmAction.ARM:
            em.arm()
            self.recorder.event(em.seq, em.time, "armed")
        elif request.action == ArmAction.DISARM:
            em.disarm()
            self.recorder.event(em.seq, em.time, "disarmed")
        else:  # never guess: an unknown action once disarmed the drives and the robot fell
            self.counters.refused_arm += 1
            self.recorder.fault(self._published_seq, "arm_action",
                                f"arm request {request.seq}: unknown action {request.action}")

    # -------------------------------------------------------------- outbound
    def _status(self) -> EmulatorStatus:
        em = self.emulator
        refused = em.refusals
        return EmulatorStatus(seq=em.seq, hw_time=em.time, drive_mode=int(em.drive_mode),
                              watchdog_trips=em.watchdog_trips, deadline_misses=self.counters.deadline_misses,
                              rejected_messages=self.counters.rejected, refused_future=refused["future"],
                              refused_stale=refused["stale"], refused_repeated=refused["repeated"],
                              refused_invalid=refused["invalid"], refused_arm=self.counters.refused_arm,
                              last_command_seq=getattr(em, "applied_seq", -1), fallen=em.fallen,
                              fall_time=em.fall.time if em.fall else -1.0)

    def _publish_tick(self, packet) -> None:
        """Publish and log everything of the current tick: `_publish_packet`, `_publish_telemetry`."""
        self._publish_packet(packet)
        self._publish_telemetry()

    def _publish_packet(self, packet) -> None:
        """The sensor packet goes out as soon as the velocity command it is to be answered with
        is out (only when it changed, or with the telemetry)."""
        em, rec = self.emulator, self.recorder
        telemetry = em.seq % em.hw.ticks_per_telemetry == 0
        velocity = em.velocity_command()
        published = self._publish_slow("velocity", velocity, telemetry,
                                       (velocity.forward, velocity.lateral, velocity.yaw_rate))
        rec.record("velocity", velocity, published=published)
        if self.oracle:
            oracle = em.oracle_state()
            self.pub["oracle"].put(oracle)
            rec.record("oracle", oracle)
        self._send_sensor(packet)
        self._published_seq = packet.seq
        rec.record("sensor", packet)

    def _send_sensor(self, packet) -> None:
        """Put `packet` on the link through its faults (packet 0, the one re-published until the
        arm request, without). Lockstep: see the module docstring."""
        arriving = [packet] if packet.seq == 0 else self.emulator.link_faults.sensor.through(packet)
        if not self.lockstep:
            for out in arriving:
                self.pub["sensor"].put(out)
            return
        newest = max(arriving, key=lambda p: p.seq, default=None)
        if newest is not None and (self._awaited is None or newest.seq > self._awaited.seq):
            self.pub["sensor"].put(newest)
            arriving.remove(newest)
            self._awaited, self._answer_in = newest, False
        else:
            self._answer_in = True  # nothing new went out: no answer to wait for
        self._late = arriving

    def _publish_telemetry(self) -> None:
        """Status and ground truth, after the packet, at the telemetry rate or when the drives
        or the fall change: every message costs both processes CPU (about 0.1 ms here)."""
        em, rec = self.emulator, self.recorder
        telemetry = em.seq % em.hw.ticks_per_telemetry == 0
        status = self._status()
        published = self._publish_slow("status", status, telemetry,
                                       (status.drive_mode, status.watchdog_trips, status.fallen))
        rec.record("status", status, published=published)
        truth = em.ground_truth()
        rec.record("truth", truth, published=self._publish_slow("ground_truth", truth, telemetry))

    def _publish_slow(self, name: str, msg, telemetry: bool, content=None) -> bool:
        """Publish `msg` on key `name` with the telemetry, or when its `content` (what its
        subscribers act on) differs from what went out last; whether it went out (the log's
        `published` column: the session's MCAP has the link's messages as sent)."""
        if telemetry or (content is not None and content != self._published_content.get(name)):
            self.pub[name].put(msg)
            self._published_content[name] = content
            return True
        return False

    # -------------------------------------------------------------- main loop
    def _wait_for_arm(self, packet) -> bool:
        deadline = time.perf_counter() + ARM_WAIT
        pending: list[JointCommand] = []
        while self.emulator.drive_mode != DriveMode.ARMED:
            if time.perf_counter() > deadline or self._stop_requested:
                return False
            self.pub["sensor"].put(packet)
            republish = time.perf_counter() + REPUBLISH_PERIOD
            if self.lockstep:
                pending += self._drain(block_until=republish)
            else:
                while self.emulator.drive_mode != DriveMode.ARMED and time.perf_counter() < republish:
                    pending += self._handle(self._arrivals())
                    time.sleep(ARM_POLL_PERIOD)
        self._pending = pending
        return True

    def _receive(self, commands: list[JointCommand], tick: int | None = None) -> bool:
        """Hand commands to the drivers, as arriving at `tick` (default: the tick of the newest
        packet out); True if one answers that packet."""
        em = self.emulator
        tick = self._published_seq if tick is None else tick
        awaited = self._awaited.seq if self._awaited is not None else None
        through = em.link_faults.commands(commands)
        fresh = answered = False
        for command in through:
            reason = em.receive(command, tick)
            if reason is None:
                self.recorder.record("command", command, arrival_tick=tick)
                fresh = fresh or command.seq >= tick
                answered = answered or command.seq == awaited
            else:
                self.recorder.fault(self._published_seq, reason,
                                    f"command {command.seq} arriving at tick {tick} refused")
        # The answer is in when the drivers took it, or when the link's faults lost it (it will not
        # come again); a refused one (a forged command naming the packet) is not the answer.
        lost = any(c.seq == awaited for c in commands) and not any(c.seq == awaited for c in through)
        self._answer_in = self._answer_in or answered or lost
        return fresh

    def run(self, duration: float | None = None) -> dict:
        """Run the scenario (or `duration` s) and return the outcome (also in the log's meta).
        `request_stop` (or a KeyboardInterrupt) ends it early, also while waiting for the first arm
        request, with the outcome `interrupted`: the log is kept."""
        em = self.emulator
        duration = em.scenario.duration if duration is None else duration
        n_ticks = int(round(duration * em.hw.tick_rate))
        packet = em.reset()
        self._publish_tick(packet)
        try:
            if not self._wait_for_arm(packet):
                return self._finish("interrupted" if self._stop_requested else "no arm request")
        except KeyboardInterrupt:
            return self._finish("interrupted")
        fresh = self._receive(self._pending)
        # The realtime tick loop's garbage collection is set up (a full collection) before the clock starts.
        with self.realtime.tick_loop() if self.realtime is not None else contextlib.nullcontext():
            start = time.perf_counter()
            try:
                end = self._run_ticks(n_ticks, packet, fresh, start)
            except KeyboardInterrupt:
                end = "interrupted"
            # Wall time of the armed run: printed by `stepmpc sim`, never logged (logs are deterministic).
            self.run_wall_time = time.perf_counter() - start
        return self._finish(end)

    def _await_command(self, fresh: bool) -> bool:
        """Lockstep: wait for the command answering the packet out (re-publishing the packet
        every REPUBLISH_PERIOD) up to `lockstep_timeout`, if one reached the runtime; whether a
        command answering it reached the drivers (or `fresh`: one did before)."""
        em = self.emulator
        fresh = self._receive(self._drain()) or fresh
        next_republish = time.perf_counter() + REPUBLISH_PERIOD
        give_up = time.perf_counter() + em.hw.lockstep_timeout
        while not self._answer_in and time.perf_counter() < give_up and not self._stop_requested:
            fresh = self._receive(self._drain(block_until=min(next_republish, give_up))) or fresh
            if not self._answer_in and time.perf_counter() >= next_republish:
                self.pub["sensor"].put(self._awaited)
                next_republish += REPUBLISH_PERIOD
        for late in self._late:
            self.pub["sensor"].put(late)
        self._late = []
        return fresh

    def _controller_gone(self) -> bool:
        """Lockstep: nothing from the controller for lockstep_timeout + controller_grace."""
        hw = self.emulator.hw
        return time.perf_counter() - self._last_heard >= hw.lockstep_timeout + hw.controller_grace

    def _run_ticks(self, n_ticks: int, packet, fresh: bool, start: float) -> str:
        """The tick loop; returns how the run ended ("duration", "fall" or "controller gone")."""
        em = self.emulator
        period = em.hw.tick_period
        trips = 0
        pushes = {p.start: p for p in em.scenario.pushes}
        overlap = em.hw.overlaps
        end, ending = "duration", None
        while em.seq < n_ticks:
            if self._stop_requested:
                end = "interrupted"
                break
            for t0, push in pushes.items():
                if abs(em.time - t0) < 0.5 * period:
                    self.recorder.event(em.seq, em.time, f"push {push.force} N for {push.duration} s on {push.link}")
            if self.lockstep:
                # Overlapped: tick n first (it needs nothing of command n), then the wait for
                # command n; serial: the wait, then the tick (module text).
                if overlap:
                    packet = em.tick()
                fresh = self._await_command(fresh)
                ending = self._lockstep_ending()
                if ending is not None and not overlap:
                    end = ending
                    break
                if ending is None and not self._answer_in and em.drive_mode == DriveMode.ARMED:
                    em.damp()  # silent for lockstep_timeout: damp now (overlapped: from the next tick)
                    trips = em.watchdog_trips
                    self.recorder.event(em.seq, em.time, f"lockstep: no command within {em.hw.lockstep_timeout} s, "
                                                         "drives in damping")
                if overlap:  # the mode the drives tick on next, after what answered packet n (module text)
                    packet.drive_mode = int(em.drive_mode)
                else:
                    packet = em.tick()
                self._publish_packet(packet)
            else:
                # Realtime: tick n's physics runs as soon as packet n is out (the command it needs,
                # due at tick n, is in by then), and packet n + 1 waits for its wall time: a packet
                # goes out on time, as a robot reads its sensors at the tick, not after the physics.
                packet = em.tick()
                if self.realtime is not None:
                    self.realtime.between_ticks()
                delay = start + em.seq * period - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
                elif delay < -period:
                    self.counters.overruns += 1
                arrivals, answered = self._arrivals(), self._published_seq  # the deadline of packet n
                self._publish_packet(packet)
                fresh = self._receive(self._handle(arrivals), answered) or fresh
            if not fresh and em.drive_mode != DriveMode.DISARMED:
                with self.counters.lock:
                    self.counters.deadline_misses += 1
            fresh = False
            if em.watchdog_trips > trips:
                trips = em.watchdog_trips
                self.recorder.event(em.seq, em.time, "watchdog: no valid command, drives in damping")
            self._publish_telemetry()
            if em.fallen:
                self.recorder.event(em.seq, em.time, f"fall: {em.fall.reason}")
                end = "fall"
                break
            if ending is not None:  # overlapped: found while waiting, after tick n was simulated
                end = ending
                break
        return end

    def _lockstep_ending(self) -> str | None:
        """Lockstep, once the wait for the answer is over: how the run ends now, if it does
        ("interrupted", "controller gone", with its event), else None."""
        em = self.emulator
        if self._stop_requested:
            return "interrupted"
        if not self._answer_in and self._controller_gone():
            self.recorder.event(em.seq, em.time, f"controller gone: nothing for {em.hw.lockstep_timeout} s "
                                                 f"+ controller_grace {em.hw.controller_grace} s")
            return "controller gone"
        return None

    def _finish(self, end: str) -> dict:
        em = self.emulator
        outcome = {"end": end, "ticks": em.seq, "time": em.time, "fallen": em.fallen,
                   "fall_time": em.fall.time if em.fall else None, "fall_reason": em.fall.reason if em.fall else None,
                   "watchdog_trips": em.watchdog_trips, "deadline_misses": self.counters.deadline_misses,
                   "rejected_messages": self.counters.rejected,
                   "refusals": dict(sorted(collections.Counter(f[1] for f in self.recorder.faults).items()))}
        if not self.lockstep:
            outcome["overruns"] = self.counters.overruns
        if em.hw.faults.active:
            outcome["faults"] = em.fault_counts()
        self.recorder.event(em.seq, em.time, f"end: {end}")
        self.recorder.meta["outcome"] = outcome
        return outcome

    def close(self) -> None:
        for sub in self.subs:
            sub.undeclare()
        for pub in self.pub.values():
            pub.undeclare()
        self.session.close()
        self.emulator.close()
