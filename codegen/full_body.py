"""The full-body terms of the task-space controller as one CasADi function, for C generation.

Ding et al. 2022, sec. III-A, track the LMPC's plan on the full-body dynamics, eq. (14):

    H(q) qdd + C(q, qd) = S_a^T tau + J_c(q)^T u.

`full_body_terms` gives everything `TaskSpaceController._kinematics` reads from Pinocchio, as
symbolic expressions of the state (q, v) built by the rigid-body algorithms of adam
(`adam-robotics`, CasADi backend: CRBA, RNEA, forward kinematics, frame Jacobians and their time
derivatives) on the robot's own URDF (`stepmpc.model.urdf_text`), so that CasADi can emit it as
plain C.

Conventions: those of `stepmpc.model` (Pinocchio's). Units SI; world frame x forward, y left,
z up; q = [base position in world (3), quaternion base -> world xyzw (4), joints (18)], v = [base
linear velocity in the base frame (3), base angular velocity in the base frame (3), joint
velocities (18)], joints in `RobotConfig.actuated_joint_names` order. adam's BODY_FIXED velocity
representation is exactly this base velocity, and adam's generalised coordinates are [base
linear, base angular, joints] in the order adam is given, so H, C and every Jacobian column
match Pinocchio's without a change of coordinates.
"""

from __future__ import annotations

import casadi as cs
import numpy as np
from adam import Representations
from adam.casadi import KinDynComputations
from liecasadi import SO3

from stepmpc.model import GRAVITY, SIDES, RobotModel, urdf_text

NAME = "full_body_terms"


def _sole_on_link(model: RobotModel, side: str) -> tuple[str, np.ndarray, np.ndarray]:
    """The URDF link that carries the sole frame {F}, and {F} in that link's frame: rotation
    (sole -> link) and position (m), read from the frame `RobotModel` adds on the ankle joint."""
    frames = model.model.frames
    sole = frames[model.feet[side].sole]
    link = frames[sole.parentFrame]
    offset = link.placement.actInv(sole.placement)
    return link.name, offset.rotation.copy(), offset.translation.copy()


def full_body_terms(model: RobotModel) -> cs.Function:
    """The SX function "full_body_terms"(q, v) of the full-body terms the TSC needs.

    Inputs: q (nq = 25) and v (nv = 24) in Pinocchio's convention (module docstring); the
    quaternion must be of unit norm, as Pinocchio assumes.

    Outputs (world frame, SI):
      H (24 x 24)      joint-space mass matrix of eq. (14), kg and kg m^2, with the rotors'
                       reflected inertia (`RobotModel`'s armature) on the joint diagonal
      C (24)           C(q, qd) of eq. (14): Coriolis, centrifugal and gravity (g = GRAVITY
                       along -z) generalised forces, N and N m (Pinocchio's nonLinearEffects)
      com (3), vcom (3)  whole-body CoM position (m) and velocity (m/s)
      Jcom (3 x 24)    CoM Jacobian, vcom = Jcom v
      com_drift (3)    CoM acceleration at qdd = 0, m/s^2
      base_rotation (3 x 3)  base -> world
      <side>_sole_position (3), <side>_sole_rotation (3 x 3, sole -> world)  pose of {F}
      <side>_sole_jacobian (6 x 24)  {F}'s linear (rows 0-2) and angular (rows 3-5) velocity in
                       world axes (Pinocchio's LOCAL_WORLD_ALIGNED)
      <side>_sole_drift (6)  {F}'s classical acceleration at qdd = 0 in world axes: the origin's
                       linear acceleration (m/s^2), then the angular acceleration (rad/s^2)
    """
    robot = model.robot
    kin = KinDynComputations(urdf_text(robot), list(robot.actuated_joint_names),
                             gravity=np.array([0.0, 0.0, -GRAVITY, 0.0, 0.0, 0.0]))
    kin.set_frame_velocity_representation(Representations.BODY_FIXED_REPRESENTATION)
    if kin.NDoF != model.n_joints:
        raise RuntimeError(f"adam reads {kin.NDoF} joints from the URDF, the robot model has {model.n_joints}")

    q = cs.SX.sym("q", model.nq)
    v = cs.SX.sym("v", model.nv)
    joints, base_velocity, joint_velocities = q[7:], v[:6], v[6:]
    base_rotation = SO3.from_quat(q[3:7]).as_matrix()
    base_transform = cs.vertcat(cs.horzcat(base_rotation, q[:3]), cs.DM([[0, 0, 0, 1]]))

    mass_matrix = kin.mass_matrix(base_transform, joints) + cs.diag(model.model.armature)
    bias = kin.bias_force(base_transform, joints, base_velocity, joint_velocities)
    com_jacobian = kin.CoM_jacobian(base_transform, joints)
    # Newton's law on the whole body: the base's linear rows of eq. (14) hold the external force
    # in base axes, and at qdd = 0 they read C_lin = R^T (m com_ddot - m g), so com_ddot = R C_lin / m + g.
    gravity = cs.DM([0.0, 0.0, -GRAVITY])
    com_drift = base_rotation @ bias[:3] / kin.get_total_mass() + gravity
    outputs = {
        "H": mass_matrix,
        "C": bias,
        "com": kin.CoM_position(base_transform, joints),
        "vcom": com_jacobian @ v,
        "Jcom": com_jacobian,
        "com_drift": com_drift,
        "base_rotation": base_rotation,
    }
    for side in SIDES:
        outputs.update(_sole_terms(kin, side, *_sole_on_link(model, side), base_transform, joints, v))
    return cs.Function(NAME, [q, v], list(outputs.values()), ["q", "v"], list(outputs), {"cse": True})


def _sole_terms(kin: KinDynComputations, side: str, link: str, offset_rotation: np.ndarray,
                offset_position: np.ndarray, base_transform: cs.SX, joints: cs.SX, v: cs.SX) -> dict[str, cs.SX]:
    """Pose, LOCAL_WORLD_ALIGNED Jacobian and classical drift acceleration of one sole frame {F},
    a fixed offset (rotation, position p in link axes) on the foot link L.

    adam's body-fixed Jacobian J_L gives L's twist in L axes, [v_L; w_L] = J_L v, and with v
    constant (qdd = 0) its derivative d/dt J_L v = Jdot_L v = [a_L; alpha_L], L's spatial
    acceleration in L axes. On the rigid foot the point p moves with v_L + w_L x p, its classical
    acceleration is a_L + alpha_L x p + w_L x (v_L + w_L x p), and R_L turns both into world axes."""
    pose = kin.forward_kinematics(link, base_transform, joints)
    link_rotation = pose[:3, :3]
    jacobian = kin.jacobian(link, base_transform, joints)
    jacobian_dot = kin.jacobian_dot(link, base_transform, joints, v[:6], v[6:])
    lever = cs.DM(offset_position)
    linear_jacobian = jacobian[:3, :] - cs.skew(lever) @ jacobian[3:, :]  # v_L + w_L x p = v_L - [p]x w_L
    twist = jacobian @ v
    acceleration = jacobian_dot @ v
    omega = twist[3:]
    point_velocity = twist[:3] + cs.cross(omega, lever)
    point_acceleration = acceleration[:3] + cs.cross(acceleration[3:], lever) + cs.cross(omega, point_velocity)
    return {
        f"{side}_sole_position": pose[:3, 3] + link_rotation @ lever,
        f"{side}_sole_rotation": link_rotation @ cs.DM(offset_rotation),
        f"{side}_sole_jacobian": cs.vertcat(link_rotation @ linear_jacobian, link_rotation @ jacobian[3:, :]),
        f"{side}_sole_drift": cs.vertcat(link_rotation @ point_acceleration, link_rotation @ acceleration[3:]),
    }
