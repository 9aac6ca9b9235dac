"""The emulator behind the runtime's hardware interface (`stepmpc.hardware.Hardware`), in the
same process and in lockstep: for tests and benchmarks that run the real `RuntimeNode` (its
arming, re-arming, health checks and disarming included) without the Zenoh link.

It keeps the emulator node's lockstep semantics (`stepmpc.sim.node`), its overlapped loop
included (`HardwareConfig.overlaps`): the robot is held at tick 0 until armed (an arm request
then acts at once); the command answering packet n arrives at tick n and acts from tick
n + latency_ticks; packet n + 1 comes out after tick n's physics. Overlapped, tick n is
simulated before packet n is handed to the runtime (it needs nothing of the answer), so that
what the runtime sends in answer (its command, an arm or disarm request) is taken after tick n,
as the node takes it: a request acts from tick n + 1. Serial, tick n is simulated at the next
`next_packet`, so a request acts at tick n. The run ends, and `next_packet` raises
TimeoutError as a silent robot would, at the scenario's duration (or `duration` s) or when the
robot falls. Packets and commands pass through the emulator's `link_faults` as on the link
(`stepmpc.sim.node`): a tick whose packet is lost (or held back) runs on, with no command, until
a packet newer than the last one arrives; the answers to that packet then arrive at the newest
tick simulated before it was handed out, as at the node they arrive at the newest packet out.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

from stepmpc.hardware import VelocityBinding
from stepmpc.messages import ArmAction, JointCommand, SensorPacket, VelocityCommand

from .emulator import Emulator


class InProcessHardware:
    """`Hardware` over an `Emulator`. `velocity(t)`: the operator's walking command at hardware
    time t, s (default: the scenario's); `on_tick(emulator)` runs after every tick's physics."""

    def __init__(self, emulator: Emulator, duration: float | None = None,
                 velocity: Callable[[float], VelocityCommand] | None = None,
                 on_tick: Callable[[Emulator], None] | None = None):
        self.emulator = emulator
        seconds = emulator.scenario.duration if duration is None else duration
        self.n_ticks = int(round(seconds * emulator.hw.tick_rate))
        self._velocity = velocity
        self._on_tick = on_tick
        self._binding = VelocityBinding()
        self._overlap = emulator.hw.overlaps
        self._packet: SensorPacket | None = None  # the packet handed to the runtime last
        self._ahead: SensorPacket | None = None  # overlapped: the packet of the tick simulated ahead
        self._arrival_tick = 0  # the tick the answer to `_packet` arrives at (the newest tick's packet)
        self.skipped_packets = 0  # never: the emulator waits for the runtime
        self.rejected_messages = 0
        self.arm_requests: list[tuple[int, ArmAction]] = []  # (arrival tick, action), as the node logs them

    def _running(self) -> None:
        """Raise TimeoutError, as a silent robot, once the run is over (its duration, a fall)."""
        em = self.emulator
        if em.fallen or em.seq >= self.n_ticks:
            raise TimeoutError("the emulated robot stopped (scenario over or fallen)")

    def _tick(self) -> SensorPacket:
        packet = self.emulator.tick()
        if self._on_tick is not None:
            self._on_tick(self.emulator)
        return packet

    def next_packet(self, timeout: float = 0.0) -> SensorPacket:
        """Packet 0 after a reset; then the next packet to arrive, ticking the physics as needed
        (module text); overlapped, its own tick is simulated before it is handed over."""
        em = self.emulator
        held = self._packet is None  # at tick 0 until armed: nothing is simulated ahead
        if held:
            self._packet = em.reset()
        else:
            newest = self._packet.seq
            while True:
                packet, self._ahead = self._ahead, None
                if packet is None:
                    self._running()
                    packet = self._tick()
                self._running()
                arrived = [p for p in em.link_faults.sensor.through(packet) if p.seq > newest]
                if arrived:  # the runtime acts on the newest packet
                    self._packet = max(arrived, key=lambda p: p.seq)
                    break
        self._arrival_tick = em.seq
        command = em.velocity_command() if self._velocity is None else self._velocity(em.time)
        self._binding.offer(dataclasses.replace(command, seq=em.seq))
        self._binding.bind(self._packet.seq)
        if self._overlap and not held:
            self._ahead = self._tick()
        return self._packet

    def velocity_command(self) -> VelocityCommand | None:
        return self._binding.in_force

    def send(self, command: JointCommand) -> None:
        """`command` arrives (through the link's faults) at the tick the packet handed out last
        arrived at; it acts from that tick + latency_ticks."""
        em = self.emulator
        for arrived in em.link_faults.commands([command]):
            em.receive(arrived, self._arrival_tick)

    def arm(self, action: ArmAction = ArmAction.ARM) -> None:
        """The request acts at once: from the tick not simulated yet (overlapped: the one after
        the packet's own, whose packet, next out, reports the drives' mode after it, as the
        node's does)."""
        self.arm_requests.append((self._arrival_tick, ArmAction(action)))
        if action == ArmAction.ARM:
            self.emulator.arm()
        else:
            self.emulator.disarm()
        if self._ahead is not None:
            self._ahead.drive_mode = int(self.emulator.drive_mode)

    def close(self) -> None:
        self.emulator.close()
