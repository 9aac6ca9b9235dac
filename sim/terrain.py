"""The scenario's terrain in PyBullet: a plane for flat ground, a heightfield for the slope and
the sine wave field (Ding et al. 2022, Fig. 1). Heights in m, world frame, z up."""

from __future__ import annotations

import numpy as np
import pybullet

from stepmpc.config.scenario import Terrain


def heightfield_grid(terrain: Terrain) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Node coordinates x (nx), y (ny) in m and heights z[iy, ix] in m of the heightfield."""
    nx = int(round((terrain.x_max - terrain.x_min) / terrain.resolution)) + 1
    ny = int(round(2.0 * terrain.half_width / terrain.resolution)) + 1
    x = terrain.x_min + terrain.resolution * np.arange(nx)
    y = -terrain.half_width + terrain.resolution * np.arange(ny)
    z = np.broadcast_to(terrain.height(x)[None, :], (ny, nx))
    return x, y, np.ascontiguousarray(z)


def load_terrain(terrain: Terrain, client: int, lateral_friction: float, spinning_friction: float) -> int:
    """Create the ground body; return its PyBullet id."""
    if terrain.type == "flat":
        shape = pybullet.createCollisionShape(pybullet.GEOM_PLANE, physicsClientId=client)
        position = [0.0, 0.0, 0.0]
    else:
        x, y, z = heightfield_grid(terrain)
        shape = pybullet.createCollisionShape(
            pybullet.GEOM_HEIGHTFIELD, meshScale=[terrain.resolution, terrain.resolution, 1.0],
            heightfieldData=z.ravel().tolist(), numHeightfieldRows=len(x), numHeightfieldColumns=len(y),
            physicsClientId=client)
        # PyBullet centres a heightfield on its body origin in x, y and on (min + max) / 2 in z.
        position = [float(x.mean()), float(y.mean()), float(0.5 * (z.min() + z.max()))]
    ground = pybullet.createMultiBody(0, shape, basePosition=position, physicsClientId=client)
    pybullet.changeDynamics(ground, -1, lateralFriction=lateral_friction, spinningFriction=spinning_friction,
                            rollingFriction=0.0, restitution=0.0, physicsClientId=client)
    return ground
