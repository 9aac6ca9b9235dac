"""Terrain from proprioception: the tangent plane under each new stance foot.

The robot is not given the terrain (Ding et al. 2022, sec. IV-C). At each touchdown, once the foot
has settled, the sole frame's pose in the world, from the IMU orientation and the leg encoders
(ankle included) through the estimator's kinematics, gives the terrain's slope at the contact.
As in the paper, the terrain is assumed to vary only in the sagittal plane of the foot: the plane
contains the foot's x axis (the line contact) and the horizontal direction perpendicular to it, so
the foot's free roll about its line does not tilt the estimate. The plane is the LMPC's P of eq.
(9), {c : normal . c = offset}, for the next steps.

Units SI; world frame x forward, y left, z up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stepmpc.model import SIDES, yaw_of


@dataclass(frozen=True)
class TerrainPlane:
    """The plane {c : normal . c = offset}: `normal` a unit vector (world) with normal_z > 0,
    `offset` in m. Ding et al. 2022, eq. (9): A_P = normal^T, b_P = offset."""

    normal: tuple[float, float, float]
    offset: float

    def height(self, x: float, y: float) -> float:
        """Height of the plane above (x, y), m."""
        nx, ny, nz = self.normal
        return (self.offset - nx * x - ny * y) / nz

    def point_at(self, xy: np.ndarray) -> np.ndarray:
        """The point of the plane above world (x, y), m."""
        x, y = np.asarray(xy, float)[:2].tolist()  # Python floats: numpy's scalar arithmetic, cheaper
        return np.array([x, y, self.height(x, y)])

    def height_above(self, point: np.ndarray) -> float:
        """Height (m) of a world point above the plane, along the vertical."""
        x, y, z = np.asarray(point, float)[:3].tolist()
        return z - self.height(x, y)

    def slope_along(self, heading: float) -> float:
        """The plane's slope along the horizontal direction `heading` (rad from world x), rad,
        positive uphill."""
        nx, ny, nz = self.normal
        return float(-np.arctan2(nx * math.cos(heading) + ny * math.sin(heading), nz))


FLAT = TerrainPlane((0.0, 0.0, 1.0), 0.0)


@dataclass(frozen=True)
class TerrainSample:
    """One estimate: at `time` (s) the `side` foot's sole point `sole` (m, world) gave `plane`;
    `heading` (rad from world x) is the foot's x axis projected on the ground."""

    time: float
    side: str
    plane: TerrainPlane
    sole: tuple[float, float, float]
    heading: float

    @property
    def slope(self) -> float:
        """The plane's slope along the foot's heading, rad, positive uphill."""
        return self.plane.slope_along(self.heading)


def tangent_plane(sole_position: np.ndarray, sole_rotation: np.ndarray) -> TerrainPlane:
    """The sagittal tangent plane at a foot in contact, from its sole frame {F}: position (m,
    world) and rotation sole -> world. The plane contains the sole point and the foot's x axis
    and is level across it (see module docstring)."""
    # across = z x along and normal = along x (across / |across|), normalised: the cross products
    # in Python floats, each component as np.cross computes it (a1 b2 - a2 b1, ...), the norms and
    # the offset from numpy's dot, as np.linalg.norm and @ take them: the same bits, without np.cross's
    # and np.linalg.norm's wrappers (some 50 us on the tick a foot settles).
    ax, ay, az = np.asarray(sole_rotation, float)[:, 0].tolist()
    across = np.array([0.0 * az - 1.0 * ay, 1.0 * ax - 0.0 * az, 0.0 * ay - 0.0 * ax])
    norm = math.sqrt(across.dot(across))
    if norm < 1e-6:
        raise ValueError("the foot's x axis is vertical: no tangent plane")
    cx, cy, cz = (across / norm).tolist()
    normal = np.array([ay * cz - az * cy, az * cx - ax * cz, ax * cy - ay * cx])
    normal /= math.sqrt(normal.dot(normal))
    return TerrainPlane(tuple(normal.tolist()), float(normal.dot(np.asarray(sole_position, float))))


class TerrainEstimator:
    """Holds the plane under the latest stance foot. `update` once per tick with the feet in
    contact and the estimated sole poses; a foot that has been in contact for `settle_s` seconds
    after a touchdown sets the plane once per stance, unless the plane is steeper than
    `max_slope` (rad): that foot is not lying flat, and the previous plane stays."""

    def __init__(self, settle_s: float = 0.03, max_slope: float = 0.5):
        if not settle_s >= 0.0:
            raise ValueError(f"settle_s must be >= 0 s (got {settle_s})")
        if not 0.0 < max_slope < np.pi / 2:
            raise ValueError(f"max_slope must be in (0, pi/2) rad (got {max_slope})")
        self.settle_s = settle_s
        self.min_normal_z = float(np.cos(max_slope))
        self.rejected = 0  # estimates steeper than max_slope (rad), not used
        self.plane = FLAT
        self.contact_since: dict[str, float | None] = {side: None for side in SIDES}
        self.measured: dict[str, bool] = {side: True for side in SIDES}  # standing feet start on FLAT
        self.history: list[TerrainSample] = []  # one per estimate

    def update(self, time: float, contact: dict[str, bool], sole: dict[str, np.ndarray],
               sole_rotation: dict[str, np.ndarray]) -> TerrainPlane:
        """Advance to `time` (s); returns the current plane."""
        for side in SIDES:
            if not contact[side]:
                self.contact_since[side] = None
                self.measured[side] = False
                continue
            if self.contact_since[side] is None:
                self.contact_since[side] = time
            if not self.measured[side] and time - self.contact_since[side] >= self.settle_s:
                self.measured[side] = True
                plane = tangent_plane(sole[side], sole_rotation[side])
                if plane.normal[2] < self.min_normal_z:
                    self.rejected += 1
                    continue
                self.plane = plane
                self.history.append(TerrainSample(time, side, self.plane, tuple(np.asarray(sole[side], float).tolist()),
                                                  float(yaw_of(sole_rotation[side]))))
        return self.plane
