"""A `scene.SceneFrame` as Foxglove messages (foxglove-sdk's schemas, protobuf-encoded): the
FrameTransforms of every link (ground truth and estimate apart) and the SceneUpdates that the
3D panel draws. Frames: "world", "truth/<link>", "estimate/<link>". Units SI."""

from __future__ import annotations

import math

import numpy as np

from .scene import COLORS, FOOT_THICKNESS, FORCE_SCALE, PUSH_SCALE, Footstep, SceneFrame, Shape

TOPICS = {"/truth/tf": "FrameTransforms", "/estimate/tf": "FrameTransforms", "/scene/robot": "SceneUpdate",
          "/scene/terrain": "SceneUpdate", "/scene/feet": "SceneUpdate", "/scene/footsteps": "SceneUpdate",
          "/scene/capture_point": "SceneUpdate", "/scene/com_path": "SceneUpdate", "/scene/push": "SceneUpdate"}
WORLD = "world"
LIFETIME_S = 0.1  # s: a per-frame entity is gone unless the next frame (20 ms later) replaces it

def _m():
    import foxglove.messages as messages

    return messages


def schema(kind: str) -> tuple[str, str, bytes]:
    """(name, encoding, data) of a Foxglove schema, as MCAP registers it."""
    found = getattr(_m(), kind).get_schema()
    return found.name, found.encoding, bytes(found.data)


def _stamp(ns: int):
    return _m().Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def _color(name: str):
    r, g, b, a = (c / 255.0 for c in COLORS[name])
    return _m().Color(r=r, g=g, b=b, a=a)


def _pose(position, quat_xyzw=(0.0, 0.0, 0.0, 1.0)):
    m = _m()
    x, y, z, w = (float(v) for v in quat_xyzw)
    p = [float(v) for v in position]
    return m.Pose(position=m.Vector3(x=p[0], y=p[1], z=p[2]), orientation=m.Quaternion(x=x, y=y, z=z, w=w))


def _yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))


def _arrow_quat(direction: np.ndarray) -> tuple[float, float, float, float]:
    """The rotation taking +x onto `direction` (an arrow's orientation)."""
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    axis = np.cross([1.0, 0.0, 0.0], d)
    s, c = np.linalg.norm(axis), d[0]
    if s < 1e-9:
        return (0.0, 0.0, 0.0, 1.0) if c > 0 else (0.0, 0.0, 1.0, 0.0)
    half = 0.5 * math.atan2(s, c)
    axis = axis / s * math.sin(half)
    return (axis[0], axis[1], axis[2], math.cos(half))


def _arrow(tail: np.ndarray, vector: np.ndarray, color: str, diameter: float):
    length = float(np.linalg.norm(vector))
    head = min(0.3 * length, 0.05)
    return _m().ArrowPrimitive(pose=_pose(tail, _arrow_quat(vector)), shaft_length=length - head,
                               shaft_diameter=diameter, head_length=head, head_diameter=2.5 * diameter,
                               color=_color(color))


def _entity(entity_id: str, ns: int, frame_id: str = WORLD, lifetime: bool = True, **primitives):
    m = _m()
    life = m.Duration(sec=0, nsec=int(LIFETIME_S * 1e9)) if lifetime else m.Duration(sec=0, nsec=0)
    return m.SceneEntity(timestamp=_stamp(ns), frame_id=frame_id, id=entity_id, lifetime=life,
                         frame_locked=frame_id != WORLD, **primitives)


def _update(entities) -> bytes:
    return _m().SceneUpdate(entities=list(entities)).encode()


def robot(shapes: list[Shape], ns: int, with_estimate: bool) -> bytes:
    """The URDF's primitives, each locked to its link's frame: the ground truth's robot and,
    translucent, the estimate's."""
    m = _m()
    entities = []
    for source in ("truth", "estimate") if with_estimate else ("truth",):
        for i, shape in enumerate(shapes):
            pose = _pose(shape.position, shape.quat_xyzw)
            if shape.kind == "box":
                size = m.Vector3(x=float(shape.size[0]), y=float(shape.size[1]), z=float(shape.size[2]))
                primitive = {"cubes": [m.CubePrimitive(pose=pose, size=size, color=_color(source))]}
            else:
                d = 2.0 * shape.radius
                size = m.Vector3(x=d, y=d, z=float(shape.length))
                primitive = {"cylinders": [m.CylinderPrimitive(pose=pose, size=size, bottom_scale=1.0, top_scale=1.0,
                                                               color=_color(source))]}
            entities.append(_entity(f"{source}/{shape.link}/{i}", ns, f"{source}/{shape.link}", lifetime=False,
                                    **primitive))
    return _update(entities)


def terrain(vertices: np.ndarray, triangles: np.ndarray, ns: int) -> bytes:
    m = _m()
    points = [m.Point3(x=float(x), y=float(y), z=float(z)) for x, y, z in vertices]
    mesh = m.TriangleListPrimitive(pose=_pose((0.0, 0.0, 0.0)), points=points, color=_color("terrain"),
                                   indices=[int(i) for i in triangles.ravel()])
    return _update([_entity("terrain", ns, lifetime=False, triangles=[mesh])])


def _transforms(links: dict, prefix: str, ns: int) -> bytes:
    m = _m()
    transforms = []
    for name, pose in links.items():
        x, y, z, w = (float(v) for v in pose.quat_xyzw)
        p = [float(v) for v in pose.position]
        transforms.append(m.FrameTransform(timestamp=_stamp(ns), parent_frame_id=WORLD, child_frame_id=f"{prefix}/{name}",
                                           translation=m.Vector3(x=p[0], y=p[1], z=p[2]),
                                           rotation=m.Quaternion(x=x, y=y, z=z, w=w)))
    return m.FrameTransforms(transforms=transforms).encode()


def _footstep(step: Footstep, foot, color: str):
    m = _m()
    centre = np.asarray(step.position, float) + np.array([0.0, 0.0, 0.5 * FOOT_THICKNESS])
    # The sole point is mid heel-toe of the line foot: the marker spans heel to toe.
    size = m.Vector3(x=float(foot.heel_length + foot.toe_length), y=float(foot.width), z=FOOT_THICKNESS)
    return m.CubePrimitive(pose=_pose(centre, _yaw_quat(step.yaw)), size=size, color=_color(color))


def frame_messages(frame: SceneFrame, ns: int, foot) -> dict[str, bytes]:
    """The per-frame messages by topic; `foot` the robot config's line foot (marker size)."""
    m = _m()
    out = {"/truth/tf": _transforms(frame.truth_links, "truth", ns)}
    if frame.estimate_links is not None:
        out["/estimate/tf"] = _transforms(frame.estimate_links, "estimate", ns)
    spheres, arrows = [], []
    for i, (side, sole) in enumerate(frame.truth_soles.items()):
        on = frame.contact[i] > 0.5
        spheres.append(m.SpherePrimitive(pose=_pose(sole), size=m.Vector3(x=0.04, y=0.04, z=0.04),
                                         color=_color("contact" if on else "swing")))
        if on and np.linalg.norm(frame.foot_force[i]) > 1.0:
            arrows.append(_arrow(sole, frame.foot_force[i] * FORCE_SCALE, "force", 0.01))
    out["/scene/feet"] = _update([_entity("feet", ns, spheres=spheres, arrows=arrows)])
    cubes = [_footstep(step, foot, "taken") for step in frame.taken_steps]
    if frame.planned_step is not None:
        cubes.append(_footstep(frame.planned_step, foot, "planned"))
    spheres = []
    if frame.plan_steps is not None:
        spheres = [m.SpherePrimitive(pose=_pose(step), size=m.Vector3(x=0.05, y=0.05, z=0.05), color=_color("plan"))
                   for step in frame.plan_steps]
    out["/scene/footsteps"] = _update([_entity("footsteps", ns, cubes=cubes, spheres=spheres)])
    out["/scene/capture_point"] = _update([_entity("capture_point", ns, spheres=[m.SpherePrimitive(
        pose=_pose(frame.capture_point), size=m.Vector3(x=0.05, y=0.05, z=0.05), color=_color("capture_point"))])])
    lines = [m.LinePrimitive(type=m.LinePrimitiveLineType.LineStrip, pose=_pose((0.0, 0.0, 0.0)), thickness=0.01,
                             scale_invariant=False, color=_color("com"),
                             points=[m.Point3(x=float(x), y=float(y), z=float(z)) for x, y, z in frame.com_trail])]
    if frame.plan_com is not None:
        lines.append(m.LinePrimitive(type=m.LinePrimitiveLineType.LineStrip, pose=_pose((0.0, 0.0, 0.0)),
                                     thickness=0.01, scale_invariant=False, color=_color("plan"),
                                     points=[m.Point3(x=float(x), y=float(y), z=float(z)) for x, y, z in frame.plan_com]))
    out["/scene/com_path"] = _update([_entity("com_path", ns, lines=lines)])
    arrows = []
    if frame.push is not None:
        point, force = frame.push
        arrows.append(_arrow(point - force * PUSH_SCALE, force * PUSH_SCALE, "push", 0.02))  # pointing at the body
    out["/scene/push"] = _update([_entity("push", ns, arrows=arrows)])
    return out
