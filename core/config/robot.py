"""Robot description: links, joints, line foot and nominal stance (`config/robot.toml`).

Units SI; frames x forward, y left, z up. A joint's `xyz`/`rpy` is the pose of its child link
frame in its parent link frame (URDF convention, rpy fixed-axis). Derived quantities (total mass,
CoM, composite inertia, standing height) are computed from this by `stepmpc.model`, never stored.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from .loader import check

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Inertia:
    """Rotational inertia about the link CoM, axes parallel to the link frame, in kg m^2."""

    ixx: float
    ixy: float
    ixz: float
    iyy: float
    iyz: float
    izz: float

    def matrix(self) -> np.ndarray:
        return np.array(
            [[self.ixx, self.ixy, self.ixz], [self.ixy, self.iyy, self.iyz], [self.ixz, self.iyz, self.izz]]
        )

    def validate(self) -> None:
        eig = np.linalg.eigvalsh(self.matrix())
        if eig[0] <= 0.0:
            raise ValueError(f"inertia must be positive definite (principal moments {eig.tolist()} kg m^2)")
        if eig[0] + eig[1] < eig[2] * (1.0 - 1e-9):
            raise ValueError(f"inertia violates the triangle inequality (principal moments {eig.tolist()})")


@dataclass(frozen=True)
class Collision:
    """A primitive collision/visual shape in the link frame: box (size, m), or cylinder along its
    local z (radius, length, m), posed by xyz (m) and rpy (rad)."""

    type: Literal["box", "cylinder"]
    xyz: Vec3
    rpy: Vec3
    estimated: bool
    size: tuple[float, float, float] | None = field(default=None, metadata=check(gt=0.0, unit="m"))
    radius: float | None = field(default=None, metadata=check(gt=0.0, unit="m"))
    length: float | None = field(default=None, metadata=check(gt=0.0, unit="m"))

    def validate(self) -> None:
        if self.type == "box" and self.size is None:
            raise ValueError("a box needs `size`")
        if self.type == "cylinder" and (self.radius is None or self.length is None):
            raise ValueError("a cylinder needs `radius` and `length`")


@dataclass(frozen=True)
class Link:
    name: str
    mass: float = field(metadata=check(gt=0.0, unit="kg"))
    com: Vec3 = field(metadata=check(unit="m", doc="CoM in the link frame"))
    inertia: Inertia
    collision: Collision
    source: str


@dataclass(frozen=True)
class Joint:
    """A revolute joint (actuated) or a fixed joint between two links."""

    name: str
    type: Literal["revolute", "fixed"]
    parent: str
    child: str
    xyz: Vec3 = field(metadata=check(unit="m"))
    rpy: Vec3 = field(metadata=check(unit="rad"))
    source: str
    axis: Vec3 | None = None
    lower: float | None = field(default=None, metadata=check(unit="rad"))
    upper: float | None = field(default=None, metadata=check(unit="rad"))
    velocity_limit: float | None = field(default=None, metadata=check(gt=0.0, unit="rad/s"))
    effort_limit: float | None = field(default=None, metadata=check(gt=0.0, unit="N m"))
    rotor_inertia: float | None = field(default=None, metadata=check(ge=0.0, unit="kg m^2"))
    gear_ratio: float | None = field(default=None, metadata=check(gt=0.0))

    def validate(self) -> None:
        if self.type != "revolute":
            return
        missing = [
            k
            for k in ("axis", "lower", "upper", "velocity_limit", "effort_limit", "rotor_inertia", "gear_ratio")
            if getattr(self, k) is None
        ]
        if missing:
            raise ValueError(f"revolute joint {self.name!r} needs {', '.join(missing)}")
        if not self.lower < self.upper:
            raise ValueError(f"joint {self.name!r}: lower limit {self.lower} must be below upper {self.upper} rad")
        if abs(np.linalg.norm(self.axis) - 1.0) > 1e-9:
            raise ValueError(f"joint {self.name!r}: axis {self.axis} must be a unit vector")


@dataclass(frozen=True)
class Foot:
    """Line foot (Ding et al. 2022, sec. II-D), in the foot link frame (origin on the ankle axis)."""

    toe_length: float = field(metadata=check(ge=0.0, unit="m", doc="l_t: toe point ahead of the ankle"))
    heel_length: float = field(metadata=check(ge=0.0, unit="m", doc="l_h: heel point behind the ankle"))
    sole_height: float = field(metadata=check(gt=0.0, unit="m", doc="sole below the ankle-pitch axis"))
    width: float = field(metadata=check(gt=0.0, unit="m"))
    contact_radius: float = field(metadata=check(gt=0.0, unit="m", doc="heel/toe sphere radius"))

    def validate(self) -> None:
        if self.contact_radius > self.sole_height:
            raise ValueError(f"contact_radius {self.contact_radius} m must not exceed sole_height {self.sole_height} m")

    def toe_point(self) -> np.ndarray:
        """Toe contact point in the foot frame, m."""
        return np.array([self.toe_length, 0.0, -self.sole_height])

    def heel_point(self) -> np.ndarray:
        """Heel contact point in the foot frame, m."""
        return np.array([-self.heel_length, 0.0, -self.sole_height])

    def sole_point(self) -> np.ndarray:
        """Origin of the contact frame {F}: the ankle's projection on the sole, m."""
        return np.array([0.0, 0.0, -self.sole_height])


@dataclass(frozen=True)
class NominalStance:
    joint_angles: dict[str, float] = field(metadata=check(unit="rad"))


@dataclass(frozen=True)
class RobotConfig:
    name: str
    base_link: str
    foot: Foot
    nominal_stance: NominalStance
    links: tuple[Link, ...] = field(metadata={"toml": "link"})
    joints: tuple[Joint, ...] = field(metadata={"toml": "joint"})

    def validate(self) -> None:
        link_names = [link.name for link in self.links]
        if len(set(link_names)) != len(link_names):
            raise ValueError("link names must be unique")
        if self.base_link not in link_names:
            raise ValueError(f"base_link {self.base_link!r} is not a link")
        joint_names = [j.name for j in self.joints]
        if len(set(joint_names)) != len(joint_names):
            raise ValueError("joint names must be unique")
        children = set()
        for joint in self.joints:
            for end in (joint.parent, joint.child):
                if end not in link_names:
                    raise ValueError(f"joint {joint.name!r} names unknown link {end!r}")
            if joint.child in children or joint.child == self.base_link:
                raise ValueError(f"link {joint.child!r} has more than one parent")
            children.add(joint.child)
        for name, angle in self.nominal_stance.joint_angles.items():
            joint = self.joint(name)
            if joint.type != "revolute":
                raise ValueError(f"nominal_stance names {name!r}, which is not a revolute joint")
            if not joint.lower <= angle <= joint.upper:
                raise ValueError(f"nominal_stance.{name} = {angle} rad is outside [{joint.lower}, {joint.upper}]")
        for side in ("left", "right"):
            if f"{side}_foot" not in link_names:
                raise ValueError(f"the robot needs a link named {side}_foot")

    def joint(self, name: str) -> Joint:
        for joint in self.joints:
            if joint.name == name:
                return joint
        raise ValueError(f"no joint named {name!r}")

    def link(self, name: str) -> Link:
        for link in self.links:
            if link.name == name:
                return link
        raise ValueError(f"no link named {name!r}")

    @property
    def actuated_joints(self) -> tuple[Joint, ...]:
        """Revolute joints in file order: the joint order of every vector in the product."""
        return tuple(j for j in self.joints if j.type == "revolute")

    @property
    def actuated_joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.actuated_joints)

    def nominal_joint_vector(self) -> np.ndarray:
        """Nominal joint angles in actuated-joint order, rad."""
        return np.array([self.nominal_stance.joint_angles.get(n, 0.0) for n in self.actuated_joint_names])
