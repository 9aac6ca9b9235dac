"""The hardware as the runtime sees it: one interface, whatever is behind it.

`stepmpc.runtime.node.RuntimeNode` runs on any `Hardware`: `stepmpc.link.HardwareClient` (the
robot or the emulator over Zenoh) or `stepmpc.sim.inprocess.InProcessHardware` (the emulator in
the same process, lockstep, for tests and benchmarks). Both keep the same contract:

- `next_packet(timeout)` returns the newest sensor packet newer than the last one returned
  (older ones that queued up are skipped and counted in `skipped_packets`); TimeoutError when
  none comes within `timeout` s: the hardware stopped.
- `velocity_command()` is the walking command in force for that packet: the newest one received
  whose seq (the hardware tick it holds from; 0 from an operator's tool: at once) is not after
  the packet's; None before any command arrived. In-process it is bound to the packet exactly;
  over Zenoh a command can arrive a packet late (no order across keys), so a deterministic run
  gives the node a schedule on the packets' clock (`RuntimeNode(velocity=...)`).
- `send(command)` answers the last packet (the command's seq is that packet's: the hardware takes
  only answers to packets it sent recently, README "Faults"); `arm(action)` arms, re-arms after a
  watchdog trip, or disarms (ArmAction.DISARM: the watchdog then damps the joints).
- `rejected_messages` counts messages refused before they reached the controller.
"""

from __future__ import annotations

from typing import Callable, Protocol

from .messages import ArmAction, JointCommand, SensorPacket, VelocityCommand


class Hardware(Protocol):
    skipped_packets: int
    rejected_messages: int

    def next_packet(self, timeout: float) -> SensorPacket: ...

    def velocity_command(self) -> VelocityCommand | None: ...

    def send(self, command: JointCommand) -> None: ...

    def arm(self, action: ArmAction = ArmAction.ARM) -> None: ...

    def close(self) -> None: ...


class VelocityBinding:
    """Binds walking commands to packets: commands are offered as they arrive, and `bind(seq)`
    puts in force the newest one that holds from a tick not after `seq` (later ones wait)."""

    def __init__(self):
        self.in_force: VelocityCommand | None = None
        self._waiting: list[VelocityCommand] = []

    def offer(self, command: VelocityCommand) -> None:
        self._waiting.append(command)

    def bind(self, seq: int) -> VelocityCommand | None:
        due = [c for c in self._waiting if c.seq <= seq]
        if due:
            self.in_force = due[-1]
            self._waiting = [c for c in self._waiting if c.seq > seq]
        return self.in_force


def scenario_velocity(scenario) -> Callable[[float], VelocityCommand]:
    """A scenario's piecewise-constant walking commands (`Scenario.velocity_at`) as a function of
    the hardware time, s (seq 0): what the emulator publishes on the command key, and what a
    runtime computes from its packets' own clock so that a lockstep run does not depend on when
    that message arrives (Zenoh does not order messages across keys)."""
    def at(hw_time: float) -> VelocityCommand:
        step = scenario.velocity_at(hw_time)
        return VelocityCommand(forward=step.forward, lateral=step.lateral, yaw_rate=step.yaw_rate)
    return at
