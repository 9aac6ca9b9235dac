"""Capture-point stepping on the 3D linear inverted pendulum with a point foot: the paper's
baseline (Ding et al. 2022, sec. IV-B) and the walking policy when no LMPC is used.

omega = sqrt(g / z0) with z0 the CoM height over the stance foot; the capture point (divergent
component of motion) xi = p + v / omega moves away from the stance point c as
xi(t) = c + (xi(0) - c) exp(omega t). The step goes to the capture point predicted at touchdown,
offset by the steady-gait terms of an alternating point-foot gait of step time T (E = exp(omega T)):
forward/lateral L / (E - 1) for a commanded stride L = v T, and the step width w / (E + 1) toward
the swing side (Englsberger et al.'s periodic DCM offsets). `cp-unbounded` steps there;
`cp-bounded` clamps the step from the stance foot to the stride limit, the same kinematic bound
the LMPC's eq. (10) uses. Units SI; world frame; offsets in the heading frame (yaw of the torso).
"""

from __future__ import annotations

import math

import numpy as np

from stepmpc.config.gait import StrideLimit
from stepmpc.model import GRAVITY

STRATEGIES = ("lmpc", "cp-unbounded", "cp-bounded")  # the names of controller.STEPPING, for the command lines


def capture_point(com: np.ndarray, com_velocity: np.ndarray, height: float) -> np.ndarray:
    """Horizontal capture point xi = p + v / omega (m, world), omega = sqrt(g / height)."""
    omega = math.sqrt(GRAVITY / height)
    return np.asarray(com, float)[:2] + np.asarray(com_velocity, float)[:2] / omega


def heading_matrix(yaw: float) -> np.ndarray:
    """2 x 2 rotation heading frame -> world."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def clamp_stride(step: np.ndarray, swing_side: str, limit: StrideLimit) -> np.ndarray:
    """A step (heading frame, m, stance sole to new sole) clamped to the stride limit."""
    sign = 1.0 if swing_side == "left" else -1.0
    x = min(max(step[0], -limit.forward), limit.forward)
    y = sign * min(max(sign * step[1], limit.lateral_min), limit.lateral_max)
    return np.array([x, y])


def capture_point_step(com: np.ndarray, com_velocity: np.ndarray, stance: np.ndarray, swing_side: str,
                       time_to_touchdown: float, step_time: float, velocity_heading: np.ndarray, yaw: float,
                       step_width: float, limit: StrideLimit | None) -> np.ndarray:
    """Target of the swing foot's sole (x, y in the world, m) from the capture point predicted at
    touchdown (see module docstring). `velocity_heading` is the commanded (forward, lateral)
    velocity in m/s; `limit` None gives cp-unbounded."""
    # Per tick: the 2-vector arithmetic in Python floats, the same operations as the vector
    # formulas in the comments; the rotations are numpy's (BLAS) products.
    px, py, pz = np.asarray(com, float).tolist()
    vx, vy = np.asarray(com_velocity, float)[:2].tolist()
    cx, cy, cz = np.asarray(stance, float).tolist()
    height = max(pz - cz, 0.2)
    omega = math.sqrt(GRAVITY / height)
    growth = math.exp(omega * max(time_to_touchdown, 0.0))
    # xi_td = c + (xi - c) exp(omega t), xi = p + v / omega (`capture_point`)
    xi_td = np.array([cx + (px + vx / omega - cx) * growth, cy + (py + vy / omega - cy) * growth])
    e = math.exp(omega * step_time)
    sign = 1.0 if swing_side == "left" else -1.0
    sx, sy = (np.asarray(velocity_heading, float) * step_time).tolist()  # the commanded stride
    # offset = -stride / (E - 1) + (0, sign w / (E + 1)); the "+ 0.0" as the vector sum has it
    # (a zero stride gives +0, not -0).
    offset_heading = np.array([-sx / (e - 1.0) + 0.0, -sy / (e - 1.0) + sign * step_width / (e + 1.0)])
    rot = heading_matrix(yaw)
    target = xi_td + rot.dot(offset_heading)  # `.dot`: the BLAS product of `@`, without the matmul ufunc's overhead
    if limit is None:
        return target
    c = np.array([cx, cy])
    return c + rot.dot(clamp_stride(rot.T.dot(target - c), swing_side, limit))
