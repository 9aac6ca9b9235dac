"""The estimator's per-tick shortcuts give the plain computations' bits: the quaternion of a
rotation (Eigen's, as `pin.Quaternion` has it) and the covariance update run later (`complete`)."""

import numpy as np
import pinocchio as pin

from stepmpc.messages import SensorPacket
from stepmpc.runtime.estimator import StateEstimator, quat_to_rotation, rotation_to_quat


def test_rotation_to_quat_is_pinocchios_bit_for_bit():
    rng = np.random.default_rng(0)
    for n in range(20000):
        quat = rng.normal(size=4)
        if n % 2:  # a small w: the trace is negative, each largest-diagonal branch in turn
            quat[3] *= 1e-3
        rotation = quat_to_rotation(quat)
        assert np.array(rotation_to_quat(rotation)).tobytes() == pin.Quaternion(rotation).coeffs().tobytes()


def _packets(robot_model, n: int) -> list[SensorPacket]:
    rng = np.random.default_rng(3)
    q0 = robot_model.nominal_configuration
    return [SensorPacket(seq=i + 1, hw_time=0.002 * (i + 1), joint_position=q0[7:] + rng.normal(0.0, 1e-3, 18),
                         joint_velocity=rng.normal(0.0, 0.1, 18), imu_quat_xyzw=np.array([0.0, 0.0, 0.0, 1.0]),
                         imu_angular_velocity=rng.normal(0.0, 0.05, 3),
                         imu_linear_acceleration=np.array([0.0, 0.0, 9.81]) + rng.normal(0.0, 0.1, 3))
            for i in range(n)]


def test_completing_the_covariance_later_changes_no_bit(robot_model, config):
    """Completed after each update (as the node does once the command is out) or left to the next
    update: the same estimates and the same covariance, walking contacts included."""
    eager, lazy = StateEstimator(robot_model, config.estimator), StateEstimator(robot_model, config.estimator)
    contacts = [{"left": True, "right": True}] * 20 + [{"left": True, "right": False}] * 20
    for packet, contact in zip(_packets(robot_model, 40), contacts):
        a = eager.update(packet, contact, 0.002)
        eager.complete()
        b = lazy.update(packet, contact, 0.002)
        for name in ("q", "v", "com", "com_velocity", "angular_momentum"):
            assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name
    lazy.complete()
    assert eager.P.tobytes() == lazy.P.tobytes()
    assert not np.array_equal(eager.P, np.diag(np.diag(eager.P)))  # the updates did couple the states
