"""A session's summary, computed from its two logs: the emulator's (ground truth, what crossed
the link) and the runtime's (its estimate and compute times).

All figures SI: distances in m, velocities in m/s, times in s (compute times in microseconds),
angles in degrees where the key says `_deg`. The base height deviation is measured from the
base height at the start (the nominal stance); the final speed is the mean horizontal CoM
velocity over the last 0.5 s. The real-time factor is simulated seconds per wall second of the
emulator's armed run (process start-up excluded).

`fall` is null when the robot survived the scenario's duration, else: `time` (s), `kind`
("torso_height" or "tilt": the emulator's fall detection; "disarm": the runtime disarmed itself as
unhealthy, `time` its hw_time; or how the run ended early, e.g. "interrupted") and `reason` (the
emulator's text, or "disarm: " and the runtime's reason). `survived` is `fall` is null;
`fall_time` is `fall`'s time.

Velocity tracking is measured in the heading frame: at each tick the true CoM velocity is rotated
by the base's yaw (x along the robot's heading), the yaw rate is the base yaw's derivative, and
each is averaged over one stride (`stride_window_s`: two steps, the centred moving mean, ticks
without a whole window left out) so the sway cancels. Over the commanded window (every tick whose
velocity command is not zero, from `SETTLE_S` after that command value started: the stand-to-walk
transition is not tracking, up to a fall), `velocity_tracking` gives for forward (m/s), lateral
(m/s) and yaw rate (rad/s) the mean commanded and measured values and the mean and RMS error
(measured minus commanded). `mean_forward_velocity` is that measured forward mean (it used to be
the net displacement along the starting heading over the window, which reads a turning walk as
nearly standing) and `commanded_forward_velocity` the commanded one.

`recovery`, for a scenario with pushes, has per push (from the emulator's push events): start and
duration (s), `touchdowns` from the push's start to the next push or the end, `steps_to_rest` the
touchdowns from the push's start until the robot is at rest (null if it never is), `settle_time_s`
from the push's end until the CoM's horizontal speed stays below `REST_SPEED` with both feet down
(null if it does not by the next push or the end), `standing_within_2s` whether that happens within
`STANDING_WITHIN_S` of the push's end, and at the last tick before the next push or the end the
stance: `final_stance_width_m` and `final_stagger_m`, the left sole's midpoint (mid heel-toe) from
the right one's across and along the heading (positive: left foot to the left, ahead).

On a terrain that is not flat, `terrain` compares the runtime's terrain estimates (one per
touchdown, from proprioception; `stepmpc.runtime.terrain`) with the scenario's terrain: the
estimated slope along the foot's heading against the true slope at the true contact point, in
degrees; and the largest amplitude crossed, the terrain's amplitude (`Terrain.amplitude_at`) at
the farthest x the CoM reached before the fall or the end.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np

from stepmpc.model import SIDES, RobotModel, yaw_of
from stepmpc.stats import median_p99

SETTLE_S = 2.0  # s after a walking command starts before its velocity tracking is measured
# At rest: slower than this with both feet down. Fixed here, not the gait's rest_speed (0.4 m/s, when
# walking may stop at a touchdown): a standing robot sways at a few cm/s, and a summary figure must
# not move when the controller is retuned.
REST_SPEED = 0.1  # m/s
STANDING_WITHIN_S = 2.0  # s after a push's end by which a recovery counts as standing
PUSH_EVENT = re.compile(r"push .* for ([0-9.eE+-]+) s")  # the emulator's push event text
FALL_KINDS = {"torso height": "torso_height", "torso tilt": "tilt"}  # emulator fall_reason prefix -> kind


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


def centred_mean(values: np.ndarray, n: int) -> np.ndarray:
    """Centred moving mean of `values` (along axis 0) over `n` samples (made odd), NaN where the
    window is not whole."""
    values = np.asarray(values, float)
    half = max(n, 1) // 2
    out = np.full(values.shape, np.nan)
    if values.shape[0] < 2 * half + 1:
        return out
    sums = np.cumsum(np.concatenate([np.zeros((1,) + values.shape[1:]), values]), axis=0)
    width = 2 * half + 1
    out[half: values.shape[0] - half] = (sums[width:] - sums[:-width]) / width
    return out


def to_heading(yaw, xy) -> tuple[np.ndarray, np.ndarray]:
    """World-frame horizontal vectors `xy` (..., 2) in the heading frame of `yaw` (rad, x along
    the heading): (along, across), m or m/s as `xy`."""
    c, s = np.cos(yaw), np.sin(yaw)
    x, y = np.asarray(xy, float)[..., 0], np.asarray(xy, float)[..., 1]
    return c * x + s * y, -s * x + c * y


def heading_velocity(time: np.ndarray, base_quat_xyzw: np.ndarray, com_velocity: np.ndarray,
                     window_s: float) -> np.ndarray:
    """(n, 3): forward and lateral CoM velocity (m/s) in the heading frame (x along the base's yaw)
    and the yaw rate (rad/s, the base yaw's derivative), each the centred mean over `window_s`
    (NaN where the window is not whole). World-frame inputs, one row per tick."""
    time = np.asarray(time, float)
    if time.size < 2:
        return np.full((time.size, 3), np.nan)
    yaw = np.unwrap(yaw_of(quat_to_matrix(base_quat_xyzw)))
    forward, lateral = to_heading(yaw, com_velocity)
    raw = np.stack([forward, lateral, np.gradient(yaw, time)], axis=1)
    return centred_mean(raw, int(round(window_s / np.median(np.diff(time)))))


def command_window(time: np.ndarray, commanded: np.ndarray, end_time: float | None = None) -> np.ndarray:
    """Mask of the ticks whose velocity command (n, 3: forward, lateral, yaw rate) is not zero, from
    `SETTLE_S` after that command value started, and before `end_time` (s, e.g. a fall)."""
    commanded = np.asarray(commanded, float)
    moving = np.any(np.abs(commanded) > 1e-9, axis=1)
    changed = np.concatenate([[True], np.any(commanded[1:] != commanded[:-1], axis=1)])
    started = time[np.maximum.accumulate(np.where(changed, np.arange(time.size), 0))]
    window = moving & (time >= started + SETTLE_S)
    return window if end_time is None else window & (time < end_time)


def velocity_tracking(measured: np.ndarray, commanded: np.ndarray, window: np.ndarray,
                      period: float) -> dict | None:
    """Mean commanded and measured values, mean and RMS error of (forward, lateral, yaw rate) over
    the ticks of `window` where `measured` is defined (see module docstring); None if none."""
    use = window & np.all(np.isfinite(measured), axis=1)
    if not use.any():
        return None
    error = measured[use] - commanded[use]
    out = {"window_s": float(use.sum() * period)}
    for i, name in enumerate(("forward", "lateral", "yaw_rate")):
        out[name] = {"commanded": float(np.mean(commanded[use, i])), "measured": float(np.mean(measured[use, i])),
                     "mean_error": float(np.mean(error[:, i])), "rms_error": float(np.sqrt(np.mean(error[:, i] ** 2)))}
    return out


def fall_of(outcome: dict, runtime_meta: dict | None, runtime_time: np.ndarray | None = None) -> dict | None:
    """The `fall` entry (see module docstring) from the emulator's outcome and the runtime log's
    meta; `runtime_time` (s), the runtime's answered packets, dates a disarm in a log older than
    `disarm_time`. None when the run reached its duration."""
    rmeta = runtime_meta or {}
    if rmeta.get("disarmed_unhealthy"):
        when = rmeta.get("disarm_time")
        if when is None and runtime_time is not None and len(runtime_time):
            when = float(runtime_time[-1])
        reason = f"disarm: {rmeta.get('disarm_reason') or 'unhealthy'}"
        if outcome.get("fallen"):
            reason += f"; then {outcome.get('fall_reason')} at {outcome.get('fall_time'):.3f} s"
        return {"time": when, "kind": "disarm", "reason": reason}
    if outcome.get("fallen"):
        text = str(outcome.get("fall_reason") or "")
        kind = next((k for prefix, k in FALL_KINDS.items() if text.startswith(prefix)), "other")
        return {"time": outcome.get("fall_time"), "kind": kind, "reason": text}
    if outcome.get("end") != "duration":
        end = str(outcome.get("end"))
        return {"time": outcome.get("time"), "kind": end.replace(" ", "_"), "reason": f"the run ended early: {end}"}
    return None


def push_events(events: dict[str, np.ndarray]) -> list[tuple[float, float]]:
    """(start, duration) in s of every push in an emulator log's event stream."""
    return [(float(t), float(match.group(1))) for t, text in zip(events.get("time", []), events.get("text", []))
            if (match := PUSH_EVENT.match(str(text)))]


def sole_midpoints_at(model, truth: dict[str, np.ndarray], tick: int) -> np.ndarray:
    """(2, 3): the left and right soles' midpoints (mid heel-toe) at a tick of the ground truth, m, world."""
    q = model.configuration(truth["joint_position"][tick], truth["base_position"][tick],
                            truth["base_quat_xyzw"][tick])
    points = model.contact_points_in_world(q)
    return np.array([0.5 * (points[f"{side}_heel"] + points[f"{side}_toe"]) for side in SIDES])


def recovery(truth: dict[str, np.ndarray], pushes: list[tuple[float, float]], robot) -> list[dict]:
    """Per push, the recovery figures of the module docstring, from the ground truth; `robot` the
    robot config (for the soles' kinematics)."""
    time = truth["hw_time"]
    if time.size == 0:
        return []
    model = RobotModel(robot)
    speed = np.linalg.norm(truth["com_velocity"][:, :2], axis=1)
    at_rest = (speed < REST_SPEED) & np.all(truth["contact"] > 0.5, axis=1)
    steps = touchdowns(time, truth["contact"])
    out = []
    for k, (start, duration) in enumerate(pushes):
        end = start + duration
        until = pushes[k + 1][0] if k + 1 < len(pushes) else np.inf
        span = np.flatnonzero((time >= start) & (time < until))
        if span.size == 0:
            continue
        after = span[time[span] >= end]
        # Rest from the first tick after which every tick of the span is at rest.
        unrest = after[~at_rest[after]]
        rest_tick = None
        if after.size and at_rest[after[-1]]:
            rest_tick = after[0] if unrest.size == 0 else unrest[-1] + 1
        last = span[-1]
        mid = sole_midpoints_at(model, truth, last)
        yaw = float(yaw_of(quat_to_matrix(truth["base_quat_xyzw"][last])))
        stagger, width = to_heading(yaw, mid[0, :2] - mid[1, :2])
        settle = None if rest_tick is None else float(time[rest_tick] - end)
        out.append({
            "start_s": start, "duration_s": duration,
            "touchdowns": sum(1 for tick, _ in steps if span[0] <= tick <= last),
            "steps_to_rest": None if rest_tick is None else sum(1 for tick, _ in steps if span[0] <= tick <= rest_tick),
            "settle_time_s": settle,
            "standing_within_2s": settle is not None and settle <= STANDING_WITHIN_S,
            "final_stance_width_m": float(width),
            "final_stagger_m": float(stagger),
        })
    return out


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


def stride_window_s(gait) -> float:
    """One stride, two steps of the gait config's stance duration, s: the velocity tracking's window."""
    return 2.0 * gait.stance_duration


def summarize(emulator_log, runtime_log: dict[str, Any] | None, controller: str, wall_time_s: float,
              config) -> dict:
    """The session summary (see module docstring) from an emulator `SessionLog` and the runtime's
    .npz contents (None if the runtime left no log); `config` the session's (robot and gait)."""
    meta = emulator_log.meta
    outcome = meta.get("outcome", {})
    truth = emulator_log["truth"]
    time = truth["hw_time"]
    rotation = quat_to_matrix(truth["base_quat_xyzw"])
    com = truth["com_position"]
    rmeta = json.loads(str(runtime_log["meta"])) if runtime_log is not None and "meta" in runtime_log else None
    fall = fall_of(outcome, rmeta, None if runtime_log is None else runtime_log.get("estimate/hw_time"))
    velocity_cmd = emulator_log.streams.get("velocity", {})
    commanded = np.stack([velocity_cmd.get(name, np.zeros_like(time)) for name in ("forward", "lateral", "yaw_rate")],
                         axis=1) if time.size else np.zeros((0, 3))
    measured = heading_velocity(time, truth["base_quat_xyzw"], truth["com_velocity"], stride_window_s(config.gait))
    period = float(np.median(np.diff(time))) if time.size > 1 else 0.0
    tracking = velocity_tracking(measured, commanded, command_window(time, commanded, fall and fall["time"]), period)
    status = emulator_log.streams.get("status", {})
    summary = {
        "scenario": meta["scenario"],
        "controller": controller,
        "seed": meta["seed"],
        "state_source": meta.get("state_source", "sensors"),
        "timing": meta.get("timing"),
        "survived": fall is None,
        "end": outcome.get("end"),
        "fall": fall,
        "fall_time": None if fall is None else fall["time"],
        "duration_s": float(time[-1]) if time.size else 0.0,
        "distance_m": float(np.linalg.norm(com[-1, :2] - com[0, :2])) if time.size else 0.0,
        "mean_forward_velocity": tracking["forward"]["measured"] if tracking else 0.0,
        "commanded_forward_velocity": tracking["forward"]["commanded"] if tracking else 0.0,
        "velocity_tracking": tracking,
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
        "refusals": dict(outcome.get("refusals", {})),  # every frame the emulator refused, by reason
        "qp_failures": 0,
        "qp_relaxed": 0,
        "lmpc_failures": 0,
        "estimation_error": {"position_m": None, "velocity_mps": None, "tilt_deg": None},
        "realtime_factor": float(time[-1] / wall_time_s) if time.size and wall_time_s > 0 else None,
    }
    if "faults" in outcome:  # what the injected faults did (stepmpc.sim.faults)
        summary["faults"] = outcome["faults"]
    if status and "drive_mode" in status:
        summary["final_drive_mode"] = int(status["drive_mode"][-1])
    pushes = push_events(emulator_log.streams.get("event", {}))
    if pushes:
        summary["recovery"] = recovery(truth, pushes, config.robot)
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
        "qp_relaxed": int(rmeta.get("qp_relaxed", 0)),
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
    out["unapplied_commands"] = int(rmeta.get("unapplied_commands", 0))  # the runtime's, see stepmpc.runtime.node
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
