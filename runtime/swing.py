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
"""

from __future__ import annotations

import numpy as np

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
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def landing_rotation(yaw: float, plane: TerrainPlane) -> np.ndarray:
    """Sole orientation (sole -> world) landing on `plane` at heading `yaw` (rad): yawed, then
    pitched toe-up by the plane's slope along the heading; the foot's y axis stays level (the
    terrain varies along the sagittal plane only, as `TerrainPlane` assumes)."""
    slope = plane.slope_along(yaw)
    c, s = np.cos(slope), np.sin(slope)
    pitch = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])  # about y by -slope: toe up when uphill
    return yaw_rotation(yaw) @ pitch


def swing_target(lift_off: np.ndarray, landing: np.ndarray, landing_yaw: float, plane: TerrainPlane, elapsed: float,
                 duration: float, height: float, descent_speed: float) -> FootTarget:
    """Sole target `elapsed` s into a swing of `duration` s from `lift_off` to `landing` (m, world;
    landing on `plane`), at mid-swing `height` m above the higher of the two; after `duration`,
    lowering at `descent_speed` m/s."""
    lift_off, landing = np.asarray(lift_off, float), np.asarray(landing, float)
    rotation = landing_rotation(landing_yaw, plane)
    if elapsed >= duration:
        late = elapsed - duration
        position = landing - np.array([0.0, 0.0, descent_speed * late])
        return FootTarget(position=position, velocity=np.array([0.0, 0.0, -descent_speed]), rotation=rotation)
    s = max(0.0, elapsed / duration)
    b, db, ddb = _blend(s)
    h, dh, ddh = _bump(s)
    delta = landing - lift_off
    # At s = 1/2 the blend is half-way and the bump is 1: max(z0, z1) + height needs this bump.
    up = np.array([0.0, 0.0, height + 0.5 * abs(delta[2])])
    position = lift_off + b * delta + h * up
    velocity = (db * delta + dh * up) / duration
    acceleration = (ddb * delta + ddh * up) / duration**2
    return FootTarget(position=position, velocity=velocity, acceleration=acceleration, rotation=rotation)
