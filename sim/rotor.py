"""Reflected rotor inertia in PyBullet, which has no armature.

Pinocchio adds each joint's reflected rotor inertia J (config/robot.toml `rotor_inertia`) to the
diagonal of the joint-space mass matrix (armature). PyBullet cannot: an explicit torque
correction -J qdd from the previous step's acceleration is unstable on the light links (ankle
J = 0.0475 kg m^2 against a foot Iyy of 0.0008 kg m^2). Instead the emulator inflates the
child link's inertia by that of a thin disc rotor on the joint axis a,
    I' = I + J a a^T + (J / 2) (1 - a a^T),
which gives the joint's own diagonal mass-matrix term exactly. The transverse J / 2 is what any
rigid body with moment J about a must carry (without it the inflated inertia breaks the triangle
inequality and PyBullet's inverse dynamics refuses it). The disc turns with its link, not at N
times the link's speed with its motor, so J also enters the motion of every joint upstream (J
along parallel axes, J / 2 along perpendicular ones): the approximation this choice accepts.
The mode (`hardware.toml` rotor_inertia) is
"none", "foot_link" (ankle joints only) or "all_links"; the measured effect is in README.

PyBullet holds a link's inertia as a diagonal in its principal frame, fixed at load time; the
inflated inertia is projected on that frame (the off-diagonal remainder is returned, to report).
"""

from __future__ import annotations

import numpy as np
import pybullet

from stepmpc.config.robot import RobotConfig


def _matrix(quat_xyzw) -> np.ndarray:
    return np.array(pybullet.getMatrixFromQuaternion(quat_xyzw)).reshape(3, 3)


def joints_to_inflate(robot: RobotConfig, mode: str) -> list:
    """The actuated joints whose child link takes its rotor inertia, for a rotor_inertia mode."""
    if mode == "none":
        return []
    feet = {"left_foot", "right_foot"}
    return [j for j in robot.actuated_joints if mode == "all_links" or j.child in feet]


def apply_rotor_inertia(body, mode: str) -> dict[str, float]:
    """Inflate child-link inertias of `body` (a PybulletBody) per `mode`. Returns, per inflated
    link, the largest dropped off-diagonal term of the projected inertia, kg m^2."""
    dropped = {}
    for joint in joints_to_inflate(body.robot, mode):
        link = body.robot.link(joint.child)
        axis = np.asarray(joint.axis, float)
        along = np.outer(axis, axis)
        inflated = link.inertia.matrix() + joint.rotor_inertia * (along + 0.5 * (np.eye(3) - along))
        index = body.link_index[joint.child]
        info = pybullet.getDynamicsInfo(body.id, index, physicsClientId=body.client)
        rot = _matrix(info[4])  # principal (inertial) frame -> link frame
        principal = rot.T @ inflated @ rot
        pybullet.changeDynamics(body.id, index, localInertiaDiagonal=np.diag(principal).tolist(),
                                physicsClientId=body.client)
        dropped[joint.child] = float(np.max(np.abs(principal - np.diag(np.diag(principal)))))
    return dropped


MODES = ("none", "foot_link", "all_links")


def _pybullet_mass_matrix(robot: RobotConfig, mode: str, q: np.ndarray) -> np.ndarray:
    from .body import PybulletBody

    client = pybullet.connect(pybullet.DIRECT)
    try:
        body = PybulletBody(robot, client)
        apply_rotor_inertia(body, mode)
        body.set_state(q[:3], q[3:7], q[7:])
        return np.array(pybullet.calculateMassMatrix(body.id, [float(v) for v in q[7:]], physicsClientId=client))
    finally:
        pybullet.disconnect(client)


def rotor_inertia_effect(robot: RobotConfig) -> dict:
    """The measured effect of each mode in the nominal stance: per actuated joint, the joint
    acceleration per unit joint torque step, (M^-1)_ii in rad/s^2 per N m, from the floating-base
    joint-space mass matrix M of PyBullet (`calculateMassMatrix`) and of Pinocchio (`crba`) with
    and without armature; and its ratio PyBullet / Pinocchio-with-armature (1 is exact)."""
    import pinocchio as pin

    from stepmpc.model import RobotModel

    model = RobotModel(robot)
    q = model.nominal_configuration

    def crba(armature: bool) -> np.ndarray:
        pmodel = model.model.copy()
        if not armature:
            pmodel.armature[:] = 0.0
        upper = pin.crba(pmodel, pmodel.createData(), q)
        return np.triu(upper) + np.triu(upper, 1).T

    def response(mass: np.ndarray) -> np.ndarray:
        return np.diag(np.linalg.inv(mass))[6:]

    reference = response(crba(True))
    out = {"joints": list(robot.actuated_joint_names),
           "pinocchio_armature": reference.tolist(),
           "pinocchio_no_armature": response(crba(False)).tolist(), "modes": {}}
    for mode in MODES:
        ratio = response(_pybullet_mass_matrix(robot, mode, q)) / reference
        out["modes"][mode] = {"ratio": ratio.tolist(), "worst_factor": float(np.max(np.maximum(ratio, 1.0 / ratio)))}
    return out
