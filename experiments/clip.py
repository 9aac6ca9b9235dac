"""A short GIF of a session, rendered headless from its ground truth (in the spirit of Ding et al.
2022, Fig. 1 and the video).

The session's ground truth (session.mcap: truth/base_position, base_quat_xyzw, joint_position) is
replayed into a PyBullet DIRECT client holding the same URDF and the scenario's terrain, and
rendered with PyBullet's software renderer (TinyRenderer: no display, no GPU). Markers, visual
only (no collision, no mass): a green ball at the planned step of the swing foot (the runtime's
estimate/step_target), a red ball at each touchdown's sole, appearing when the foot lands, and an
orange rod along the push force while it acts. The camera follows the base from the front-left.
Frames are written as a GIF with Pillow at a modest size and frame rate, so a few seconds of
motion render in a few seconds and stay well under 2 MB.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

HIDDEN = (0.0, 0.0, -10.0)  # m: where a marker waits below the ground until it is shown
# Camera: orbit about the base's x-y position (PyBullet convention: yaw 0 looks along +y, so x
# runs left to right on screen; 25 degrees turns the view toward the robot's front).
CAMERA_YAW_DEG, CAMERA_PITCH_DEG, CAMERA_DISTANCE_M, CAMERA_HEIGHT_M = 25.0, -15.0, 2.6, 0.45
LINK_COLOURS = {"torso": (0.25, 0.35, 0.65), "foot": (0.15, 0.15, 0.15), "hand": (0.15, 0.15, 0.15),
                "shoulder": (0.55, 0.55, 0.6), "arm": (0.55, 0.55, 0.6), "forearm": (0.55, 0.55, 0.6)}


def _marker(pybullet, client: int, radius: float, rgba, half_length: float | None = None) -> int:
    """A visual-only ball (or rod of `half_length` m along its z axis), returns its body id."""
    if half_length is None:
        shape = pybullet.createVisualShape(pybullet.GEOM_SPHERE, radius=radius, rgbaColor=rgba, physicsClientId=client)
    else:
        shape = pybullet.createVisualShape(pybullet.GEOM_CYLINDER, radius=radius, length=2 * half_length,
                                           rgbaColor=rgba, physicsClientId=client)
    return pybullet.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=-1, baseVisualShapeIndex=shape,
                                    basePosition=HIDDEN, physicsClientId=client)


def _paint(pybullet, body, client: int) -> None:
    """Colour the robot's links by part, so that torso, limbs and feet read apart."""
    for name, index in body.link_index.items():
        colour = next((c for part, c in LINK_COLOURS.items() if name.endswith(part) or part in name),
                      (0.4, 0.4, 0.43))
        pybullet.changeVisualShape(body.id, index, rgbaColor=[*colour, 1.0], physicsClientId=client)


def _rod_pose(point: np.ndarray, force: np.ndarray, half_length: float) -> tuple[list, list]:
    """Pose of a rod ending at `point` (m, world) pointing along `force` (it pushes there)."""
    direction = force / np.linalg.norm(force)
    centre = point - half_length * direction
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, direction)
    angle = math.acos(float(np.clip(z @ direction, -1.0, 1.0)))
    if np.linalg.norm(axis) < 1e-9:
        return centre.tolist(), [0.0, 0.0, 0.0, 1.0]
    axis = axis / np.linalg.norm(axis) * math.sin(angle / 2)
    return centre.tolist(), [*axis.tolist(), math.cos(angle / 2)]


def _frame_ticks(time_s: np.ndarray, fps: float) -> np.ndarray:
    """Indices of the ground-truth rows nearest to each frame time (every 1 / fps s)."""
    frames = np.arange(time_s[0], time_s[-1] + 1e-9, 1.0 / fps)
    return np.clip(np.searchsorted(time_s, frames), 0, time_s.size - 1)


def render_clip(session_dir: Path, config, out_path: Path | None = None, terrain=None, fps: float = 12.0,
                size: tuple[int, int] = (320, 240), title: str | None = None) -> dict:
    """Render `session_dir`'s motion to a GIF (default `<session_dir>/clip.gif`). `terrain` is the
    scenario's `Terrain` (None: flat ground). Returns path, frames, bytes and render time (s)."""
    import pybullet
    from PIL import Image, ImageDraw

    from stepmpc.app.plots import footsteps
    from stepmpc.sim.body import PybulletBody
    from stepmpc.app.session_mcap import read_session
    from stepmpc.sim.terrain import load_terrain

    from .metrics import sole_midpoints

    session_dir = Path(session_dir)
    out_path = Path(out_path or session_dir / "clip.gif")
    start = time.perf_counter()
    session = read_session(session_dir)
    truth = session.emulator["truth"]
    hw_time = truth["hw_time"]
    planned_time = planned = None
    if session.runtime is not None and "estimate/step_target" in session.runtime:
        planned_time, planned = session.runtime["estimate/hw_time"], session.runtime["estimate/step_target"]
    steps = footsteps(truth, config)
    soles = sole_midpoints(steps)
    client = pybullet.connect(pybullet.DIRECT)
    try:
        if terrain is None:
            from stepmpc.config.scenario import Terrain

            terrain = Terrain(type="flat")
        ground = load_terrain(terrain, client, 1.0, 0.0)
        pybullet.changeVisualShape(ground, -1, rgbaColor=[0.82, 0.84, 0.86, 1.0], physicsClientId=client)
        body = PybulletBody(config.robot, client)
        _paint(pybullet, body, client)
        target_marker = _marker(pybullet, client, 0.03, [0.1, 0.75, 0.2, 1.0])
        step_markers = [_marker(pybullet, client, 0.025, [0.85, 0.1, 0.1, 1.0]) for _ in steps]
        rod_half = 0.15
        push_marker = _marker(pybullet, client, 0.012, [1.0, 0.55, 0.0, 1.0], half_length=rod_half)
        width, height = size
        projection = pybullet.computeProjectionMatrixFOV(50.0, width / height, 0.05, 20.0)
        frames = []
        shown = 0
        for tick in _frame_ticks(hw_time, fps):
            t = hw_time[tick]
            body.set_state(truth["base_position"][tick], truth["base_quat_xyzw"][tick], truth["joint_position"][tick])
            while shown < len(steps) and steps[shown]["time"] <= t:
                pybullet.resetBasePositionAndOrientation(step_markers[shown], soles[shown].tolist(), [0, 0, 0, 1],
                                                         physicsClientId=client)
                shown += 1
            where = HIDDEN
            if planned is not None:
                row = min(int(np.searchsorted(planned_time, t)), planned_time.size - 1)
                if np.all(np.isfinite(planned[row])):
                    where = planned[row].tolist()
            pybullet.resetBasePositionAndOrientation(target_marker, where, [0, 0, 0, 1], physicsClientId=client)
            force = truth["push_force"][tick]
            pose = (list(HIDDEN), [0, 0, 0, 1]) if not force.any() else _rod_pose(truth["push_point"][tick], force, rod_half)
            pybullet.resetBasePositionAndOrientation(push_marker, *pose, physicsClientId=client)
            base = truth["base_position"][tick]
            view = pybullet.computeViewMatrixFromYawPitchRoll(
                [base[0], base[1], CAMERA_HEIGHT_M], CAMERA_DISTANCE_M, CAMERA_YAW_DEG, CAMERA_PITCH_DEG, 0.0, 2)
            _, _, rgba, _, _ = pybullet.getCameraImage(width, height, view, projection,
                                                       renderer=pybullet.ER_TINY_RENDERER, shadow=0,
                                                       physicsClientId=client)
            image = Image.fromarray(np.reshape(np.asarray(rgba, dtype=np.uint8), (height, width, 4))[:, :, :3])
            ImageDraw.Draw(image).text((6, 4), f"{title + '   ' if title else ''}t = {t:4.2f} s", fill=(0, 0, 0))
            frames.append(image.quantize(colors=64, method=Image.Quantize.MEDIANCUT))
    finally:
        pybullet.disconnect(client)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    frames[0].save(out_path, save_all=True, append_images=frames[1:], duration=int(round(1000 / fps)), loop=0,
                   optimize=True)
    return {"path": str(out_path), "frames": len(frames), "bytes": out_path.stat().st_size,
            "render_s": time.perf_counter() - start, "seconds_of_motion": float(hw_time[-1] - hw_time[0])}
