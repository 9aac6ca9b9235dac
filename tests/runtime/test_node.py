"""The runtime node's own duties, on the in-process emulator: it arms on its first packet,
re-arms after a watchdog trip while healthy, and disarms (and stops answering) when its
controller is unhealthy: a run of TSC failures or a non-finite command."""

import dataclasses

import numpy as np

from stepmpc.messages import ArmAction, DriveMode
from stepmpc.runtime.node import RuntimeNode
from stepmpc.sim.emulator import Emulator
from stepmpc.sim.inprocess import InProcessHardware


class LossyHardware(InProcessHardware):
    """Loses the commands answering packets in [first, last) (a stalled controller, as the
    drives see it)."""

    def __init__(self, emulator, duration, first: int, last: int):
        super().__init__(emulator, duration)
        self.lost = range(first, last)

    def send(self, command) -> None:
        if command.seq not in self.lost:
            super().send(command)


def node_on(config, hardware, **kwargs) -> RuntimeNode:
    return RuntimeNode(config, "cp-bounded", hardware, **kwargs)


def run_to_end(node: RuntimeNode):
    """Run the node until its hardware stops; close it; its statistics."""
    try:
        return node.run()
    finally:
        node.close()


def test_arms_on_its_first_packet_and_answers_every_packet(config):
    hardware = InProcessHardware(Emulator(config, "stand"), 0.5)
    stats = run_to_end(node_on(config, hardware))
    assert hardware.arm_requests == [(0, ArmAction.ARM)]
    assert stats.answered == 250 and stats.rearms == 0 and not stats.disarmed_unhealthy
    assert hardware.emulator.drive_mode == DriveMode.ARMED and hardware.emulator.watchdog_trips == 0


def test_rearms_after_a_watchdog_trip(config):
    silence_ticks = 2 * int(round(config.hardware.watchdog_timeout * config.hardware.tick_rate))
    hardware = LossyHardware(Emulator(config, "stand"), 1.0, 100, 100 + silence_ticks)
    stats = run_to_end(node_on(config, hardware))
    assert hardware.emulator.watchdog_trips == 1
    assert stats.rearms == 1 and [a for _, a in hardware.arm_requests] == [ArmAction.ARM, ArmAction.ARM]
    assert hardware.arm_requests[1][0] > 100  # after the trip
    assert hardware.emulator.drive_mode == DriveMode.ARMED and hardware.emulator.fall is None


def test_disarms_after_a_run_of_tsc_failures(config):
    hardware = InProcessHardware(Emulator(config, "stand"), 1.0)
    node = node_on(config, hardware, max_consecutive_failures=20)
    solve = node.controller.tsc.solve
    ticks = []

    def failing_from_tick_100(q, v, ref):
        ticks.append(None)
        result = solve(q, v, ref)
        return dataclasses.replace(result, ok=False) if len(ticks) > 100 else result

    node.controller.tsc.solve = failing_from_tick_100
    stats = run_to_end(node)
    assert stats.disarmed_unhealthy
    assert stats.answered == 100 + 19  # the 20th failure in a row is not answered
    assert hardware.arm_requests[-1][1] == ArmAction.DISARM
    assert hardware.emulator.drive_mode == DriveMode.DISARMED


def test_disarms_at_once_on_a_non_finite_command(config):
    hardware = InProcessHardware(Emulator(config, "stand"), 1.0)
    node = node_on(config, hardware)
    solve = node.controller.tsc.solve
    ticks = []

    def nan_torque_at_tick_50(q, v, ref):
        ticks.append(None)
        result = solve(q, v, ref)
        if len(ticks) == 50:
            result = dataclasses.replace(result, tau=np.full_like(result.tau, np.nan))
        return result

    node.controller.tsc.solve = nan_torque_at_tick_50
    stats = run_to_end(node)
    assert stats.disarmed_unhealthy and stats.answered == 49
    assert hardware.arm_requests[-1][1] == ArmAction.DISARM


def test_a_refused_packet_is_counted_and_the_previous_command_held(config):
    class CorruptHardware(InProcessHardware):
        def next_packet(self, timeout: float = 0.0):
            packet = super().next_packet(timeout)
            if packet.seq == 30:
                packet = dataclasses.replace(packet, joint_velocity=np.full_like(packet.joint_velocity, np.nan))
            return packet

    hardware = CorruptHardware(Emulator(config, "stand"), 0.2)
    stats = run_to_end(node_on(config, hardware))
    assert stats.rejected_packets == 1 and not stats.disarmed_unhealthy
    assert hardware.emulator.fall is None
