"""A `TscReference` packed into the TSC's parameter vector p (layout: `stepmpc.tsc_abi`), the
input of the generated QP-data function (`stepmpc.codegen.tsc_formulation`). Units SI, world frame
x forward, y left, z up, as in the reference.
"""

from __future__ import annotations

import numpy as np

from stepmpc.model import SIDES
from stepmpc.runtime.tsc import TscReference
from stepmpc.tsc_abi import parameter_blocks, size

_UNREAD_ROTATION = np.eye(3)  # what a block the function does not read holds: finite, a rotation


def pack_reference(ref: TscReference, out: np.ndarray | None = None) -> np.ndarray:
    """The parameter vector of `ref`, validated; written into `out` if given.

    A swing foot needs a swing target (ValueError otherwise, as `TaskSpaceController.solve`); a
    stance foot without a reference wrench gets zeros, as the Python TSC's cost reads it. Blocks
    the QP does not read for a foot (a stance foot's swing target) are packed as zeros and the
    identity rotation. ValueError names the block of a wrong shape or a value that is not finite."""
    if np.ndim(ref.joint_positions) != 1:
        raise ValueError(f"TSC parameter joint_positions: shape {np.shape(ref.joint_positions)}, expected (n_joints,)")
    blocks = parameter_blocks(len(ref.joint_positions))
    out = np.empty(size(blocks)) if out is None else out
    values = {"com_position": ref.com_position, "com_velocity": ref.com_velocity,
              "com_acceleration": ref.com_acceleration, "torso_rotation": ref.torso_rotation,
              "torso_angular_velocity": ref.torso_angular_velocity,
              "torso_angular_acceleration": ref.torso_angular_acceleration,
              "joint_positions": ref.joint_positions}
    for side in SIDES:
        stance = bool(ref.contact[side])
        if not stance and side not in ref.swing:
            raise ValueError(f"no swing target for foot {side!r}, which is not in contact")
        target = ref.swing.get(side) if not stance else None
        values[f"{side}_contact"] = 1.0 if stance else 0.0
        values[f"{side}_reference_wrench"] = ref.wrench.get(side, np.zeros(6)) if stance else np.zeros(6)
        values[f"{side}_swing_position"] = target.position if target else np.zeros(3)
        values[f"{side}_swing_velocity"] = target.velocity if target else np.zeros(3)
        values[f"{side}_swing_acceleration"] = target.acceleration if target else np.zeros(3)
        values[f"{side}_swing_rotation"] = target.rotation if target else _UNREAD_ROTATION
    for name, block in blocks.items():
        value = values[name]
        shape = np.shape(value)
        if shape != block.shape and not (shape == () and block.shape == (1,)):
            raise ValueError(f"TSC parameter {name}: shape {shape}, expected {block.shape}")
        out[block.slice] = np.ravel(value)
    if not np.isfinite(out).all():
        bad = [name for name, block in blocks.items() if not np.isfinite(out[block.slice]).all()]
        raise ValueError(f"TSC parameter {', '.join(bad)}: not finite")
    return out
