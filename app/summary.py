"""A session's summary, computed from its two logs: the emulator's (ground truth, what crossed
the link) and the runtime's (its estimate and compute times).

All figures SI: distances in m, velocities in m/s, times in s (compute times in microseconds),
angles in degrees where the key says `_deg`. The base height deviation is measured from the
base height at the start (the nominal stance); the final speed is the mean horizontal CoM
velocity over the last 0.5 s. The real-time factor is simulated seconds per wall second of the
emulator's armed run (process start-up excluded). The forward velocity is measured in the heading
frame of the robot at the start of the window, over the window where the scenario commands a
non-zero forward velocity, from `SETTLE_S` after the command starts (the stand-to-walk
transition is not tracking).

On a terrain that is not flat, `terrain` compares the runtime's terrain estimates (one per
touchdown, from proprioception; `stepmpc.runtime.terrain`) with the scenario's terrain: the
estimated slope along the foot's heading against the true slope at the true contact point, in
degrees; and the largest amplitude crossed, the terrain's amplitude (`Terrain.amplitude_at`) at
the farthest x the CoM reached before the fall or the end.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from stepmpc.model import yaw_of
from stepmpc.stats import median_p99

SETTLE_S = 2.0  # s after a walking command starts before its velocity tracking is measured


def quat_to_matrix(quat_xyzw: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of quaternions (..., 4) in x, y, z, w order."""
    x, y, z, w = np.moveaxis(np.asarray(quat_xyzw, dtype=float), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def tilt_deg(rotation: np.ndarray) -> np.ndarray:
    """Angle of the base z axis from the vertical, degrees, for rotations (..., 3, 3)."""
    return np.degrees(np.arccos(np.clip(rotation[..., 2, 2], -1.0, 1.0)))


def pitch_deg(rotation: np.ndarray) -> np.ndarray:
    """Torso pitch (roll-pitch-yaw convention), degrees, positive nose down."""
    return np.degrees(np.arcsin(np.clip(-rotation[..., 2, 0], -1.0, 1.0)))


def swings(time: np.ndarray, contact: np.ndarray, min_swing_s: float = 0.05) -> list[tuple[int, int, float]]:
    """(tick index, side 0 left / 1 right, swing time s) of every touchdown: a rising edge of a
    foot's contact flag after at least `min_swing_s` seconds in the air (a flicker, or the first
    settling on the ground, is no step); the swing time runs from the foot's lift-off."""
    flags = np.asarray(contact) > 0.5
    events = []
    for side in range(flags.shape[1]):
        lift_off = None
        for tick, touching in enumerate(flags[:, side]):
            if touching:
                if lift_off is not None and time[tick] - lift_off >= min_swing_s:
                    events.append((tick, side, float(time[tick] - lift_off)))
                lift_off = None
            elif lift_off is None and tick > 0:
                lift_off = time[tick]
    return sorted(events)


def touchdowns(time: np.ndarray, contact: np.ndarray, min_swing_s: float = 0.05) -> list[tuple[int, int]]:
    """(tick index, side) of every touchdown (see `swings`)."""
    return [(tick, side) for tick, side, _ in swings(time, contact, min_swing_s)]


def forward_window(time: np.ndarray, commanded_forward: np.ndarray) -> np.ndarray:
    """Mask of the ticks over which forward-velocity tracking is measured (may be empty)."""
    walking = np.abs(commanded_forward) > 1e-9
    if not walking.any():
        return np.zeros_like(walking)
    start = time[np.argmax(walking)] + SETTLE_S
    return walking & (time >= start)


def terrain_slope_errors(terrain, estimates: dict[str, np.ndarray], est_time: np.ndarray, est_com: np.ndarray,
                         truth_time: np.ndarray, truth_com: np.ndarray) -> np.ndarray:
    """Estimated minus true terrain slope at each terrain estimate, rad. `estimates` holds the
    runtime log's terrain/time, sole, heading and slope (`stepmpc.runtime.node.terrain_arrays`,
    keys without the prefix); the true contact point is the estimated sole moved by the CoM
    estimate's error at that time (leg odometry drifts, the leg's kinematics barely err), from the
    estimated (est_time s, est_com m) and true (truth_time, truth_com) CoM tracks, world frame."""
    times = np.asarray(estimates["time"], float)
    if times.size == 0:
        return np.zeros(0)
    est_rows = np.clip(np.searchsorted(est_time, times), 0, len(est_time) - 1)
    truth_rows = np.clip(np.searchsorted(truth_time, times), 0, len(truth_time) - 1)
    contact = estimates["sole"][:, :2] + truth_com[truth_rows, :2] - est_com[est_rows, :2]
    truth = terrain.slope_along(contact[:, 0], contact[:, 1], estimates["heading"])
    return np.asarray(estimates["slope"], float) - truth


def _terrain_figures(runtime_log: dict[str, Any], truth: dict[str, np.ndarray], terrain) -> dict:
    estimates = {key.split("/", 1)[1]: np.asarray(runtime_log[key]) for key in runtime_log
                 if key.startswith("terrain/")}
    errors = np.degrees(terrain_slope_errors(terrain, estimates, np.asarray(runtime_log["estimate/hw_time"]),
                                             np.asarray(runtime_log["estimate/com_position"]), truth["hw_time"],
                                             truth["com_position"])) if estimates else np.zeros(0)
    return {"largest_amplitude_crossed_m": float(terrain.amplitude_at(np.max(truth["com_position"][:, 0]))),
            "slope_error_deg": {"rms": float(np.sqrt(np.mean(errors ** 2))) if errors.size else None,
                                "max": float(np.max(np.abs(errors))) if errors.size else None},
            "touchdowns": int(errors.size)}


def _final_speed(time: np.ndarray, com_velocity: np.ndarray, window_s: float = 0.5) -> float:
    """Mean horizontal CoM speed over the last `window_s` seconds, m/s (0 for an empty run)."""
    if time.size == 0:
        return 0.0
    last = time >= time[-1] - window_s
    return float(np.linalg.norm(np.mean(com_velocity[last, :2], axis=0)))


def summarize(emulator_log, runtime_log: dict[str, Any] | None, controller: str, wall_time_s: float) -> dict:
    """The session summary (see module docstring) from an emulator `SessionLog` and the runtime's
    .npz contents (None if the runtime left no log)."""
    meta = emulator_log.meta
    outcome = meta.get("outcome", {})
    truth = emulator_log["truth"]
    time = truth["hw_time"]
    rotation = quat_to_matrix(truth["base_quat_xyzw"])
    com = truth["com_position"]
    velocity_cmd = emulator_log.streams.get("velocity", {})
    commanded = velocity_cmd.get("forward", np.zeros_like(time))
    window = forward_window(time, commanded)
    if window.sum() > 1:
        idx = np.flatnonzero(window)
        heading = yaw_of(rotation[idx[0]])
        direction = np.array([np.cos(heading), np.sin(heading)])
        span = time[idx[-1]] - time[idx[0]]
        mean_forward = float(direction @ (com[idx[-1], :2] - com[idx[0], :2]) / span)
        commanded_forward = float(np.mean(commanded[idx]))
    else:
        mean_forward = commanded_forward = 0.0
    fallen = bool(outcome.get("fallen", False))
    status = emulator_log.streams.get("status", {})
    summary = {
        "scenario": meta["scenario"],
        "controller": controller,
        "seed": meta["seed"],
        "state_source": meta.get("state_source", "sensors"),
        "timing": meta.get("timing"),
        "survived": not fallen and outcome.get("end") == "duration",
        "end": outcome.get("end"),
        "fall_time": outcome.get("fall_time"),
        "duration_s": float(time[-1]) if time.size else 0.0,
        "distance_m": float(np.linalg.norm(com[-1, :2] - com[0, :2])) if time.size else 0.0,
        "mean_forward_velocity": mean_forward,
        "commanded_forward_velocity": commanded_forward,
        "max_tilt_deg": float(np.max(tilt_deg(rotation))) if time.size else 0.0,
        "max_base_height_deviation_m": float(np.max(np.abs(truth["base_position"][:, 2]
                                                         - truth["base_position"][0, 2]))) if time.size else 0.0,
        "final_speed_mps": _final_speed(time, truth["com_velocity"]),
        "steps": len(touchdowns(time, truth["contact"])),
        "lmpc_solve_us": median_p99([]),
        "tsc_us": median_p99([]),
        "runtime_tick_us": median_p99([]),
        "deadline_misses": int(outcome.get("deadline_misses", 0)),
        "watchdog_trips": int(outcome.get("watchdog_trips", 0)),
        "rejected_packets": int(outcome.get("rejected_messages", 0)),
        "qp_failures": 0,
        "lmpc_failures": 0,
        "estimation_error": {"position_m": None, "velocity_mps": None, "tilt_deg": None},
        "realtime_factor": float(time[-1] / wall_time_s) if time.size and wall_time_s > 0 else None,
    }
    if status and "drive_mode" in status:
        summary["final_drive_mode"] = int(status["drive_mode"][-1])
    if runtime_log is not None:
        summary.update(_runtime_figures(runtime_log, truth, rotation))
    terrain = scenario_terrain(meta)
    if terrain is not None and terrain.type != "flat" and time.size:
        summary["terrain"] = _terrain_figures(runtime_log or {}, truth, terrain)
    return summary


def scenario_terrain(meta: dict):
    """The scenario's `Terrain` recorded in an emulator log's meta (None for a log without it)."""
    from stepmpc.config.scenario import Terrain

    return Terrain(**meta["terrain"]) if "terrain" in meta else None


def _runtime_figures(runtime_log: dict[str, Any], truth: dict[str, np.ndarray], rotation: np.ndarray) -> dict:
    rmeta = json.loads(str(runtime_log["meta"]))
    out = {
        "lmpc_solve_us": median_p99(runtime_log.get("timing/lmpc_solve_us", [])),
        "tsc_us": median_p99(runtime_log.get("timing/tsc_us", [])),
        "runtime_tick_us": median_p99(runtime_log.get("timing/tick_us", [])),
        "qp_failures": int(rmeta.get("qp_failures", 0)),
        "lmpc_failures": int(rmeta.get("lmpc_failures", 0)),
        "skipped_packets": int(rmeta.get("skipped_packets", 0)),
        "runtime_disarmed_unhealthy": bool(rmeta.get("disarmed_unhealthy", False)),
    }
    if "estimate/seq" not in runtime_log:
        return out
    # The estimate answering packet n is compared with the ground truth of tick n.
    seq = np.asarray(runtime_log["estimate/seq"])
    row_of_seq = {int(s): i for i, s in enumerate(truth["seq"])}
    pairs = [(i, row_of_seq[int(s)]) for i, s in enumerate(seq) if int(s) in row_of_seq]
    if not pairs:
        return out
    est_rows, truth_rows = map(np.array, zip(*pairs))
    position = runtime_log["estimate/com_position"][est_rows] - truth["com_position"][truth_rows]
    velocity = runtime_log["estimate/com_velocity"][est_rows] - truth["com_velocity"][truth_rows]
    relative = np.einsum("nji,njk->nik", runtime_log["estimate/rotation"][est_rows], rotation[truth_rows])
    angle = np.degrees(np.arccos(np.clip((np.trace(relative, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)))
    # Position is compared up to the estimator's world origin: its error is what drifts from the start.
    position = position - position[0]
    out["rejected_packets_runtime"] = int(rmeta.get("rejected_packets", 0))
    out["estimation_error"] = {
        "position_m": float(np.sqrt(np.mean(np.sum(position ** 2, axis=1)))),
        "velocity_mps": float(np.sqrt(np.mean(np.sum(velocity ** 2, axis=1)))),
        "tilt_deg": float(np.sqrt(np.mean(angle ** 2))),
    }
    return out


def write_summary(summary: dict, path: Path) -> Path:
    path = Path(path)
    path.write_text(json.dumps(summary, indent=2) + "\n")
    return path
