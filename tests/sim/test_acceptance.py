"""The emulator process (`stepmpc sim`, lockstep) against hostile and vanishing controllers: every
hostile frame on the command and arm keys refused, counted by reason and logged, never applied,
never locking the controller out; a controller that goes away damps the drives at once and ends
the run after the grace; SIGTERM (and SIGINT, even when inherited ignored) ends it with its log."""

import signal

import numpy as np
import pytest

from stepmpc.messages import CHECKSUM, HEADER, KINDS, ArmRequest, DriveMode, JointCommand, encode, seal
from stepmpc.session_log import read_log

from .conftest import corrupted_frame, stand_command

HOSTILE_TICK = 60
FUZZED_FRAMES = 150  # per key: seeded, so the same frames every run


def _fuzzed(rng: np.random.Generator, good: bytes, robot_id: int) -> bytes:
    """One malformed frame derived from `good`: corrupted (`corrupted_frame`), or re-sealed (a
    valid checksum: forged) with another robot id, a payload size not the kind's, or NaN or
    infinity in the timestamp and a payload float."""
    way = rng.integers(4)
    if way == 0:
        return corrupted_frame(rng, good)
    body = bytearray(good[:-CHECKSUM.size])
    if way == 1:
        body[8:10] = int((robot_id + rng.integers(1, 100)) % 65536).to_bytes(2, "little")
    elif way == 2:
        body[12:16] = int(rng.integers(len(body), 2**32)).to_bytes(4, "little")
    else:
        offset = HEADER.size + 8 * int(rng.integers(0, (len(body) - HEADER.size) // 8))
        body[offset:offset + 8] = np.float64(rng.choice([np.nan, np.inf, -np.inf])).tobytes()
        body[24:32] = np.float64(np.nan).tobytes()  # the timestamp too: refused even where the hit is an int64
    return seal(bytes(body))


def test_hostile_frames_are_refused_counted_logged_and_never_applied(tmp_path, config_copy, sim_process):
    sim = sim_process(config_copy().directory, "stand", "--duration", "0.3", "--log", str(tmp_path / "h.npz"))
    robot_id, window = sim.config.hardware.link.robot_id, round(sim.config.hardware.watchdog_timeout * 500)
    rng = np.random.default_rng(13)
    hostile = np.full(18, 99.0)  # a hostile command's feed-forward torque: never in the log's commands

    def command(seq):
        return JointCommand(seq=seq, tau_ff=hostile)

    well_formed = {"future": [command(HOSTILE_TICK + 1), command(HOSTILE_TICK + 10**9), command(2**62)],
                   "stale": [command(HOSTILE_TICK - window - 1), command(-5)],
                   "repeated": [command(HOSTILE_TICK - 1), command(HOSTILE_TICK - window)],
                   "invalid": [JointCommand(seq=HOSTILE_TICK, tau_ff=hostile, kd=np.full(18, -1.0))]}
    garbage_arm = [ArmRequest(seq=1000 + i, action=action) for i, action in enumerate((2, -1, 7, 2**40))]
    other_kinds = [encode(kind(), robot_id) for kind in KINDS if kind not in (JointCommand, ArmRequest)]
    fuzz_command = [_fuzzed(rng, encode(command(2**40), robot_id), robot_id) for _ in range(FUZZED_FRAMES)]
    fuzz_arm = [_fuzzed(rng, encode(ArmRequest(seq=5, action=0), robot_id), robot_id) for _ in range(FUZZED_FRAMES)]

    packet = sim.client.next_packet(timeout=30.0)
    sim.client.arm()
    while packet.seq < 150:
        if packet.seq == HOSTILE_TICK:  # before the answer to the packet: the lockstep emulator is waiting for it
            for commands in well_formed.values():
                for c in commands:
                    sim.client.send(c)
            for data in other_kinds + fuzz_command:
                sim.client.command.put_bytes(data)
            for request in garbage_arm:
                sim.client.arm_pub.put(request)
            for data in other_kinds + fuzz_arm:
                sim.client.arm_pub.put_bytes(data)
        sim.client.send(stand_command(sim.config, packet))
        packet = sim.client.next_packet()
        assert packet.drive_mode == DriveMode.ARMED  # garbage arm frames once made the robot go limp
    outcome = sim.finish()
    sent = sum(map(len, well_formed.values())) + len(garbage_arm) + 2 * len(other_kinds) + 2 * FUZZED_FRAMES
    assert outcome["ticks"] == 150 and outcome["deadline_misses"] == 0 and outcome["watchdog_trips"] == 0
    refusals = outcome["refusals"]
    assert sum(refusals.values()) == sent
    for reason, commands in well_formed.items():
        assert refusals[reason] == len(commands), reason
    assert refusals["arm_action"] == len(garbage_arm)
    assert refusals["kind"] >= 2 * len(other_kinds)
    assert set(refusals) <= {"future", "stale", "repeated", "invalid", "arm_action", "magic", "version", "checksum",
                             "kind", "robot_id", "size", "non_finite"}
    log = read_log(tmp_path / "h.npz")
    assert len(log["fault"]["reason"]) == sent
    assert log["command"]["seq"].tolist() == list(range(150))  # the stander's, each taken at its packet
    assert not (log["command"]["tau_ff"] == 99.0).any()
    status = log["status"]
    assert status["refused_future"][-1] == 3 and status["refused_stale"][-1] == 2
    assert status["refused_repeated"][-1] == 2 and status["refused_invalid"][-1] == 1
    assert status["refused_arm"][-1] == len(garbage_arm)
    assert status["rejected_messages"][-1] == sent - sum(refusals[r] for r in ("future", "stale", "repeated",
                                                                             "invalid", "arm_action"))


@pytest.mark.parametrize("overlap", [True, False], ids=["overlapped", "serial"])
def test_a_vanished_lockstep_controller_damps_at_once_then_ends_the_run_with_its_log(tmp_path, config_copy,
                                                                                    sim_process, overlap):
    hardware = {"lockstep_timeout": 0.05, "controller_grace": 0.3, "lockstep_overlap": overlap}
    sim = sim_process(config_copy({"hardware.toml": hardware}).directory, "stand", "--duration", "600",
                      "--log", str(tmp_path / "g.npz"))
    packet = sim.client.next_packet(timeout=30.0)
    sim.client.arm()
    sim.stand_until(packet, 30)  # and no more: the controller is gone at packet 30
    outcome = sim.finish(returncode=1)
    assert outcome["end"] == "controller gone" and not outcome["fallen"]
    log = read_log(tmp_path / "g.npz")
    events = log["event"]["text"].tolist()
    damped = next(i for i, text in enumerate(events) if text.startswith("lockstep: no command"))
    # Serial, tick 30 waits for its command and runs damped; overlapped it ran before the wait,
    # and the damping acts from tick 31. Either way packet 31, out after the wait, says damping.
    assert log["event"]["tick"][damped] == 30 + overlap and events[-2].startswith("controller gone")
    sensor = log["sensor"]
    assert sensor["drive_mode"][sensor["seq"] == 31].tolist() == [DriveMode.DAMPING]
    assert sensor["drive_mode"][sensor["seq"] == 30].tolist() == [DriveMode.ARMED]
    assert log.meta["lockstep_loop"] == ("overlapped" if overlap else "serial")
    status = log["status"]
    assert status["drive_mode"][-1] == DriveMode.DAMPING
    # Misses go on being counted in damping: one per lockstep timeout from the damping to the end.
    assert status["deadline_misses"][-1] == outcome["ticks"] - 30 >= 3


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_ends_the_run_with_its_log_even_with_sigint_ignored_at_start(tmp_path, config_copy, sim_process,
                                                                             sig):
    # A shell's background job starts with SIGINT ignored: the session's SIGINT once went unheard,
    # the emulator was killed 10 s later and its log lost.
    sim = sim_process(config_copy().directory, "stand", "--duration", "600", "--log", str(tmp_path / "t.npz"),
                      preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    packet = sim.client.next_packet(timeout=30.0)
    sim.client.arm()
    sim.stand_until(packet, 50)
    sim.process.send_signal(sig)
    outcome = sim.finish()
    assert outcome["end"] == "interrupted" and outcome["ticks"] >= 50
    assert len(read_log(tmp_path / "t.npz")["sensor"]["seq"]) == outcome["ticks"] + 1
