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
The mode (`hardware.toml` rotor_inertia) is "none", "foot_link" (ankle joints only) or
"all_links"; `stepmpc rotor-inertia` measures the effect.

How it gets into PyBullet. `changeDynamics(localInertiaDiagonal=...)` only sets the diagonal in
the principal frame PyBullet fixed at load time, and the rotor turns that frame: projecting
drops up to 0.0028 kg m^2 (a quarter of the hip-yaw J). So the emulator loads instead the URDF
that the unchanged generator (`stepmpc.model.urdf_text`) writes for a copy of the robot config
whose link inertias carry their rotors (`emulator_robot`). Pinocchio keeps the original
description, with armature.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pybullet

from stepmpc.config.robot import Inertia, RobotConfig


def joints_to_inflate(robot: RobotConfig, mode: str) -> list:
    """The actuated joints whose child link takes its rotor inertia, for a rotor_inertia mode."""
    if mode == "none":
        return []
    feet = {"left_foot", "right_foot"}
    return [j for j in robot.actuated_joints if mode == "all_links" or j.child in feet]


def emulator_robot(robot: RobotConfig, mode: str) -> RobotConfig:
    """A copy of `robot` whose child links carry a disc rotor of each inflated joint, I' = I +
    J a a^T + (J / 2)(1 - a a^T) about the link CoM (kg m^2, link axes), for PyBullet only."""
    rotors = {j.child: j for j in joints_to_inflate(robot, mode)}
    links = []
    for link in robot.links:
        joint = rotors.get(link.name)
        if joint is not None:
            axis = np.asarray(joint.axis, float)
            along = np.outer(axis, axis)
            m = link.inertia.matrix() + joint.rotor_inertia * (along + 0.5 * (np.eye(3) - along))
            link = dataclasses.replace(link, inertia=Inertia(ixx=float(m[0, 0]), ixy=float(m[0, 1]),
                                                             ixz=float(m[0, 2]), iyy=float(m[1, 1]),
                                                             iyz=float(m[1, 2]), izz=float(m[2, 2])))
        links.append(link)
    return dataclasses.replace(robot, links=tuple(links))


MODES = ("none", "foot_link", "all_links")


def _pybullet_mass_matrix(robot: RobotConfig, mode: str, q: np.ndarray) -> np.ndarray:
    """PyBullet's joint-space mass matrix at q, the emulator's robot with rotor mode `mode`."""
    from .body import PybulletBody

    client = pybullet.connect(pybullet.DIRECT)
    try:
        body = PybulletBody(emulator_robot(robot, mode), client)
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


def standing_error(config, mode: str, seconds: float = 2.0, kp: float = 600.0, kd: float = 10.0) -> float:
    """Largest joint error (rad) over the last quarter of `seconds` of standing under a joint PD
    (kp N m/rad, kd N m s/rad, every joint) in the emulator with rotor-inertia `mode`: the
    closed-loop symptom of a joint that answers torque too fast."""
    import dataclasses

    from stepmpc.config import Config
    from stepmpc.messages import JointCommand

    from .emulator import Emulator

    hardware = dataclasses.replace(config.hardware, rotor_inertia=mode)
    q_des = config.robot.nominal_joint_vector()
    n = len(q_des)
    worst = 0.0
    with Emulator(Config({**config.sections, "hardware": hardware}), "stand", seed=0) as em:
        packet = em.reset()
        em.arm()
        ticks = int(round(seconds * hardware.tick_rate))
        for tick in range(ticks):
            packet = em.tick(JointCommand(seq=packet.seq, q_des=q_des, kp=np.full(n, kp), kd=np.full(n, kd)))
            if tick >= 0.75 * ticks:
                worst = max(worst, float(np.max(np.abs(em.ground_truth().joint_position - q_des))))
    return worst
