"""Swing-foot trajectory from lift-off to the planned step, re-planned every tick as the plan moves.

Horizontal: a minimum-jerk blend s -> 10 s^3 - 15 s^4 + 6 s^5 from the lift-off point to the
current target (its velocity and acceleration vanish at both ends, so a target that moves late
in the swing is still reached without a jump). Vertical: the same blend between the lift-off and
landing heights plus a clearance bump 16 s^2 (1 - s)^2 b (flat at both ends), b chosen so that the
apex at mid-swing clears the higher of lift-off and landing by the swing height (a step up a
slope or onto a crest would otherwise graze the ground on the way). Past the nominal end (late
touchdown: a trough) the target keeps descending at a fixed speed until contact. The sole lands
on the terrain plane the controller estimates (Ding et al. 2022, sec. IV-C), yawed to the planned
heading and pitched with the plane along it, so that heel and toe touch together.
Units SI, world frame.

Per tick the target is computed in Python floats, component by component: the same IEEE
operations, in the same order, as the vector formulas in the comments, without numpy's overhead
per operation on 3-vectors.
"""

from __future__ import annotations

import math

import numpy as np

from .geometry import matrix3
from .terrain import TerrainPlane
from .tsc import FootTarget


def _blend(s: float) -> tuple[float, float, float]:
    """Minimum-jerk blend and its first two derivatives with respect to s."""
    return (10 * s**3 - 15 * s**4 + 6 * s**5, 30 * s**2 - 60 * s**3 + 30 * s**4, 60 * s - 180 * s**2 + 120 * s**3)


def _bump(s: float) -> tuple[float, float, float]:
    """16 s^2 (1 - s)^2 and its first two derivatives."""
    return (16 * s**2 * (1 - s) ** 2, 32 * s - 96 * s**2 + 64 * s**3, 32 - 192 * s + 192 * s**2)


def yaw_rotation(yaw: float) -> np.ndarray:
    """Rotation about the world z axis by yaw (rad)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return matrix3((c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0))


def landing_rotation(yaw: float, plane: TerrainPlane) -> np.ndarray:
    """Sole orientation (sole -> world) landing on `plane` at heading `yaw` (rad): yawed, then
    pitched toe-up by the plane's slope along the heading; the foot's y axis stays level (the
    terrain varies along the sagittal plane only, as `TerrainPlane` assumes)."""
    # yaw_rotation(yaw) @ [[cp, 0, -sp], [0, 1, 0], [sp, 0, cp]] (about y by -slope: toe up when
    # uphill), entry by entry in Python floats: each is one product or one factor, the other terms
    # of its sum exact zeros, so it rounds as the matrix product does; the "+ 0.0" where it can be
    # zero gives the sum's +0 (on flat ground sp is 0), not -0.
    slope = plane.slope_along(yaw)
    cp, sp = math.cos(slope), math.sin(slope)
    c, s = math.cos(yaw), math.sin(yaw)
    return matrix3((c * cp, -s + 0.0, -(c * sp) + 0.0, s * cp + 0.0, c, -(s * sp) + 0.0, sp + 0.0, 0.0, cp))


def swing_target(lift_off: np.ndarray, landing: np.ndarray, landing_yaw: float, plane: TerrainPlane, elapsed: float,
                 duration: float, height: float, descent_speed: float) -> FootTarget:
    """Sole target `elapsed` s into a swing of `duration` s from `lift_off` to `landing` (m, world;
    landing on `plane`), at mid-swing `height` m above the higher of the two; after `duration`,
    lowering at `descent_speed` m/s."""
    rotation = landing_rotation(landing_yaw, plane)
    x1, y1, z1 = np.asarray(landing, float).tolist()
    if elapsed >= duration:
        late = elapsed - duration
        position = np.array([x1, y1, z1 - descent_speed * late])
        return FootTarget(position=position, velocity=np.array([0.0, 0.0, -descent_speed]), rotation=rotation)
    x0, y0, z0 = np.asarray(lift_off, float).tolist()
    s = max(0.0, elapsed / duration)
    b, db, ddb = _blend(s)
    h, dh, ddh = _bump(s)
    dx, dy, dz = x1 - x0, y1 - y0, z1 - z0  # delta = landing - lift_off
    # At s = 1/2 the blend is half-way and the bump is 1: max(z0, z1) + height needs this bump.
    up = height + 0.5 * abs(dz)  # the bump's vertical amplitude: the vector up = (0, 0, up)
    # position = lift_off + b delta + h up, velocity = (db delta + dh up) / T, acceleration =
    # (ddb delta + ddh up) / T^2, per component; the horizontal ones keep up's zero terms, as the
    # vector sums have them (they decide the sign of a zero result).
    position = np.array([x0 + b * dx + h * 0.0, y0 + b * dy + h * 0.0, z0 + b * dz + h * up])
    velocity = np.array([(db * dx + dh * 0.0) / duration, (db * dy + dh * 0.0) / duration,
                         (db * dz + dh * up) / duration])
    t2 = duration**2
    acceleration = np.array([(ddb * dx + ddh * 0.0) / t2, (ddb * dy + ddh * 0.0) / t2, (ddb * dz + ddh * up) / t2])
    return FootTarget(position=position, velocity=velocity, acceleration=acceleration, rotation=rotation)
