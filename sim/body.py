"""The robot as a PyBullet multibody, loaded from the same generated URDF as Pinocchio.

PyBullet reports a link's pose at its inertial (CoM) frame; this module converts to the URDF
link frames, so that every pose it returns means the same as in `stepmpc.model`. Units SI, world
frame x forward, y left, z up. Joint vectors are in `RobotConfig.actuated_joint_names` order.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet

from stepmpc.config.robot import RobotConfig
from stepmpc.model import SIDES, urdf_file


def _matrix(quat_xyzw) -> np.ndarray:
    return np.array(pybullet.getMatrixFromQuaternion(quat_xyzw)).reshape(3, 3)


class PybulletBody:
    """The robot loaded into PyBullet client `client` (a physics client id)."""

    def __init__(self, robot: RobotConfig, client: int, base_position=(0.0, 0.0, 1.0),
                 base_quat_xyzw=(0.0, 0.0, 0.0, 1.0)):
        self.robot = robot
        self.client = client
        flags = pybullet.URDF_USE_INERTIA_FROM_FILE
        self.id = pybullet.loadURDF(str(urdf_file(robot)), base_position, base_quat_xyzw, flags=flags,
                                    physicsClientId=client)
        self.link_index = {pybullet.getBodyInfo(self.id, physicsClientId=client)[0].decode(): -1}
        self.joint_index: dict[str, int] = {}
        for i in range(pybullet.getNumJoints(self.id, physicsClientId=client)):
            info = pybullet.getJointInfo(self.id, i, physicsClientId=client)
            self.link_index[info[12].decode()] = i
            if info[2] == pybullet.JOINT_REVOLUTE:
                self.joint_index[info[1].decode()] = i
        order = tuple(self.joint_index)
        if order != robot.actuated_joint_names:
            raise RuntimeError(f"PyBullet joint order {order} differs from the config's")
        self.joint_ids = [self.joint_index[n] for n in robot.actuated_joint_names]
        base_info = pybullet.getDynamicsInfo(self.id, -1, physicsClientId=client)
        # Pose of the base's inertial frame in the base link frame (PyBullet reports the former).
        self._base_inertial_pos = np.array(base_info[3])
        self._base_inertial_rot = _matrix(base_info[4])

    def link_names(self) -> list[str]:
        return list(self.link_index)

    def set_state(self, base_position, base_quat_xyzw, joint_angles, joint_velocities=None) -> None:
        """Place the base link frame (m, world; quaternion xyzw) and set joint angles (rad) and
        velocities (rad/s); base twist zero."""
        rot = _matrix(base_quat_xyzw)
        inertial_pos = np.asarray(base_position, float) + rot @ self._base_inertial_pos
        inertial_quat = self._quat_from_matrix(rot @ self._base_inertial_rot)
        pybullet.resetBasePositionAndOrientation(self.id, inertial_pos.tolist(), inertial_quat,
                                                 physicsClientId=self.client)
        pybullet.resetBaseVelocity(self.id, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)
        velocities = np.zeros(len(self.joint_ids)) if joint_velocities is None else joint_velocities
        for jid, angle, rate in zip(self.joint_ids, joint_angles, velocities):
            pybullet.resetJointState(self.id, jid, float(angle), float(rate), physicsClientId=self.client)

    @staticmethod
    def _quat_from_matrix(rot: np.ndarray) -> list[float]:
        """Quaternion xyzw of a rotation matrix (Shepperd's method; on Python floats, as the
        emulator converts every tick's base rotation)."""
        rot = np.asarray(rot, float).tolist()
        trace = rot[0][0] + rot[1][1] + rot[2][2]
        if trace > 0:
            s = 2.0 * math.sqrt(trace + 1.0)
            q = [(rot[2][1] - rot[1][2]) / s, (rot[0][2] - rot[2][0]) / s, (rot[1][0] - rot[0][1]) / s, 0.25 * s]
        else:
            diagonal = [rot[0][0], rot[1][1], rot[2][2]]
            i = diagonal.index(max(diagonal))  # the first largest, as np.argmax
            j, k = (i + 1) % 3, (i + 2) % 3
            s = 2.0 * math.sqrt(1.0 + rot[i][i] - rot[j][j] - rot[k][k])
            q = [0.0, 0.0, 0.0, (rot[k][j] - rot[j][k]) / s]
            q[i] = 0.25 * s
            q[j] = (rot[j][i] + rot[i][j]) / s
            q[k] = (rot[k][i] + rot[i][k]) / s
        return q

    def base_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Base link frame: position in the world (m) and rotation matrix base -> world."""
        com, quat = pybullet.getBasePositionAndOrientation(self.id, physicsClientId=self.client)
        return self.base_frame(com, quat)

    def base_frame(self, inertial_position, inertial_quat_xyzw) -> tuple[np.ndarray, np.ndarray]:
        """The base link frame (position m, rotation base -> world) from the pose of the base's
        inertial frame, which is what PyBullet reports."""
        rot_inertial = _matrix(inertial_quat_xyzw)
        rot = rot_inertial @ self._base_inertial_rot.T
        return np.array(inertial_position) - rot @ self._base_inertial_pos, rot

    def link_frame(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """A link's URDF frame: position in the world (m) and rotation matrix link -> world."""
        index = self.link_index[name]
        if index == -1:
            return self.base_pose()
        state = pybullet.getLinkState(self.id, index, computeForwardKinematics=True, physicsClientId=self.client)
        return np.array(state[4]), _matrix(state[5])

    def link_com(self, name: str) -> np.ndarray:
        """A link's CoM in the world, m."""
        index = self.link_index[name]
        if index == -1:
            return np.array(pybullet.getBasePositionAndOrientation(self.id, physicsClientId=self.client)[0])
        state = pybullet.getLinkState(self.id, index, computeForwardKinematics=True, physicsClientId=self.client)
        return np.array(state[0])

    def link_mass(self, name: str) -> float:
        """A link's mass as PyBullet has it, kg."""
        return float(pybullet.getDynamicsInfo(self.id, self.link_index[name], physicsClientId=self.client)[0])

    def total_mass(self) -> float:
        """Total mass, kg."""
        return sum(self.link_mass(n) for n in self.link_index)

    def com(self) -> np.ndarray:
        """Whole-body CoM in the world, m."""
        total = np.zeros(3)
        for name in self.link_index:
            total += self.link_mass(name) * self.link_com(name)
        return total / self.total_mass()

    def composite_inertia(self) -> np.ndarray:
        """Composite rigid-body inertia about the whole-body CoM, world axes, kg m^2."""
        com = self.com()
        total = np.zeros((3, 3))
        for name, index in self.link_index.items():
            info = pybullet.getDynamicsInfo(self.id, index, physicsClientId=self.client)
            if index == -1:
                _, rot_com = pybullet.getBasePositionAndOrientation(self.id, physicsClientId=self.client)
            else:
                rot_com = pybullet.getLinkState(self.id, index, computeForwardKinematics=True,
                                                physicsClientId=self.client)[1]
            rot = _matrix(rot_com)
            inertia = rot @ np.diag(info[2]) @ rot.T
            r = self.link_com(name) - com
            total += inertia + info[0] * (np.dot(r, r) * np.eye(3) - np.outer(r, r))
        return total

    def contact_points_in_world(self) -> dict[str, np.ndarray]:
        """Lowest points of the heel and toe spheres of both feet, world frame, m: keys
        '<side>_heel', '<side>_toe' (from the collision shapes PyBullet holds)."""
        points = {}
        for side in SIDES:
            pos, rot = self.link_frame(f"{side}_foot")
            shapes = pybullet.getCollisionShapeData(self.id, self.link_index[f"{side}_foot"],
                                                    physicsClientId=self.client)
            spheres = sorted((s for s in shapes if s[2] == pybullet.GEOM_SPHERE), key=lambda s: s[5][0])
            if len(spheres) != 2:
                raise RuntimeError(f"{side}_foot should carry two contact spheres, has {len(spheres)}")
            for name, shape in zip(("heel", "toe"), spheres):
                radius = shape[3][0]
                centre_in_inertial = np.array(shape[5])
                # getCollisionShapeData gives the shape pose in the link's inertial frame.
                info = pybullet.getDynamicsInfo(self.id, self.link_index[f"{side}_foot"], physicsClientId=self.client)
                inertial_pos, inertial_rot = np.array(info[3]), _matrix(info[4])
                centre_in_link = inertial_pos + inertial_rot @ centre_in_inertial
                centre = pos + rot @ centre_in_link
                points[f"{side}_{name}"] = centre - rot @ np.array([0.0, 0.0, radius])
        return points

    def joint_limits(self) -> list[dict]:
        """Per actuated joint, as PyBullet parsed them: name, lower, upper (rad), velocity (rad/s),
        effort (N m)."""
        out = []
        for name, jid in zip(self.robot.actuated_joint_names, self.joint_ids):
            info = pybullet.getJointInfo(self.id, jid, physicsClientId=self.client)
            out.append(dict(name=name, lower=info[8], upper=info[9], effort=info[10], velocity=info[11]))
        return out
