"""The task-space controller's QP-data ABI: the layout of its parameter vector p (one
`TscReference` of `stepmpc.runtime.tsc`, packed by `stepmpc.runtime.tsc_parameters`), and of the
QP's decision vector and constraint rows.

Shared by the code generator (`stepmpc.codegen.tsc_formulation` builds its CasADi function on this
layout) and the runtime (which packs into it); importable without casadi. Dimensions depend only
on the number of actuated joints n_j (nv = 6 + n_j). Units SI; world frame x forward, y left, z up;
"about the sole" means about the sole point {F} of that foot (`stepmpc.model`).

Parameter vector p, in this order (name (shape): unit, frame):
  com_position (3)                 m, world: CoM target
  com_velocity (3)                 m/s, world
  com_acceleration (3)             m/s^2, world: feed-forward CoM acceleration
  torso_rotation (3, 3)            torso (base link) -> world rotation target, row-major
  torso_angular_velocity (3)       rad/s, world axes
  torso_angular_acceleration (3)   rad/s^2, world axes, feed-forward
  joint_positions (n_j)            rad, posture target, `RobotConfig.actuated_joint_names` order
then per side, left first (`stepmpc.model.SIDES`):
  <side>_contact (1)               1.0 stance, 0.0 swing (the function reads > 0.5 as stance)
  <side>_reference_wrench (6)      force N (3), moment N m about the sole (3), world axes; read
                                   only for a stance foot
  <side>_swing_position (3)        m, world: the sole point's target; read only for a swing foot
  <side>_swing_velocity (3)        m/s, world
  <side>_swing_acceleration (3)    m/s^2, world, feed-forward
  <side>_swing_rotation (3, 3)     sole frame {F} -> world rotation target, row-major

Rotations are stored row-major, as every (rows, cols) block of this layout is (numpy's default
ravel): R[0, 0], R[0, 1], R[0, 2], R[1, 0], ... A foot whose block is not read gets zeros and, for
its rotation, the identity (the packer writes them), so no unread block carries NaN.

Decision vector z = [qdd (nv), left_wrench (6), right_wrench (6)]: the generalised acceleration
(Pinocchio's convention, `stepmpc.model`) and each foot's contact wrench, force N and moment N m
about its sole point, world axes.

Constraint rows, in this order: floating_base (6), torques (n_j), left_contact, right_contact
(5 each: the foot-frame rows `line_foot.CONTACT_ROWS`), left_cone, right_cone (12 each,
`line_foot.line_foot_cone`).
"""

from __future__ import annotations

from functools import lru_cache

from .line_foot import CONE_ROWS, CONTACT_ROWS, WRENCH
from .lmpc_abi import Block, _blocks, size  # the LMPC ABI's block layout, shared
from .model import SIDES

BASE_DOFS = 6  # the floating base's share of v (Pinocchio free flyer)
ROTATION = (3, 3)

__all__ = ["BASE_DOFS", "Block", "constraint_blocks", "decision_blocks", "parameter_blocks", "size"]


@lru_cache(maxsize=4)
def parameter_blocks(n_joints: int) -> dict[str, Block]:
    """The parameter vector's blocks, in order, for n_joints actuated joints (cached: do not
    mutate); see the module docstring."""
    entries = [("com_position", (3,)), ("com_velocity", (3,)), ("com_acceleration", (3,)),
               ("torso_rotation", ROTATION), ("torso_angular_velocity", (3,)),
               ("torso_angular_acceleration", (3,)), ("joint_positions", (n_joints,))]
    for side in SIDES:
        entries += [(f"{side}_contact", (1,)), (f"{side}_reference_wrench", (WRENCH,)),
                    (f"{side}_swing_position", (3,)), (f"{side}_swing_velocity", (3,)),
                    (f"{side}_swing_acceleration", (3,)), (f"{side}_swing_rotation", ROTATION)]
    return _blocks(entries)


@lru_cache(maxsize=4)
def decision_blocks(n_joints: int) -> dict[str, Block]:
    """The QP decision vector's blocks, in order (cached: do not mutate)."""
    return _blocks([("qdd", (BASE_DOFS + n_joints,))] + [(f"{side}_wrench", (WRENCH,)) for side in SIDES])


@lru_cache(maxsize=4)
def constraint_blocks(n_joints: int) -> dict[str, Block]:
    """The QP's constraint rows, in blocks, in order (cached: do not mutate)."""
    return _blocks([("floating_base", (BASE_DOFS,)), ("torques", (n_joints,))]
                   + [(f"{side}_contact", (len(CONTACT_ROWS),)) for side in SIDES]
                   + [(f"{side}_cone", (CONE_ROWS,)) for side in SIDES])
