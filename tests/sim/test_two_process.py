"""The emulator as a second process over Zenoh on loopback, in lockstep: a PD stander holds the
robot up; latency, watchdog, malformed packets; identical logs for identical seeds."""

import time

import numpy as np

from stepmpc.link import subscribe
from stepmpc.messages import CHECKSUM, HEADER, SCHEMA_VERSION, DriveMode, JointCommand, encode, seal
from stepmpc.session_log import read_log

from .conftest import stand_command


def _arm_and_first_packet(sim):
    packet = sim.client.next_packet(timeout=30.0)
    sim.client.arm()
    return packet


def _telemetry_of(sim, name: str, seq: int, timeout: float = 5.0):
    """The `name` message (status, ground_truth) of tick `seq`, which follows that tick's sensor
    packet on the link."""
    deadline = time.perf_counter() + timeout
    while time.perf_counter() < deadline:
        msg = sim.client.get(name)
        if msg is not None and msg.seq >= seq:
            assert msg.seq == seq, f"{name} of tick {seq} skipped (got {msg.seq})"
            return msg
        time.sleep(0.001)
    raise TimeoutError(f"no {name} for tick {seq} within {timeout} s")


def test_pd_stander_holds_the_robot_up(tmp_path, config_copy, sim_process):
    sim = sim_process(config_copy().directory, "stand", "--duration", "3", "--log", str(tmp_path / "s.npz"))
    counts = {name: 0 for name in ("sensor", "status", "ground_truth", "velocity")}

    def count(name):
        def on_bytes(_data):
            counts[name] += 1
        return on_bytes

    subs = [subscribe(sim.client.session, getattr(sim.client.keys, name), count(name)) for name in counts]
    packet = _arm_and_first_packet(sim)
    packet = sim.stand_until(packet, 1500)
    truth = _telemetry_of(sim, "ground_truth", packet.seq - packet.seq % sim.config.hardware.ticks_per_telemetry)
    outcome = sim.finish()
    for sub in subs:
        sub.undeclare()
    assert not outcome["fallen"] and outcome["deadline_misses"] == 0 and outcome["end"] == "duration"
    # The link carries a sensor packet every tick and the slow telemetry at its rate (the status
    # also when the drives change: at the arm), the log every message at every tick.
    every = sim.config.hardware.ticks_per_telemetry
    assert counts["sensor"] >= 1501
    assert 1500 // every <= counts["ground_truth"] <= 1500 // every + 2
    assert 1500 // every <= counts["status"] <= 1500 // every + 4
    assert 1500 // every <= counts["velocity"] <= 1500 // every + 2
    assert truth.base_position[2] > 0.58
    assert truth.contact.tolist() == [1.0, 1.0]
    weight = 9.81 * sum(link.mass for link in sim.config.robot.links)
    assert abs(truth.foot_wrench[:, 2].sum() - weight) < 0.1 * weight
    log = read_log(tmp_path / "s.npz")
    assert log.meta["state_source"] == "sensors" and log.meta["timing"] == "lockstep"
    assert len(log["sensor"]["seq"]) == 1501 and log["truth"]["base_position"][-1, 2] > 0.58


def test_command_takes_effect_latency_ticks_later(config_copy, sim_process):
    latency = 3
    config_dir = config_copy({"hardware.toml": {"latency_ticks": latency}}).directory
    sim = sim_process(config_dir, "stand", "--duration", "0.1")
    packet = _arm_and_first_packet(sim)
    marked, tau = 10, 7.0
    seen = {}
    while packet.seq < 50:  # the whole run (0.1 s)
        command = JointCommand(seq=packet.seq)
        if packet.seq == marked:
            command.tau_ff[5] = tau  # left shoulder pitch: no gravity load worth mentioning, no PD
        sim.client.send(command)
        packet = sim.client.next_packet()
        seen[packet.seq] = (packet.last_command_seq, packet.joint_torque[5])
    sim.finish()
    first = min(seq for seq, (_, torque) in seen.items() if torque == tau)
    # Command n is applied during tick n + latency, which ends at packet n + latency + 1.
    assert first == marked + latency + 1
    assert seen[first][0] == marked
    assert seen[first + 1][1] == 0.0
    assert all(last == seq - latency - 1 for seq, (last, _) in seen.items() if seq > latency + 1)


def test_silence_damps_at_once_and_reports_until_rearmed(tmp_path, config_copy, sim_process):
    config_dir = config_copy({"hardware.toml": {"lockstep_timeout": 0.03}}).directory
    sim = sim_process(config_dir, "stand", "--duration", "1", "--log", str(tmp_path / "w.npz"))
    hw = sim.config.hardware
    packet = _arm_and_first_packet(sim)
    packet = sim.stand_until(packet, 40)
    last_sent = packet.seq - 1
    while packet.drive_mode == DriveMode.ARMED:  # silence: the emulator ticks on lockstep timeouts
        packet = sim.client.next_packet()
    # In lockstep the first tick without an answer (one lockstep timeout) runs in damping, not the
    # watchdog timeout's ticks later (one lockstep timeout each: a long wait with a dead controller).
    assert packet.drive_mode == DriveMode.DAMPING
    assert packet.seq == last_sent + 2
    packet = sim.client.next_packet()
    while packet.seq % hw.ticks_per_telemetry:  # the ground truth goes out with the telemetry
        packet = sim.client.next_packet()
    truth = _telemetry_of(sim, "ground_truth", packet.seq)
    expected = -hw.damping_gain * truth.joint_velocity
    assert np.abs(packet.joint_torque - expected).max() < 0.5
    status = sim.client.get("status")
    assert status.drive_mode == DriveMode.DAMPING and status.watchdog_trips == 1
    for _ in range(3):  # commands alone do not re-arm
        sim.client.send(stand_command(sim.config, packet))
        packet = sim.client.next_packet()
    assert packet.drive_mode == DriveMode.DAMPING
    sim.client.arm()
    while packet.drive_mode != DriveMode.ARMED:
        sim.client.send(stand_command(sim.config, packet))
        packet = sim.client.next_packet()
    packet = sim.stand_until(packet, 500)  # to the end of the run (1 s)
    outcome = sim.finish()
    assert outcome["watchdog_trips"] == 1
    assert any("drives in damping" in text for text in read_log(tmp_path / "w.npz")["event"]["text"])


def test_malformed_packets_are_rejected_counted_and_survived(tmp_path, config_copy, sim_process):
    sim = sim_process(config_copy().directory, "stand", "--duration", "0.2", "--log", str(tmp_path / "m.npz"))
    robot_id = sim.config.hardware.link.robot_id
    packet = _arm_and_first_packet(sim)
    good = encode(JointCommand(seq=0), robot_id)
    nan = bytearray(good)
    nan[HEADER.size:HEADER.size + 8] = np.float64(np.nan).tobytes()
    bad = [good[:4] + (SCHEMA_VERSION + 1).to_bytes(2, "little") + good[6:], good[:17], bytes(nan),
           seal(bytes(nan)[:-CHECKSUM.size]), encode(JointCommand(seq=0), robot_id + 1), b""]
    while packet.seq < 100:
        if packet.seq == 20:
            for data in bad:
                sim.client.command.put_bytes(data)
        sim.client.send(stand_command(sim.config, packet))
        packet = sim.client.next_packet()
    outcome = sim.finish()
    assert outcome["rejected_messages"] == len(bad) and outcome["ticks"] == 100
    faults = read_log(tmp_path / "m.npz")["fault"]
    assert sorted(faults["reason"]) == sorted(["version", "size", "checksum", "non_finite", "robot_id", "size"])


def test_realtime_misses_are_the_packets_not_answered_before_the_next(tmp_path, config_copy, sim_process):
    # Realtime pacing takes the commands from Zenoh's queue at each deadline (packet n + 1 going
    # out). However fast this machine is, the count must be the log's: the armed ticks n with no
    # command answering packet n arriving at tick n; and a packet left unanswered is always one.
    sim = sim_process(config_copy().directory, "stand", "--realtime", "--duration", "1", "--log", str(tmp_path / "r.npz"))
    packet = _arm_and_first_packet(sim)
    unanswered = set(range(100, 500, 50))
    while packet.seq < 499:
        if packet.drive_mode == DriveMode.DAMPING:  # this process stalled 20 ms (a loaded machine): re-arm
            sim.client.arm()
        if packet.seq not in unanswered:
            sim.client.send(stand_command(sim.config, packet))
        packet = sim.client.next_packet()
    outcome = sim.finish()
    assert outcome["end"] == "duration" and outcome["ticks"] == 500
    assert outcome["scheduling"]["policy"] in ("fifo", "normal")
    log = read_log(tmp_path / "r.npz")
    command, status = log["command"], log["status"]
    assert (command["arrival_tick"] >= command["seq"]).all()  # never before its packet went out
    answered_in_time = set(command["seq"][command["arrival_tick"] == command["seq"]].tolist())
    # Status k follows tick k - 1; misses count while armed or damping (a watchdog trip under load).
    expected = status["seq"][status["drive_mode"] != DriveMode.DISARMED] - 1
    misses = [n for n in expected.tolist() if n >= 0 and n not in answered_in_time]
    assert outcome["deadline_misses"] == len(misses)
    assert unanswered <= set(misses)


def _lockstep_log(tmp_path, config_copy, sim_process, name, seed):
    config_dir = config_copy({"hardware.toml": {"lockstep_timeout": 10.0}}, name=name).directory
    path = tmp_path / f"{name}.npz"
    sim = sim_process(config_dir, "push", "--duration", "1.1", "--seed", str(seed), "--log", str(path),
                      tools=False)
    sim.stand_until(_arm_and_first_packet(sim), 550)
    sim.finish()
    return path


def test_two_lockstep_runs_with_the_same_seed_give_identical_logs(tmp_path, config_copy, sim_process):
    a = _lockstep_log(tmp_path, config_copy, sim_process, "a", 4)
    b = _lockstep_log(tmp_path, config_copy, sim_process, "b", 4)
    c = _lockstep_log(tmp_path, config_copy, sim_process, "c", 5)
    assert a.read_bytes() == b.read_bytes()
    log_a, log_c = read_log(a), read_log(c)
    assert not np.array_equal(log_a["sensor"]["joint_position"], log_c["sensor"]["joint_position"])
    assert np.abs(log_a["truth"]["push_force"][:, 0]).max() == 140.0


def test_through_a_router_in_client_mode(config_copy, sim_process):
    import subprocess
    import sys

    from stepmpc.link import free_tcp_endpoint

    router_endpoint = free_tcp_endpoint()
    config_dir = config_copy({"hardware.toml": {"link.mode": "client", "link.connect": [router_endpoint]}}).directory
    router = subprocess.Popen([sys.executable, "-m", "stepmpc.app.cli", "--config", str(config_dir), "router",
                               "--listen", router_endpoint], stdout=subprocess.PIPE, text=True)
    try:
        assert "listening" in router.stdout.readline()
        sim = sim_process(config_dir, "stand", "--duration", "0.2", via=router_endpoint)
        sim.stand_until(_arm_and_first_packet(sim), 100)
        outcome = sim.finish()
    finally:
        router.kill()
        router.communicate()
    assert outcome["ticks"] == 100 and outcome["deadline_misses"] == 0
