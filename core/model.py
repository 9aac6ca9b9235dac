"""The robot model: the URDF generated from `config/robot.toml`, and its Pinocchio model.

One description serves both engines: `urdf_text()` writes it deterministically (primitive shapes,
no meshes), Pinocchio loads it with a free-flyer root (`RobotModel`), the emulator loads the same
text into PyBullet. Derived quantities (total mass, CoM, composite inertia, standing height) are
computed here from the model, never typed in.

Conventions. Units SI; world frame x forward, y left, z up, ground at z = 0.
Pinocchio configuration q = [p_base_in_world (3), quat_base_to_world xyzw (4), joints (18)],
velocity v = [linear velocity of the base in the base frame (3), angular velocity in the base
frame (3), joint velocities (18)]. Joints are in `RobotConfig.actuated_joint_names` order.

The line foot: each foot's collision is two spheres whose lowest points are the heel and toe
points of `[foot]`, so contact is a segment along the foot's x axis and can carry no roll moment
(Ding et al. 2022, sec. II-D). Frames `<side>_sole`, `<side>_toe`, `<side>_heel` are added to the
Pinocchio model on the ankle joint; `<side>_sole` is the contact frame {F} of eq. (12).
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
import pinocchio as pin

from .config.robot import Collision, Joint, Link, RobotConfig

SIDES = ("left", "right")
GRAVITY = 9.81  # m/s^2, the magnitude used by every engine in the product


def yaw_of(rotation: np.ndarray) -> np.ndarray:
    """Yaw (rad, about world z from world x) of rotations body -> world, shape (..., 3, 3): the
    heading of the body's x axis projected on the ground."""
    rotation = np.asarray(rotation, float)
    return np.arctan2(rotation[..., 1, 0], rotation[..., 0, 0])


def _fmt(value: float) -> str:
    # repr() of a float is the shortest string that round-trips: deterministic and exact.
    return repr(float(value))


def _vec(values) -> str:
    return " ".join(_fmt(v) for v in values)


def _geometry(shape: Collision) -> str:
    if shape.type == "box":
        return f'<box size="{_vec(shape.size)}"/>'
    return f'<cylinder radius="{_fmt(shape.radius)}" length="{_fmt(shape.length)}"/>'


def _link_xml(link: Link, robot: RobotConfig) -> list[str]:
    i = link.inertia
    lines = [
        f"  <link name={quoteattr(link.name)}>",
        "    <inertial>",
        f'      <origin xyz="{_vec(link.com)}" rpy="0 0 0"/>',
        f'      <mass value="{_fmt(link.mass)}"/>',
        f'      <inertia ixx="{_fmt(i.ixx)}" ixy="{_fmt(i.ixy)}" ixz="{_fmt(i.ixz)}" '
        f'iyy="{_fmt(i.iyy)}" iyz="{_fmt(i.iyz)}" izz="{_fmt(i.izz)}"/>',
        "    </inertial>",
        "    <visual>",
        f'      <origin xyz="{_vec(link.collision.xyz)}" rpy="{_vec(link.collision.rpy)}"/>',
        f"      <geometry>{_geometry(link.collision)}</geometry>",
        "    </visual>",
    ]
    if link.name in {f"{side}_foot" for side in SIDES}:
        foot = robot.foot
        for point in (foot.heel_point(), foot.toe_point()):
            centre = point + np.array([0.0, 0.0, foot.contact_radius])
            lines += [
                "    <collision>",
                f'      <origin xyz="{_vec(centre)}" rpy="0 0 0"/>',
                f'      <geometry><sphere radius="{_fmt(foot.contact_radius)}"/></geometry>',
                "    </collision>",
            ]
    else:
        lines += [
            "    <collision>",
            f'      <origin xyz="{_vec(link.collision.xyz)}" rpy="{_vec(link.collision.rpy)}"/>',
            f"      <geometry>{_geometry(link.collision)}</geometry>",
            "    </collision>",
        ]
    lines.append("  </link>")
    return lines


def _joint_xml(joint: Joint) -> list[str]:
    lines = [
        f"  <joint name={quoteattr(joint.name)} type={quoteattr(joint.type)}>",
        f"    <parent link={quoteattr(joint.parent)}/>",
        f"    <child link={quoteattr(joint.child)}/>",
        f'    <origin xyz="{_vec(joint.xyz)}" rpy="{_vec(joint.rpy)}"/>',
    ]
    if joint.type == "revolute":
        lines += [
            f'    <axis xyz="{_vec(joint.axis)}"/>',
            f'    <limit lower="{_fmt(joint.lower)}" upper="{_fmt(joint.upper)}" '
            f'effort="{_fmt(joint.effort_limit)}" velocity="{_fmt(joint.velocity_limit)}"/>',
        ]
    lines.append("  </joint>")
    return lines


def urdf_text(robot: RobotConfig) -> str:
    """The robot's URDF, deterministic: the same config gives byte-identical text.

    Links and joints are written depth-first in config order, so that Pinocchio and PyBullet
    number the actuated joints in `robot.actuated_joint_names` order."""
    lines = ['<?xml version="1.0"?>', f"<robot name={quoteattr(robot.name)}>"]
    children: dict[str, list[Joint]] = {}
    for joint in robot.joints:
        children.setdefault(joint.parent, []).append(joint)

    def visit(link_name: str) -> None:
        lines.extend(_link_xml(robot.link(link_name), robot))
        for joint in children.get(link_name, []):
            lines.extend(_joint_xml(joint))
            visit(joint.child)

    visit(robot.base_link)
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def urdf_file(robot: RobotConfig) -> Path:
    """Path of the URDF on disk (for PyBullet), written once per distinct content under the
    user cache directory ($XDG_CACHE_HOME or ~/.cache)/stepmpc/urdf/."""
    text = urdf_text(robot)
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    cache = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "stepmpc" / "urdf"
    path = cache / f"{robot.name}-{digest}.urdf"
    if not path.exists():
        cache.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(text)
        tmp.replace(path)
    return path


@dataclass(frozen=True)
class FootFrames:
    """Pinocchio frame ids of one foot's contact frames."""

    sole: int
    toe: int
    heel: int


class RobotModel:
    """Pinocchio model of the robot with a free-flyer base, rotor inertia as armature.

    All quantities SI, world frame x forward, y left, z up (see module docstring for q and v)."""

    def __init__(self, robot: RobotConfig):
        self.robot = robot
        self.model: pin.Model = pin.buildModelFromXML(urdf_text(robot), pin.JointModelFreeFlyer())
        self.model.gravity.linear = np.array([0.0, 0.0, -GRAVITY])
        names = [self.model.names[i] for i in range(2, self.model.njoints)]
        if tuple(names) != robot.actuated_joint_names:
            raise RuntimeError(
                f"Pinocchio numbers the joints {names}; order the [[joint]] entries of the robot config "
                "the same way, so that every joint vector has one order")
        # Reflected rotor inertia enters as armature: a diagonal term of the joint-space mass matrix.
        armature = np.zeros(self.model.nv)
        armature[6:] = [j.rotor_inertia for j in robot.actuated_joints]
        self.model.armature = armature
        self.feet = {side: self._add_foot_frames(side) for side in SIDES}
        self.data = self.model.createData()

    def _add_foot_frames(self, side: str) -> FootFrames:
        foot_frame = self.model.getFrameId(f"{side}_foot")
        parent = self.model.frames[foot_frame]
        ids = {}
        for name, point in (("sole", self.robot.foot.sole_point()), ("toe", self.robot.foot.toe_point()),
                            ("heel", self.robot.foot.heel_point())):
            placement = parent.placement * pin.SE3(np.eye(3), point)
            frame = pin.Frame(f"{side}_{name}", parent.parentJoint, foot_frame, placement, pin.FrameType.OP_FRAME)
            ids[name] = self.model.addFrame(frame)
        return FootFrames(**ids)

    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def nv(self) -> int:
        return self.model.nv

    @property
    def n_joints(self) -> int:
        """Number of actuated joints."""
        return self.model.nv - 6

    @cached_property
    def total_mass(self) -> float:
        """Total mass, kg."""
        return float(pin.computeTotalMass(self.model))

    def configuration(self, joint_angles: np.ndarray, base_position=(0.0, 0.0, 0.0),
                      base_quat_xyzw=(0.0, 0.0, 0.0, 1.0)) -> np.ndarray:
        """Pinocchio q from joint angles (rad), base position (m, world) and orientation."""
        return np.concatenate([np.asarray(base_position, float), np.asarray(base_quat_xyzw, float),
                               np.asarray(joint_angles, float)])

    def contact_points_in_world(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """Heel and toe points of both feet in the world frame, m: keys '<side>_heel', '<side>_toe'."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return {f"{side}_{name}": self.data.oMf[getattr(self.feet[side], name)].translation.copy()
                for side in SIDES for name in ("heel", "toe")}

    @cached_property
    def nominal_configuration(self) -> np.ndarray:
        """q of the nominal stance, base level above the origin, its height chosen so that the
        lowest heel/toe point of either foot touches the ground z = 0."""
        q = self.configuration(self.robot.nominal_joint_vector())
        lowest = min(p[2] for p in self.contact_points_in_world(q).values())
        q[2] = -lowest
        return q

    def com(self, q: np.ndarray) -> np.ndarray:
        """Whole-body CoM in the world frame, m."""
        return pin.centerOfMass(self.model, self.data, q).copy()

    def composite_inertia(self, q: np.ndarray) -> np.ndarray:
        """Composite rigid-body inertia about the whole-body CoM, world axes, kg m^2 (rotor
        inertia excluded: it is a joint-space term, not a body inertia)."""
        pin.ccrba(self.model, self.data, q, np.zeros(self.model.nv))
        return self.data.Ig.inertia.copy()

    def foot_placement(self, q: np.ndarray, side: str) -> pin.SE3:
        """Pose of the sole frame {F} of one foot in the world."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.feet[side].sole].copy()

    def joint_limits(self) -> list[dict]:
        """Per actuated joint: name, lower/upper (rad), velocity (rad/s), effort (N m), rotor inertia."""
        return [dict(name=j.name, lower=j.lower, upper=j.upper, velocity=j.velocity_limit, effort=j.effort_limit,
                     rotor_inertia=j.rotor_inertia) for j in self.robot.actuated_joints]

    def sagittal_reach(self, com_rise: float = 0.0) -> tuple[float, float]:
        """How far ahead of and behind the nominal stance's CoM (m, world x, both positive) the left
        sole reaches the ground with the left leg straight (every leg joint at zero but the hip
        pitch, swept forward and back within its limits until the sole rises to the ground), the
        hip roll at its nominal angle and the base `com_rise` m above its nominal height. The
        LMPC's leg-extension bound r_max^x (eq. (11), the step relative to the CoM) beyond the
        smaller asks for a step the legs cannot take; `com_rise` shows how a climbing CoM (the
        vault) shortens the reach."""
        q = self.nominal_configuration.copy()
        q[2] += com_rise
        com_x = self.com(self.nominal_configuration)[0]
        leg = self._left_leg()
        roll = next(j for j in leg if j.axis is not None and abs(j.axis[0]) > 0.99)
        pitch = leg[[j.axis is not None and abs(j.axis[1]) > 0.99 for j in leg].index(True)]  # the first about y: the hip's
        for joint in leg:
            if joint is not roll:
                q[self._index_q(joint.name)] = 0.0
        index = self._index_q(pitch.name)
        reach = []
        # About +y a negative hip pitch swings the foot forward (+x), a positive one back.
        for last in ((pitch.lower, pitch.upper) if pitch.axis[1] > 0 else (pitch.upper, pitch.lower)):
            for angle in np.linspace(0.0, last, 2001):
                q[index] = angle
                sole = self.foot_placement(q, "left").translation
                if sole[2] >= 0.0:
                    reach.append(abs(float(sole[0] - com_x)))
                    break
            else:
                raise RuntimeError(f"the straight left leg does not reach the ground within {pitch.name}'s limits")
        return reach[0], reach[1]

    @cached_property
    def stride_reach(self) -> float:
        """The longest fore-aft step the legs span, sole to sole (m): the stance leg straight
        behind the CoM, the swing leg straight ahead of it, the base at its nominal height
        (`sagittal_reach`). The stride bound from the stance sole (eq. (10)'s delta_c_max^x, the
        capture-point policy's stride_limit.forward) beyond it asks for a step the legs cannot take."""
        forward, backward = self.sagittal_reach()
        return forward + backward

    def _index_q(self, joint_name: str) -> int:
        """The index of a joint's angle in q."""
        return self.model.joints[self.model.getJointId(joint_name)].idx_q

    def _left_leg(self) -> list[Joint]:
        """The actuated joints from the base to the left sole, in chain order."""
        chain = [self.model.names[j] for j in self.model.supports[self.model.frames[self.feet["left"].sole].parentJoint]]
        joints = {j.name: j for j in self.robot.actuated_joints}
        return [joints[name] for name in chain if name in joints]

    @cached_property
    def lateral_reach(self) -> float:
        """The widest step this robot's legs reach sideways, m: left sole minus right sole along
        y with the right foot in the nominal stance and the left leg straight (every leg joint at
        zero but the hip roll about x, raised until the sole reaches the ground), the base at its
        nominal height. A stride bound beyond it asks for a step the legs cannot take; one close
        to it, for a straight, singular leg."""
        q = self.nominal_configuration.copy()
        leg = self._left_leg()
        roll = next(j for j in leg if j.axis is not None and abs(j.axis[0]) > 0.99)
        for joint in leg:
            q[self._index_q(joint.name)] = 0.0
        index = self._index_q(roll.name)
        # About +x a positive angle swings the left foot outward (+y); about -x a negative one.
        last = roll.upper if roll.axis[0] > 0 else roll.lower
        right = self.foot_placement(q, "right").translation[1]
        for angle in np.linspace(0.0, last, 1001):
            q[index] = angle
            sole = self.foot_placement(q, "left").translation
            if sole[2] >= 0.0:
                return float(sole[1] - right)
        raise RuntimeError(f"the straight left leg does not reach the ground within {roll.name}'s limits")
