"""The emulator behind the runtime's hardware interface (`stepmpc.hardware.Hardware`), in the
same process and in lockstep: for tests and benchmarks that run the real `RuntimeNode` (its
arming, re-arming, health checks and disarming included) without the Zenoh link.

It keeps the emulator node's lockstep semantics (`stepmpc.sim.node`): the robot is held at tick 0
until armed; the command answering packet n arrives at tick n and acts from tick
n + latency_ticks; packet n + 1 comes out after tick n's physics. The run ends, and
`next_packet` raises TimeoutError as a silent robot would, at the scenario's duration (or
`duration` s) or when the robot falls. Packets and commands pass through the emulator's
`link_faults` as on the link (`stepmpc.sim.node`): a tick whose packet is lost (or held back)
runs on, with no command, until a packet newer than the last one arrives.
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
        self._packet: SensorPacket | None = None
        self._command: JointCommand | None = None
        self.skipped_packets = 0  # never: the emulator waits for the runtime
        self.rejected_messages = 0
        self.arm_requests: list[tuple[int, ArmAction]] = []  # (tick, action), as the node logs them

    def next_packet(self, timeout: float = 0.0) -> SensorPacket:
        """Packet 0 after a reset; then tick the physics with the command sent, and the next one."""
        em = self.emulator
        if self._packet is None:
            self._packet = em.reset()
        else:
            newest = self._packet.seq
            while True:
                if em.fallen or em.seq >= self.n_ticks:
                    raise TimeoutError("the emulated robot stopped (scenario over or fallen)")
                for command in em.link_faults.commands([self._command] if self._command is not None else []):
                    em.receive(command)
                self._command = None
                packet = em.tick()
                if self._on_tick is not None:
                    self._on_tick(em)
                if em.fallen or em.seq >= self.n_ticks:
                    raise TimeoutError("the emulated robot stopped (scenario over or fallen)")
                arrived = [p for p in em.link_faults.sensor.through(packet) if p.seq > newest]
                if arrived:  # the runtime acts on the newest packet
                    self._packet = max(arrived, key=lambda p: p.seq)
                    break
        command = em.velocity_command() if self._velocity is None else self._velocity(em.time)
        self._binding.offer(dataclasses.replace(command, seq=em.seq))
        self._binding.bind(self._packet.seq)
        return self._packet

    def velocity_command(self) -> VelocityCommand | None:
        return self._binding.in_force

    def send(self, command: JointCommand) -> None:
        self._command = command

    def arm(self, action: ArmAction = ArmAction.ARM) -> None:
        self.arm_requests.append((self.emulator.seq, ArmAction(action)))
        if action == ArmAction.ARM:
            self.emulator.arm()
        else:
            self.emulator.disarm()

    def close(self) -> None:
        self.emulator.close()
