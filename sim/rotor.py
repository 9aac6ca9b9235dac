"""Reflected rotor inertia in PyBullet, which has no armature.

Pinocchio adds each joint's reflected rotor inertia J (config/robot.toml `rotor_inertia`) to the
diagonal of the joint-space mass matrix (armature). PyBullet cannot: an explicit torque
correction -J qdd from the previous step's acceleration is unstable on the light links (ankle
J = 0.0475 kg m^2 against a foot Iyy of 0.0008 kg m^2). Instead the emulator inflates the child
link's inertia about the joint axis, I' = I + J a a^T (a: the joint axis), which gives the
joint's own diagonal term exactly; it also couples J to the motion of every joint upstream whose
axis is parallel to a (as a rotor spinning with its link, not with its motor), which is the
approximation this choice accepts. The mode (`hardware.toml` rotor_inertia) is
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
        inflated = link.inertia.matrix() + joint.rotor_inertia * np.outer(axis, axis)
        index = body.link_index[joint.child]
        info = pybullet.getDynamicsInfo(body.id, index, physicsClientId=body.client)
        rot = _matrix(info[4])  # principal (inertial) frame -> link frame
        principal = rot.T @ inflated @ rot
        pybullet.changeDynamics(body.id, index, localInertiaDiagonal=np.diag(principal).tolist(),
                                physicsClientId=body.client)
        dropped[joint.child] = float(np.max(np.abs(principal - np.diag(np.diag(principal)))))
    return dropped
