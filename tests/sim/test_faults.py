"""Fault injection (`[hardware.faults]`, stepmpc.sim.faults): each fault does what its key says,
a fault that is off draws nothing, and a run with faults is deterministic for its seed."""

import dataclasses

import numpy as np
import pytest

from stepmpc.config import Config, ConfigError
from stepmpc.config.hardware import Faults, PacketFaults
from stepmpc.messages import JointCommand
from stepmpc.model import GRAVITY
from stepmpc.runtime.node import RuntimeNode
from stepmpc.sim.emulator import Emulator
from stepmpc.sim.faults import PacketStream, fault_rng
from stepmpc.sim.inprocess import InProcessHardware


def _with_faults(config, encoder=None, imu=None, **faults) -> Config:
    hw = config.hardware
    changes = {"faults": Faults(**faults)}
    if encoder is not None:
        changes["encoder"] = dataclasses.replace(hw.encoder, **encoder)
    if imu is not None:
        changes["imu"] = dataclasses.replace(hw.imu, **imu)
    return Config({**config.sections, "hardware": dataclasses.replace(hw, **changes)})


def _lost_flags(faults: PacketFaults, n: int, seed: int = 0) -> np.ndarray:
    stream = PacketStream(faults, fault_rng(seed, 1))
    return np.array([not stream.through(i) for i in range(n)])


def test_a_stream_without_faults_passes_everything_and_draws_nothing():
    rng = fault_rng(0, 1)
    before = rng.bit_generator.state
    stream = PacketStream(PacketFaults(), rng)
    assert [stream.through(i) for i in range(100)] == [[i] for i in range(100)]
    assert rng.bit_generator.state == before


def test_independent_loss_has_the_configured_rate():
    n, p = 20000, 0.05
    rate = _lost_flags(PacketFaults(loss=p), n).mean()
    assert abs(rate - p) < 4 * np.sqrt(p * (1 - p) / n), rate


def test_bursts_lose_whole_runs_of_burst_length():
    lost = _lost_flags(PacketFaults(burst_rate=0.01, burst_length=7), 20000)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], lost.astype(int), [0]])))
    runs = edges[1::2] - edges[::2]
    assert runs.size > 50
    assert np.all(runs % 7 == 0), runs  # back-to-back bursts join into one run


def test_duplicated_and_reordered_packets():
    duplicate = PacketStream(PacketFaults(duplicate=1.0), fault_rng(0, 1))
    assert [duplicate.through(i) for i in range(3)] == [[0, 0], [1, 1], [2, 2]]
    reorder = PacketStream(PacketFaults(reorder=1.0), fault_rng(0, 1))
    # Held back, it arrives after the next one (at most one held at a time).
    assert [reorder.through(i) for i in range(4)] == [[], [1, 0], [], [3, 2]]
    assert reorder.counts == {"lost": 0, "duplicated": 0, "reordered": 2}


def test_a_held_packet_arrives_even_when_the_next_is_lost():
    stream = PacketStream(PacketFaults(reorder=1.0), fault_rng(0, 1))
    assert stream.through(0) == []
    stream.faults = PacketFaults(loss=1.0)
    assert stream.through(1) == [0]


def test_encoder_offset_imu_bias_and_noise_scale_reach_the_sensor_packet(config):
    names = list(config.robot.actuated_joint_names)
    faulty = _with_faults(config, encoder={"position_std": 0.0, "position_resolution": 0.0},
                          encoder_offset={names[3]: 0.01}, imu_gyro_bias=(0.002, -0.001, 0.0),
                          imu_accel_bias=(0.1, 0.0, -0.2), imu_noise_scale=0.0)
    with Emulator(faulty, "stand", seed=3) as em:
        packet, truth = em.reset(), em.ground_truth()
        offset = packet.joint_position - truth.joint_position
        assert offset[3] == pytest.approx(0.01, abs=1e-12)
        assert np.all(np.delete(offset, 3) == 0.0)
        # At rest on the ground at reset: the gyro reads its bias, the accelerometer gravity plus its bias.
        np.testing.assert_allclose(packet.imu_angular_velocity, [0.002, -0.001, 0.0], atol=1e-12)
        rotation = em._physics_state().base_rotation
        np.testing.assert_allclose(packet.imu_linear_acceleration - rotation.T @ [0.0, 0.0, GRAVITY],
                                   [0.1, 0.0, -0.2], atol=1e-3)
        for _ in range(20):  # noise scale 0: the IMU's noise and bias walks are gone
            em.tick()
        np.testing.assert_array_equal(em.gyro_bias, [0.002, -0.001, 0.0])


def test_an_encoder_offset_for_an_unknown_joint_is_refused(config):
    with pytest.raises(ConfigError, match="faults.encoder_offset.knee"):
        Emulator(_with_faults(config, encoder_offset={"knee": 0.01}), "stand")


def test_derated_drives_saturate_lower(config):
    with Emulator(config, "stand") as nominal:
        limit = nominal.effort_limit.copy()
    with Emulator(_with_faults(config, torque_limit_scale=0.6), "stand") as em:
        em.reset()
        em.arm()
        n = len(limit)
        huge = JointCommand(seq=0, tau_ff=np.full(n, 1e4), q_des=np.zeros(n), qd_des=np.zeros(n),
                            kp=np.zeros(n), kd=np.zeros(n))
        em.tick(huge)
        packet = em.tick()
        np.testing.assert_allclose(np.abs(packet.joint_torque), 0.6 * limit)


def _applied_lags(config, jitter: int, ticks: int = 400) -> tuple[np.ndarray, int]:
    """Per packet k, (k - 1) minus the seq of the command applied in the tick that ended at k,
    with a command answering every packet; and the commands superseded."""
    with Emulator(_with_faults(config, latency_jitter_ticks=jitter), "stand", seed=5) as em:
        em.reset()
        em.arm()
        lags = []
        n = len(em.effort_limit)
        for _ in range(ticks):
            command = JointCommand(seq=em.seq, tau_ff=np.zeros(n), q_des=np.zeros(n), qd_des=np.zeros(n),
                                   kp=np.zeros(n), kd=np.zeros(n))
            packet = em.tick(command)
            if packet.last_command_seq >= 0:
                lags.append(packet.seq - 1 - packet.last_command_seq)
        return np.array(lags), em.superseded_commands


def test_latency_jitter_spreads_the_latency_and_never_applies_an_older_command(config):
    latency = config.hardware.latency_ticks
    lags, superseded = _applied_lags(config, 0)
    assert np.all(lags == latency) and superseded == 0
    lags, superseded = _applied_lags(config, 1)
    assert set(lags) <= set(range(0, latency + 2)) and len(set(lags)) > 1
    assert superseded > 0  # a command due after a newer one acted is dropped, not applied


def _closed_loop(config, seed: int, seconds: float = 2.0):
    """The LMPC runtime on the in-process emulator; (fault counts, torques sent, fallen)."""
    hardware = InProcessHardware(Emulator(config, "walk", seed=seed), seconds)
    sent = []
    send = hardware.send
    hardware.send = lambda command: (sent.append(command.tau_ff.copy()), send(command))
    node = RuntimeNode(config, "lmpc", hardware)
    try:
        node.run()
        return hardware.emulator.fault_counts(), np.array(sent), hardware.emulator.fallen
    finally:
        node.close()


def test_a_run_with_faults_is_deterministic_for_its_seed(config):
    lossy = PacketFaults(loss=0.05, duplicate=0.02, reorder=0.02)
    faulty = _with_faults(config, sensor=lossy, command=lossy, latency_jitter_ticks=1)
    counts, sent, fallen = _closed_loop(faulty, seed=1)
    again, sent_again, _ = _closed_loop(faulty, seed=1)
    other, _, _ = _closed_loop(faulty, seed=2)
    assert not fallen
    assert counts["sensor_lost"] > 0 and counts["command_lost"] > 0 and counts["command_superseded"] > 0
    assert again == counts and np.array_equal(sent_again, sent)
    assert other != counts
