"""A `TscReference` packed into the TSC's parameter vector p (layout: `stepmpc.tsc_abi`), the
input of the generated QP-data function (`stepmpc.codegen.tsc_formulation`). Units SI, world frame
x forward, y left, z up, as in the reference.

`ReferencePacker` binds one view per block of a parameter vector once (the generated TSC's: its C
workspace), so that packing a reference each tick is one assignment per block, with no slicing,
reshaping or intermediate arrays; `pack_reference` packs one reference into a new vector.
"""

from __future__ import annotations

import numpy as np

from stepmpc.model import SIDES
from stepmpc.runtime.tsc import TscReference
from stepmpc.tsc_abi import parameter_blocks, size

_UNREAD_ROTATION = np.eye(3)  # what a block the function does not read holds: finite, a rotation
_UNREAD_VECTOR = np.zeros(3)
_NO_WRENCH = np.zeros(6)
# The blocks that are the same whichever feet stand, in the layout's order: the reference's
# attribute of each has the block's name.
_BODY_BLOCKS = ("com_position", "com_velocity", "com_acceleration", "torso_rotation", "torso_angular_velocity",
                "torso_angular_acceleration", "joint_positions")


class ReferencePacker:
    """Packs references for a robot of `n_joints` actuated joints into `out` (a new vector if
    None), through views of its blocks bound once, each of the block's shape (a rotation's
    (3, 3) view is row-major, as the layout stores it)."""

    def __init__(self, n_joints: int, out: np.ndarray | None = None):
        blocks = parameter_blocks(n_joints)
        self.out = np.empty(size(blocks)) if out is None else out
        self._blocks = blocks
        self._views = {name: self.out[block.slice].reshape(block.shape) for name, block in blocks.items()}
        self._body = [(name, self._views[name]) for name in _BODY_BLOCKS]
        # Per foot: its side, contact view, and (block name, view) of its wrench and swing target blocks.
        self._feet = [(side, self._views[f"{side}_contact"],
                       *((name, self._views[name]) for name in (
                           f"{side}_reference_wrench", f"{side}_swing_position", f"{side}_swing_velocity",
                           f"{side}_swing_acceleration", f"{side}_swing_rotation")))
                      for side in SIDES]
        # Per foot, whether `out` holds it in stance (True), swinging (False) or neither yet (None).
        self._in_contact: dict[str, bool | None] = {side: None for side in SIDES}

    def pack(self, ref: TscReference) -> np.ndarray:
        """The parameter vector of `ref`, validated: `out`, written in place (`write`, then
        `check_finite`)."""
        self.write(ref)
        self.check_finite()
        return self.out

    def write(self, ref: TscReference) -> None:
        """Write `ref` into `out`, its finiteness not checked.

        A swing foot needs a swing target (ValueError otherwise, as `TaskSpaceController.solve`);
        a stance foot without a reference wrench gets zeros, as the Python TSC's cost reads it.
        Blocks the QP does not read for a foot (a stance foot's swing target, a swing foot's
        wrench) are packed as zeros and the identity rotation, when the foot's contact changes
        (only this packer writes `out`). ValueError names the block of a wrong shape."""
        for name, view in self._body:
            _put(name, view, getattr(ref, name))
        in_contact = self._in_contact
        for side, contact, wrench, position, velocity, acceleration, rotation in self._feet:
            if ref.contact[side]:
                _put(*wrench, ref.wrench.get(side, _NO_WRENCH))
                if in_contact[side] is not True:
                    contact[0] = 1.0
                    position[1][...] = velocity[1][...] = acceleration[1][...] = _UNREAD_VECTOR
                    rotation[1][...] = _UNREAD_ROTATION
                    in_contact[side] = True
                continue
            target = ref.swing.get(side)
            if target is None:
                raise ValueError(f"no swing target for foot {side!r}, which is not in contact")
            if in_contact[side] is not False:
                contact[0] = 0.0
                wrench[1][...] = _NO_WRENCH
                in_contact[side] = False
            _put(*position, target.position)
            _put(*velocity, target.velocity)
            _put(*acceleration, target.acceleration)
            _put(*rotation, target.rotation)

    def check_finite(self) -> None:
        """ValueError naming the blocks of `out` that hold a value that is not finite."""
        out = self.out
        if not np.isfinite(out).all():
            bad = [name for name, block in self._blocks.items() if not np.isfinite(out[block.slice]).all()]
            raise ValueError(f"TSC parameter {', '.join(bad)}: not finite")


def _put(name: str, view: np.ndarray, value) -> None:
    """view[...] = value, refusing a value of another shape (which numpy would broadcast)."""
    shape = value.shape if isinstance(value, np.ndarray) else np.shape(value)
    if shape != view.shape:
        raise ValueError(f"TSC parameter {name}: shape {shape}, expected {view.shape}")
    view[...] = value


def pack_reference(ref: TscReference, out: np.ndarray | None = None) -> np.ndarray:
    """The parameter vector of `ref`, validated (see `ReferencePacker.pack`); written into `out`
    if given."""
    if np.ndim(ref.joint_positions) != 1:
        raise ValueError(f"TSC parameter joint_positions: shape {np.shape(ref.joint_positions)}, expected (n_joints,)")
    return ReferencePacker(len(ref.joint_positions), out).pack(ref)
