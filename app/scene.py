"""What a viewer draws of a session, independent of the viewer: the robot's primitive shapes posed
by forward kinematics, the terrain as a triangle mesh, and per frame the feet, the planned and
taken footsteps, the capture point, the CoM path, the LMPC's planned CoM path and the push.

`session_mcap` turns it into Foxglove's SceneUpdate and FrameTransforms messages, `view` into
Rerun's archetypes: both viewers show the same scene. Units SI; world frame x forward, y left,
z up; quaternions xyzw (rotation of the child frame to the world).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from stepmpc.model import GRAVITY, SIDES, RobotModel

COM_TRAIL_S = 3.0  # s of the true CoM path drawn behind the robot
FORCE_SCALE = 5e-4  # m/N: a foot's ground force is drawn 0.1 m long per 200 N
PUSH_SCALE = 2e-3  # m/N: the push arrow, 0.2 m per 100 N, its head at the point pushed
FOOT_THICKNESS = 0.01  # m, a footstep marker's height
# What is drawn in which colour (RGBA, 0-255), in both viewers.
COLORS = {"truth": (190, 190, 200, 255), "estimate": (50, 115, 240, 90), "terrain": (140, 155, 128, 255),
          "contact": (25, 205, 50, 255), "swing": (150, 150, 150, 255), "force": (240, 150, 25, 255),
          "taken": (115, 90, 65, 220), "planned": (25, 215, 75, 240), "plan": (25, 205, 230, 200),
          "capture_point": (230, 25, 25, 255), "com": (255, 140, 0, 255), "push": (230, 25, 150, 255)}


@dataclass(frozen=True)
class Shape:
    """A link's primitive in the link frame: a box of full `size` (m), or a cylinder of `radius`
    and `length` (m) along its local z, centred at `position` (m) with orientation `quat_xyzw`."""

    link: str
    kind: str  # "box" or "cylinder"
    position: np.ndarray
    quat_xyzw: np.ndarray
    size: np.ndarray | None = None
    radius: float | None = None
    length: float | None = None


@dataclass(frozen=True)
class Pose:
    position: np.ndarray  # m, world
    quat_xyzw: np.ndarray  # frame -> world


def _quat_xyzw(rotation: np.ndarray) -> np.ndarray:
    return np.array(pin.Quaternion(np.asarray(rotation, float)).coeffs())  # coeffs() is xyzw


class RobotPoser:
    """The generated URDF's links: their primitive shapes, and their world poses for a Pinocchio q."""

    def __init__(self, model: RobotModel):
        self.model = model
        self.links = [link.name for link in model.robot.links]
        self._frames = [model.model.getFrameId(name) for name in self.links]
        self._soles = {side: model.feet[side].sole for side in SIDES}

    def shapes(self) -> list[Shape]:
        shapes = []
        for link in self.model.robot.links:
            c = link.collision
            rotation = pin.rpy.rpyToMatrix(*[float(a) for a in c.rpy])
            common = dict(link=link.name, position=np.array(c.xyz, float), quat_xyzw=_quat_xyzw(rotation))
            if c.type == "box":
                shapes.append(Shape(kind="box", size=np.array(c.size, float), **common))
            else:
                shapes.append(Shape(kind="cylinder", radius=float(c.radius), length=float(c.length), **common))
        return shapes

    def poses(self, q: np.ndarray) -> tuple[dict[str, Pose], dict[str, np.ndarray]]:
        """The world pose of every link, and the sole point {F} of each foot (m, world), at q."""
        model, data = self.model.model, self.model.data
        pin.framesForwardKinematics(model, data, np.asarray(q, float))
        poses = {name: Pose(data.oMf[frame].translation.copy(), _quat_xyzw(data.oMf[frame].rotation))
                 for name, frame in zip(self.links, self._frames)}
        soles = {side: data.oMf[frame].translation.copy() for side, frame in self._soles.items()}
        return poses, soles


def terrain_mesh(terrain) -> tuple[np.ndarray, np.ndarray]:
    """The scenario's terrain (`stepmpc.config.scenario.Terrain`) over x in [x_min, x_max],
    |y| <= half_width: vertices (n, 3) in m and triangles (m, 3) as vertex indices. Flat ground is
    two triangles; the slope and the wave field are sampled at the heightfield's own spacing, as the
    emulator builds them."""
    if terrain.type == "flat":
        x = np.array([terrain.x_min, terrain.x_max])
        y = np.array([-terrain.half_width, terrain.half_width])
    else:
        x = terrain.x_min + terrain.resolution * np.arange(int(round((terrain.x_max - terrain.x_min)
                                                                      / terrain.resolution)) + 1)
        y = -terrain.half_width + terrain.resolution * np.arange(int(round(2 * terrain.half_width
                                                                           / terrain.resolution)) + 1)
    gx, gy = np.meshgrid(x, y)  # [iy, ix]
    vertices = np.stack([gx.ravel(), gy.ravel(), np.asarray(terrain.height(gx.ravel(), gy.ravel()), float)], axis=1)
    nx = len(x)
    corner = (np.arange(len(y) - 1)[:, None] * nx + np.arange(nx - 1)[None, :]).ravel()
    triangles = np.concatenate([np.stack([corner, corner + 1, corner + nx + 1], axis=1),
                                np.stack([corner, corner + nx + 1, corner + nx], axis=1)])
    return vertices, triangles.astype(np.uint32)


@dataclass
class Footstep:
    side: str
    position: np.ndarray  # m, world: the sole point
    yaw: float  # rad from world x


@dataclass
class SceneFrame:
    """One frame of the scene at hardware time `time` (s)."""

    time: float
    truth_links: dict[str, Pose]
    truth_soles: dict[str, np.ndarray]
    contact: np.ndarray  # (2,) 1.0 where the left / right foot touches the ground (true)
    foot_force: np.ndarray  # (2, 3) N, world: the ground's force on each foot (true)
    capture_point: np.ndarray  # m, world, on the ground under it: c + c_dot / omega of the true CoM
    com_trail: np.ndarray  # (k, 3) m, the true CoM over the last COM_TRAIL_S
    push: tuple[np.ndarray, np.ndarray] | None  # (application point m, force N), world, while pushed
    estimate_links: dict[str, Pose] | None = None
    planned_step: Footstep | None = None  # the swing foot's step target (the runtime's)
    plan_steps: np.ndarray | None = None  # (2, 3) m: the LMPC plan's next two steps
    plan_com: np.ndarray | None = None  # (N + 1, 3) m: the LMPC plan's CoM path
    taken_steps: list[Footstep] = field(default_factory=list)  # touchdowns so far (true)


class SceneTracker:
    """Builds SceneFrames from the ground truth (and, where there is one, the runtime's estimate and
    plan), keeping what a frame shows of the past: the CoM trail and the taken footsteps."""

    def __init__(self, model: RobotModel, terrain):
        self.poser = RobotPoser(model)
        self.model = model
        self.terrain = terrain
        self._trail: list[tuple[float, np.ndarray]] = []
        self._contact = np.zeros(2)
        self.taken: list[Footstep] = []

    def frame(self, truth, estimate: dict | None = None, plan: dict | None = None) -> SceneFrame:
        """`truth`: a GroundTruth (or anything with its fields); `estimate`: the runtime's estimate
        row (q (25), step_target (3), stance_side), `plan`: the latest LMPC plan (steps (2, 3) and,
        where known, com (N + 1, 3)); both optional."""
        q = self.model.configuration(truth.joint_position, truth.base_position, truth.base_quat_xyzw)
        links, soles = self.poser.poses(q)
        contact = np.asarray(truth.contact, float)
        for i, side in enumerate(SIDES):  # a touchdown: the foot is on the ground and was not
            if contact[i] > 0.5 >= self._contact[i]:
                self.taken.append(Footstep(side, soles[side].copy(), _yaw(links[f"{side}_foot"].quat_xyzw)))
        self._contact = contact
        com = np.asarray(truth.com_position, float)
        self._trail.append((float(truth.hw_time), com.copy()))
        while self._trail and self._trail[0][0] < truth.hw_time - COM_TRAIL_S:
            self._trail.pop(0)
        ground = float(self.terrain.height(com[0], com[1]))
        omega = math.sqrt(GRAVITY / max(com[2] - ground, 1e-3))
        cp_xy = com[:2] + np.asarray(truth.com_velocity, float)[:2] / omega
        capture_point = np.array([cp_xy[0], cp_xy[1], float(self.terrain.height(cp_xy[0], cp_xy[1]))])
        force = np.asarray(truth.push_force, float)
        push = (np.asarray(truth.push_point, float), force) if np.linalg.norm(force) > 0 else None
        frame = SceneFrame(time=float(truth.hw_time), truth_links=links, truth_soles=soles, contact=contact,
                           foot_force=np.asarray(truth.foot_wrench, float)[:, :3], capture_point=capture_point,
                           com_trail=np.array([c for _, c in self._trail]), push=push, taken_steps=list(self.taken))
        if estimate is not None:
            frame.estimate_links, _ = self.poser.poses(estimate["q"])
            target, side = np.asarray(estimate["step_target"], float), int(estimate["stance_side"])
            if side >= 0 and np.all(np.isfinite(target)):
                swing = SIDES[1 - side]
                frame.planned_step = Footstep(swing, target, _yaw(links[f"{swing}_foot"].quat_xyzw))
        if plan is not None:
            frame.plan_com = np.asarray(plan["com"], float) if "com" in plan else None
            frame.plan_steps = np.asarray(plan["steps"], float)
        return frame


def _yaw(quat_xyzw: np.ndarray) -> float:
    x, y, z, w = quat_xyzw
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class SessionScene:
    """The scene of a logged session: its static parts (the robot's shapes, the terrain mesh) and
    its frames at the telemetry rate (`frames`), from the emulator's log (`meta`: its meta) and,
    with `with_estimate`, the runtime's estimate and plans."""

    def __init__(self, meta: dict, config, with_estimate: bool):
        from stepmpc.config.scenario import Terrain

        self.config = config
        self.terrain = Terrain(**meta["terrain"])
        self.tracker = SceneTracker(RobotModel(config.robot), self.terrain)
        self.shapes = self.tracker.poser.shapes()
        self.terrain_mesh = terrain_mesh(self.terrain)
        self.with_estimate = with_estimate
        self.every = max(1, int(round(float(meta["tick_rate"]) / config.hardware.telemetry_rate)))

    def frames(self, emulator_log, runtime_log: dict | None):
        """SceneFrames of every telemetry tick of the ground truth (`emulator_log["truth"]`)."""
        from stepmpc.messages import GroundTruth

        estimates, plans = _runtime_rows(runtime_log) if self.with_estimate else ({}, None)
        truth = emulator_log["truth"]
        names = [f.name for f in dataclasses.fields(GroundTruth)]
        plan_index = -1
        for i in range(len(truth["seq"])):
            if int(truth["seq"][i]) % self.every:
                continue
            msg = GroundTruth(**{name: truth[name][i] for name in names})
            while plans is not None and plan_index + 1 < len(plans["time"]) and plans["time"][plan_index + 1] <= msg.hw_time:
                plan_index += 1
            plan = None if plans is None or plan_index < 0 else {
                "com": plans["com"][plan_index], "steps": np.stack([plans["step1"][plan_index], plans["step2"][plan_index]])}
            yield self.tracker.frame(msg, estimates.get(int(msg.seq)), plan)


def _runtime_rows(runtime_log) -> tuple[dict[int, dict], dict[str, np.ndarray] | None]:
    """The runtime's estimate rows by packet seq, and its plans (None: no LMPC plan)."""
    estimate = {name.split("/", 1)[1]: runtime_log[name] for name in runtime_log if name.startswith("estimate/")}
    plans = {name.split("/", 1)[1]: runtime_log[name] for name in runtime_log if name.startswith("plan/")}
    rows = {int(seq): {"q": estimate["q"][i], "step_target": estimate["step_target"][i],
                       "stance_side": estimate["stance_side"][i]} for i, seq in enumerate(estimate["seq"])}
    return rows, (plans if len(plans.get("time", [])) else None)
