"""The overlapped lockstep loop (`[hardware] lockstep_overlap`, stepmpc.sim.node): tick n is
simulated while the runtime computes command n. It runs only where that is exact for the
commands (latency_ticks - latency_jitter_ticks >= 1), and there it gives the serial loop's
physics, commands and log, byte for byte, on the link and in process, link faults included; what
answers packet n besides its command (an arm request) acts from tick n + 1, in the node and
in process alike."""

import dataclasses

import numpy as np
import pytest

from stepmpc.config import Config
from stepmpc.config.hardware import Faults, PacketFaults
from stepmpc.messages import ArmAction, DriveMode
from stepmpc.runtime.node import RuntimeNode
from stepmpc.session_log import read_log
from stepmpc.sim.emulator import Emulator
from stepmpc.sim.inprocess import InProcessHardware

LOSSY = PacketFaults(loss=0.05, duplicate=0.02, reorder=0.02)


def _hardware(config, **changes) -> Config:
    return Config({**config.sections, "hardware": dataclasses.replace(config.hardware, **changes)})


@pytest.mark.parametrize("latency, jitter, overlaps", [(1, 0, True), (1, 1, False), (0, 0, False), (2, 1, True),
                                                        (3, 3, False)])
def test_the_overlap_runs_only_where_no_command_can_act_in_its_own_tick(config, latency, jitter, overlaps):
    hw = _hardware(config, latency_ticks=latency, faults=Faults(latency_jitter_ticks=jitter)).hardware
    assert hw.lockstep_overlap and hw.overlaps == overlaps
    assert not dataclasses.replace(hw, lockstep_overlap=False).overlaps


def _in_process_run(config, overlap: bool, seconds: float = 1.6):
    """The cp-bounded runtime walking on the in-process emulator; (the commands sent, the ground
    truth after every tick, the emulator)."""
    sent, truth = [], []
    hardware = InProcessHardware(Emulator(_hardware(config, lockstep_overlap=overlap), "walk", seed=3), seconds,
                                 on_tick=lambda em: truth.append(em.ground_truth()))
    send = hardware.send
    hardware.send = lambda command: (sent.append(command), send(command))
    node = RuntimeNode(config, "cp-bounded", hardware)
    try:
        node.run()
    finally:
        node.close()
    return sent, truth, hardware


def _same_messages(a: list, b: list) -> bool:
    def fields(msg):
        return [np.asarray(getattr(msg, f.name)) for f in dataclasses.fields(msg)]

    return len(a) == len(b) and all(all(np.array_equal(x, y) for x, y in zip(fields(m), fields(n)))
                                    for m, n in zip(a, b))


@pytest.mark.parametrize("faults", [Faults(), Faults(sensor=LOSSY, command=LOSSY)], ids=["no faults", "link faults"])
def test_in_process_the_overlapped_loop_gives_the_serial_loops_commands_and_physics(config, faults):
    faulty = _hardware(config, faults=faults)
    serial_sent, serial_truth, serial = _in_process_run(faulty, overlap=False)
    sent, truth, overlapped = _in_process_run(faulty, overlap=True)
    assert len(truth) == 800 and overlapped.emulator.fall is None
    assert _same_messages(sent, serial_sent) and _same_messages(truth, serial_truth)
    assert overlapped.arm_requests == serial.arm_requests == [(0, ArmAction.ARM)]
    assert overlapped.emulator.fault_counts() == serial.emulator.fault_counts()
    if faults.sensor.active:
        assert overlapped.emulator.fault_counts()["sensor_lost"] > 0


class _SilentFor(InProcessHardware):
    """Loses the runtime's commands answering packets in `silent` (a stalled controller, as the
    drives see it); records the drive mode each tick ran in."""

    def __init__(self, emulator, duration, silent: range):
        self.modes: list[int] = []
        super().__init__(emulator, duration, on_tick=lambda em: self.modes.append(em.drive_mode))
        self.silent = silent

    def send(self, command) -> None:
        if command.seq not in self.silent:
            super().send(command)


@pytest.mark.parametrize("overlap", [True, False], ids=["overlapped", "serial"])
def test_a_rearm_answering_packet_n_acts_from_tick_n_plus_one_overlapped_at_n_serial(config, overlap):
    hw = config.hardware
    window = round(hw.watchdog_timeout * hw.tick_rate)
    hardware = _SilentFor(Emulator(_hardware(config, lockstep_overlap=overlap), "stand"), 0.6,
                          range(100, 100 + 2 * window))
    node = RuntimeNode(config, "cp-bounded", hardware)
    try:
        stats = node.run()
    finally:
        node.close()
    modes = np.array(hardware.modes)
    # The watchdog trips in the first tick its silence since command 99 (arrived at tick 99)
    # exceeds the timeout, in either loop: the lost commands change nothing.
    trip = next(n for n in range(100, 200) if (n - 99) * hw.tick_period > hw.watchdog_timeout)
    assert modes[trip - 1] == DriveMode.ARMED and modes[trip] == DriveMode.DAMPING
    # Its packet (trip + 1) says damping; the re-arm answering it arrives at tick trip + 1 and
    # acts there (serial) or from the next tick (overlapped), and the packet after it says armed.
    assert hardware.arm_requests == [(0, ArmAction.ARM), (trip + 1, ArmAction.ARM)] and stats.rearms == 1
    armed_again = trip + 1 + overlap
    assert (modes[trip:armed_again] == DriveMode.DAMPING).all() and modes[armed_again] == DriveMode.ARMED
    assert hardware.emulator.watchdog_trips == 1 and hardware.emulator.fall is None


def _stander_log(tmp_path, config_copy, sim_process, name: str, overlap: bool, faults: dict):
    config_dir = config_copy({"hardware.toml": {"lockstep_timeout": 10.0, "lockstep_overlap": overlap, **faults}},
                             name=name).directory
    path = tmp_path / f"{name}.npz"
    sim = sim_process(config_dir, "push", "--duration", "1.1", "--seed", "4", "--log", str(path), tools=False)
    packet = sim.client.next_packet(timeout=30.0)
    sim.client.arm()
    sim.stand_until(packet, 550)
    sim.finish()
    return path


@pytest.mark.parametrize("faults", [{}, {"faults.sensor.loss": 0.05, "faults.command.loss": 0.05,
                                         "faults.sensor.reorder": 0.02, "faults.command.duplicate": 0.02}],
                         ids=["no faults", "link faults"])
def test_over_the_link_the_overlapped_loop_gives_the_serial_loops_log(tmp_path, config_copy, sim_process, faults):
    serial = read_log(_stander_log(tmp_path, config_copy, sim_process, "serial", False, faults))
    overlapped = read_log(_stander_log(tmp_path, config_copy, sim_process, "overlapped", True, faults))
    assert serial.meta.pop("lockstep_loop") == "serial" and overlapped.meta.pop("lockstep_loop") == "overlapped"
    assert overlapped.meta == serial.meta
    assert overlapped.streams.keys() == serial.streams.keys()
    for name, stream in serial.streams.items():
        assert stream.keys() == overlapped.streams[name].keys(), name
        for key, values in stream.items():
            assert np.array_equal(overlapped.streams[name][key], values), f"{name}/{key}"
    assert len(serial.streams["truth"]["seq"]) == 551
    if faults:
        assert serial.meta["outcome"]["faults"]["sensor_lost"] > 0
