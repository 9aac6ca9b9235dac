"""Emulator physics and sensors, in-process: pushes deliver their impulse, sensor noise has the
configured statistics, actuator limits saturate."""

import dataclasses

import numpy as np
import pybullet
import pytest

from stepmpc.config import Config
from stepmpc.config.scenario import InitialState, Push, load_scenario
from stepmpc.messages import DriveMode, JointCommand
from stepmpc.sim.emulator import Emulator

from .conftest import stand_command


def _with_hardware(config, **changes):
    hw = config.hardware
    nested = {k: v for k, v in changes.items() if isinstance(v, dict)}
    flat = {k: v for k, v in changes.items() if not isinstance(v, dict)}
    for section, values in nested.items():
        flat[section] = dataclasses.replace(getattr(hw, section), **values)
    return Config({**config.sections, "hardware": dataclasses.replace(hw, **flat)})


def test_push_delivers_force_times_duration(config):
    # In the air (no contact), so that the push is the only horizontal force on the robot.
    push = Push(start=0.1, duration=0.2, force=(140.0, -30.0, 0.0), link="torso", point=(0.023, 0.0, 0.255))
    scenario = dataclasses.replace(load_scenario("stand"), initial=InitialState(height_offset=1.0), pushes=(push,))
    with Emulator(config, scenario, seed=0) as em:
        em.reset()
        mass = em.model.total_mass
        momentum = [mass * em.ground_truth().com_velocity]
        pushing = []
        while em.time < 0.35:
            em.tick()
            truth = em.ground_truth()
            momentum.append(mass * truth.com_velocity)
            pushing.append(truth.push_force[0])
        assert em.ground_truth().contact.sum() == 0
    impulse = momentum[-1] - momentum[0]
    assert impulse[0] == pytest.approx(140.0 * 0.2, rel=0.02)
    assert impulse[1] == pytest.approx(-30.0 * 0.2, rel=0.02)
    assert max(pushing) == 140.0 and pushing[-1] == 0.0


def test_sensor_noise_matches_configured_std(config):
    cfg = _with_hardware(config, encoder={"position_resolution": 0.0})
    hw = cfg.hardware
    with Emulator(cfg, "stand", seed=5) as em:
        em.reset()
        truth = em.ground_truth()
        rot = em.body.base_pose()[1]
        samples = [em.sensor_packet() for _ in range(600)]  # 600 x 18 joints > 10k encoder samples
        q_err = np.array([p.joint_position for p in samples]) - truth.joint_position
        qd_err = np.array([p.joint_velocity for p in samples]) - truth.joint_velocity
        gyro_err = np.array([p.imu_angular_velocity for p in samples]) - rot.T @ truth.base_angular_velocity
        more = [em.sensor_packet() for _ in range(3400)]  # 4000 x 3 axes > 10k IMU samples
        gyro_err = np.vstack([gyro_err, np.array([p.imu_angular_velocity for p in more])
                              - rot.T @ truth.base_angular_velocity])
        specific_force = rot.T @ (em.base_acceleration + np.array([0.0, 0.0, 9.81]))
        accel_err = np.array([p.imu_linear_acceleration for p in samples + more]) - specific_force
        # The bias random walk: increments over 3400 ticks (10k samples over 3 axes).
        biases, tilts = [], []
        for _ in range(3400):
            em.tick()
            truth = em.ground_truth()
            biases.append(truth.imu_gyro_bias)
            tilts.append(truth.imu_orientation_bias)
    assert np.std(q_err) == pytest.approx(hw.encoder.position_std, rel=0.1)
    assert np.std(qd_err) == pytest.approx(hw.encoder.velocity_std, rel=0.1)
    assert np.std(gyro_err) == pytest.approx(hw.imu.gyro_std, rel=0.1)
    assert np.std(accel_err) == pytest.approx(hw.imu.accel_std, rel=0.1)
    for series, walk in ((biases, hw.imu.gyro_bias_walk), (tilts, hw.imu.orientation_bias_walk)):
        steps = np.diff(np.array(series), axis=0)
        assert np.std(steps) == pytest.approx(walk * np.sqrt(hw.tick_period), rel=0.1)


def test_encoder_quantisation(config):
    with Emulator(config, "stand", seed=1) as em:
        em.reset()
        q = np.array([em.sensor_packet().joint_position for _ in range(50)])
    steps = q / config.hardware.encoder.position_resolution
    assert np.max(np.abs(steps - np.round(steps))) < 1e-6


def test_torque_saturates_at_the_actuator_limit(config):
    with Emulator(config, "stand", seed=0) as em:
        packet = em.reset()
        em.arm()
        limit = np.array([j.effort_limit for j in config.robot.actuated_joints])
        tau = np.where(np.arange(18) % 2 == 0, 10.0, -10.0) * limit
        packet = em.tick(JointCommand(seq=packet.seq, tau_ff=tau))
        packet = em.tick(JointCommand(seq=packet.seq, tau_ff=tau))
    assert packet.drive_mode == DriveMode.ARMED
    assert np.array_equal(np.abs(packet.joint_torque), limit)
    assert np.array_equal(np.sign(packet.joint_torque), np.sign(tau))


def test_in_process_watchdog_and_rearm(config):
    with Emulator(config, "stand", seed=0) as em:
        packet = em.reset()
        em.arm()
        for _ in range(5):
            packet = em.tick(JointCommand(seq=packet.seq))
        timeout_ticks = round(config.hardware.watchdog_timeout * config.hardware.tick_rate)
        modes = [em.tick(None).drive_mode for _ in range(timeout_ticks + 3)]
        assert modes[timeout_ticks - 1] == DriveMode.ARMED and modes[-1] == DriveMode.DAMPING
        assert em.watchdog_trips == 1
        em.arm()
        assert em.tick(JointCommand(seq=em.seq)).drive_mode == DriveMode.ARMED


def test_oracle_state_noise(config):
    with Emulator(config, "stand", seed=2) as em:
        em.reset()
        truth = em.ground_truth()
        states = [em.oracle_state() for _ in range(4000)]
    oracle = config.hardware.oracle
    position = np.array([s.base_position for s in states]) - truth.base_position
    velocity = np.array([s.base_linear_velocity for s in states]) - truth.base_linear_velocity
    assert np.std(position) == pytest.approx(oracle.position_std, rel=0.1)
    assert np.std(velocity) == pytest.approx(oracle.velocity_std, rel=0.1)


def test_every_scenario_starts_standing_on_its_terrain(config, shipped_scenario):
    with Emulator(config, shipped_scenario, seed=0) as em:
        packet = em.reset()
        em.arm()
        for _ in range(50):
            packet = em.tick(stand_command(config, packet))
        truth = em.ground_truth()
        assert truth.contact.tolist() == [1.0, 1.0] and not em.fallen
        assert em.velocity_command().forward == em.scenario.velocity_at(em.time).forward


def test_leaving_the_with_block_disconnects_also_on_an_error(config):
    with pytest.raises(RuntimeError, match="the test body failed"), Emulator(config, "stand") as em:
        client = em.client
        raise RuntimeError("the test body failed")
    assert em.client is None and not pybullet.isConnected(client)


def test_commands_the_drivers_cannot_take_are_refused(config):
    with Emulator(config, "stand", seed=0) as em:
        em.reset()
        em.arm()
        bad_gain = JointCommand(seq=0, kp=np.full(18, -1.0))
        nan = JointCommand(seq=0)
        nan.tau_ff[3] = np.nan
        short = JointCommand(seq=0, q_des=np.zeros(17))
        assert [em.receive(c) for c in (bad_gain, nan, short)] == ["invalid"] * 3
        assert em.receive(JointCommand(seq=0)) is None and em.receive(JointCommand(seq=0)) == "repeated"
        assert em.refusals == {"invalid": 3, "repeated": 1}
        em.tick()
        assert np.isfinite(em.ground_truth().base_position).all()


def test_a_command_is_taken_only_as_the_answer_to_a_recent_packet(config):
    # The defect: one well-formed command with a far-future seq made every later one stale (the
    # controller locked out, re-arming forever until the robot fell).
    with Emulator(config, "stand", seed=0) as em:
        packet = em.reset()
        em.arm()
        for _ in range(20):
            packet = em.tick(stand_command(config, packet))
        window = em.acceptance_window
        assert window == round(config.hardware.watchdog_timeout * config.hardware.tick_rate)
        assert em.receive(JointCommand(seq=packet.seq + 10**9)) == "future"
        assert em.receive(JointCommand(seq=packet.seq + 1)) == "future"
        assert em.receive(JointCommand(seq=packet.seq - window - 1)) == "stale"
        assert em.receive(stand_command(config, packet)) is None  # the far-future one changed nothing
        assert em.receive(JointCommand(seq=packet.seq - 1)) == "repeated"  # backward
        packet = em.tick()
        assert em.receive(JointCommand(seq=packet.seq - window)) == "repeated"
        em.arm()  # arming forgets the last command taken
        assert em.receive(JointCommand(seq=packet.seq - window)) is None  # the oldest packet still answerable
        assert em.receive(JointCommand(seq=packet.seq - window - 1)) == "stale"
        assert em.refusals == {"future": 2, "stale": 2, "repeated": 2}
        for _ in range(50):
            packet = em.tick(stand_command(config, packet))
        assert em.drive_mode == DriveMode.ARMED and em.watchdog_trips == 0 and packet.last_command_seq == packet.seq - 2
