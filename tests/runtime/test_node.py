"""The runtime node's own duties, on the in-process emulator: it arms on its first packet,
re-arms after a watchdog trip while healthy, and disarms (and stops answering) when its
controller is unhealthy: a run of TSC failures or a non-finite command; it notices its commands
being refused, and says how it ended (silence, an unreachable or disarming hardware)."""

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
    said = []
    stats = run_to_end(node_on(config, hardware, say=said.append))
    assert hardware.arm_requests == [(0, ArmAction.ARM)]
    assert stats.answered == 250 and stats.rearms == 0 and not stats.disarmed_unhealthy
    assert stats.unapplied_commands == 0 and stats.end == "silent" and "went silent" in said[-1]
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


def test_notices_its_commands_being_refused_and_says_so(config):
    class ShiftedHardware(InProcessHardware):
        """Sends the answers to packets 100 to 129 naming a far-future packet (refused)."""

        def send(self, command) -> None:
            if 100 <= command.seq < 130:
                command = dataclasses.replace(command, seq=command.seq + 10**6)
            super().send(command)

    hardware = ShiftedHardware(Emulator(config, "stand"), 0.6)
    said = []
    stats = run_to_end(node_on(config, hardware, say=said.append))
    assert hardware.emulator.refusals == {"future": 30} and hardware.emulator.fall is None
    assert said[0].startswith("the hardware did not apply command 100 ")
    assert any(line.startswith("the hardware applies this runtime's commands again") for line in said)
    assert 0 < stats.unapplied_commands <= 30 and stats.rearms >= 1
    assert hardware.emulator.drive_mode == DriveMode.ARMED


def test_stops_when_the_drives_are_disarmed_from_elsewhere(config):
    hardware = InProcessHardware(Emulator(config, "stand"), 1.0,
                                 on_tick=lambda em: em.disarm() if em.seq == 100 else None)
    said = []
    stats = run_to_end(node_on(config, hardware, say=said.append))
    assert stats.end == "disarmed by the hardware" and stats.answered == 101  # packet 100 came before the disarm
    assert "not asked by this runtime" in said[-1]


def test_says_when_the_hardware_cannot_be_reached(config):
    class SilentHardware(InProcessHardware):
        def next_packet(self, timeout: float = 0.0):
            raise TimeoutError(f"no sensor packet within {timeout} s")

    said = []
    stats = run_to_end(node_on(config, SilentHardware(Emulator(config, "stand")), first_packet_timeout=0.5,
                               say=said.append))
    assert stats.end == "unreachable" and stats.answered == 0
    assert said == ["no sensor packet within 0.5 s: the hardware cannot be reached"]


def test_publishes_its_estimate_and_plan_at_the_telemetry_rate(config):
    """What the live view draws: at every telemetry tick, after the answer, the estimate the log
    holds for that packet and the LMPC plan in use; nothing in between."""
    from stepmpc.messages import EstimateAndPlan, decode, encode

    published: list[EstimateAndPlan] = []
    hardware = InProcessHardware(Emulator(config, "walk"), 1.6)  # walking from 1 s
    node = RuntimeNode(config, "lmpc", hardware, publish_estimate_plan=published.append)
    stats = run_to_end(node)
    every = config.hardware.ticks_per_telemetry
    seqs = [int(s) for s in node.rows["seq"]]
    assert [m.seq for m in published] == [s for s in seqs if s % every == 0] and len(published) >= 75
    assert stats.answered == len(seqs)
    for msg in published:
        row = seqs.index(msg.seq)
        assert msg.hw_time == node.rows["hw_time"][row]
        q = node.controller.model.configuration(msg.joint_position, msg.base_position, msg.base_quat_xyzw)
        assert np.array_equal(q, node.rows["q"][row])
        assert np.array_equal(msg.com_position, node.rows["com_position"][row])
        assert msg.stance_side == node.rows["stance_side"][row]
        if msg.has_step_target:
            assert np.array_equal(msg.step_target, node.rows["step_target"][row])
        assert decode(EstimateAndPlan, encode(msg, 3), 3).seq == msg.seq  # every one is finite, sendable
    walking = [m for m in published if m.stance_side >= 0]
    assert walking and all(m.has_step_target for m in walking)
    planned = [m for m in published if m.has_plan]
    assert planned, "no LMPC plan published while walking"
    plan_times = list(node.plans["time"])
    for msg in planned:  # the plan in use is one the log adopted, its steps as logged
        i = plan_times.index(msg.plan_time)
        assert np.array_equal(msg.plan_steps, np.stack([node.plans["step1"][i], node.plans["step2"][i]]))


def test_publishes_no_estimate_before_the_first_packet_it_could_use(config):
    class CorruptFirstHardware(InProcessHardware):
        def next_packet(self, timeout: float = 0.0):
            packet = super().next_packet(timeout)
            if packet.seq == 0:  # a telemetry tick with nothing estimated yet
                packet = dataclasses.replace(packet, joint_velocity=np.full_like(packet.joint_velocity, np.nan))
            return packet

    published = []
    hardware = CorruptFirstHardware(Emulator(config, "stand"), 0.1)
    stats = run_to_end(RuntimeNode(config, "lmpc", hardware, publish_estimate_plan=published.append))
    assert stats.rejected_packets == 1
    assert published and published[0].seq == config.hardware.ticks_per_telemetry
