"""What recovery.png draws, on synthetic data: the CoP in the sole frame, the joints at their
torque limits and the stride bounds the planned step sits on (stepmpc.app.plots)."""

import numpy as np
import pytest

from stepmpc.app.plots import cop_in_feet, joints_at_torque_limit, stride_bounds_active
from stepmpc.config import load_config


def yaw_rotation(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_the_cop_is_found_in_the_sole_frame_of_a_turned_foot():
    # 200 N on a point 0.06 m ahead of and 0.01 m left of the sole point, the foot turned by 90 degrees.
    rotation = yaw_rotation(np.pi / 2)
    point = rotation @ np.array([0.06, 0.01, 0.0])
    force = np.array([3.0, -2.0, 200.0])
    wrench = np.zeros((1, 2, 6))
    wrench[0, 0] = np.concatenate([force, np.cross(point, force)])
    wrench[0, 1, 2] = 4.0  # barely touching: no CoP
    cop, fz = cop_in_feet(wrench, np.broadcast_to(rotation, (1, 2, 3, 3)))
    assert cop[0, 0] == pytest.approx([0.06, 0.01])
    assert fz[0] == pytest.approx([200.0, 4.0]) and np.isnan(cop[0, 1]).all()


def test_joints_within_one_percent_of_their_limit_are_counted():
    torque = np.array([[99.5, -50.0, -30.0], [98.0, 10.0, -29.8]])
    assert joints_at_torque_limit(torque, np.array([100.0, 50.0, 30.0])).tolist() == [3, 1]


def test_a_step_on_a_stride_bound_is_flagged_in_the_heading_frame():
    limit = load_config().gait.stride_limit
    yaw = np.pi / 2  # facing +y: forward is +y, left is -x
    heading = yaw_rotation(yaw)[:2, :2]
    sole = np.zeros((3, 2, 3))
    # Right foot stands (stance 1), the left one steps: at the forward bound, crossing clamped to
    # lateral_min, and a free step; then standing.
    steps = [(limit.forward, 0.25), (0.1, limit.lateral_min), (0.1, 0.25)]
    target = np.array([[*(heading @ np.array(step)), 0.0] for step in steps])
    active = stride_bounds_active(target, sole, np.array([1, 1, -1]), np.full(3, yaw), limit)
    assert active["forward"].tolist() == [True, False, False]
    assert active["lateral_min"].tolist() == [False, True, False]
    assert not active["lateral_max"].any()
    # The left foot stands: the right one steps to the right, its outward side.
    right = np.array([[*(heading @ np.array([0.0, -limit.lateral_max])), 0.0]])
    assert stride_bounds_active(right, np.zeros((1, 2, 3)), np.array([0]), np.array([yaw]), limit)["lateral_max"][0]
