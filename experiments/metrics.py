"""Push-recovery figures of one session directory (session.mcap, summary.json).

All from the ground truth except the planned step (the runtime's log). Units SI: distances in m,
times in s, angles in degrees (`_deg`); world frame x forward, y left, z up.

    survived, fall_time, fall_reason   the emulator's verdict (stepmpc.app.summary, the log's meta)
    max_pitch_deg              largest |torso pitch| over the session
    largest_step_m             largest horizontal distance from the stance sole (midpoint of heel
                               and toe) to the new sole at a touchdown after the push started
    max_planned_step_m         largest |planned step - CoM| (horizontal) after the push started
    steps_after_push           touchdowns after the push started
    steps_to_rest              the same, if the robot came to rest (CoM speed below the gait's
                               rest speed, no touchdown, over the last REST_WINDOW_S); else None
    step_time_mean_s, step_time_min_s   touchdown-to-touchdown intervals after the push
    max_gait_frequency_scale   largest K of eq. (15) (Ding et al. 2022) in the runtime's log
    push_after_touchdown_s, stance_at_push   the time from the last touchdown before the push to
                               the push's start, and the side that touched down (the stance
                               foot while walking): where in the actual gait the push came;
                               None if no foot had touched down (standing)
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from stepmpc.app.plots import footsteps
from stepmpc.app.summary import pitch_deg, quat_to_matrix, sole_midpoints_at
from stepmpc.model import SIDES, RobotModel

REST_WINDOW_S = 0.5  # s of stillness at the end of a session that count as "at rest"


def push_interval(truth: dict[str, np.ndarray]) -> tuple[float, float] | None:
    """(start, end) in s of the ticks with a non-zero push force, or None."""
    pushed = np.flatnonzero(np.linalg.norm(truth["push_force"], axis=1) > 0.0)
    if pushed.size == 0:
        return None
    time = truth["hw_time"]
    return float(time[pushed[0]]), float(time[pushed[-1]])


def sole_midpoints(steps: list[dict]) -> list[np.ndarray]:
    return [0.5 * (step["heel"] + step["toe"]) for step in steps]


def initial_soles(truth: dict[str, np.ndarray], model: RobotModel) -> dict[str, np.ndarray]:
    """Sole midpoint of each foot at the first tick, m, world."""
    return dict(zip(SIDES, sole_midpoints_at(model, truth, 0)))


def step_lengths(truth: dict[str, np.ndarray], steps: list[dict], model: RobotModel) -> list[float]:
    """For each touchdown, the horizontal distance (m) from the other foot's sole, where that foot
    last landed (or stood at the start), to the new sole."""
    last = initial_soles(truth, model)
    lengths = []
    for step, sole in zip(steps, sole_midpoints(steps)):
        other = SIDES[1 - SIDES.index(step["side"])]
        lengths.append(float(np.linalg.norm(sole[:2] - last[other][:2])))
        last[step["side"]] = sole
    return lengths


def session_metrics(session_dir: Path, config) -> dict:
    """The figures of the module docstring for one session directory."""
    from stepmpc.app.session_mcap import read_session

    session_dir = Path(session_dir)
    summary = json.loads((session_dir / "summary.json").read_text())
    session = read_session(session_dir)
    log = session.emulator
    truth = log["truth"]
    time = truth["hw_time"]
    model = RobotModel(config.robot)
    steps = footsteps(truth, config)
    lengths = step_lengths(truth, steps, model)
    interval = push_interval(truth)
    push_start = interval[0] if interval else 0.0
    after = [i for i, step in enumerate(steps) if step["time"] >= push_start]
    before = [step for step in steps if step["time"] < push_start]
    times_after = np.array([steps[i]["time"] for i in after])
    intervals = np.diff(np.concatenate([[push_start], times_after])) if after else np.array([])
    speed = np.linalg.norm(truth["com_velocity"][:, :2], axis=1)
    tail = time >= time[-1] - REST_WINDOW_S
    at_rest = (summary["survived"] and bool(np.all(speed[tail] < config.gait.rest_speed))
               and not any(t >= time[-1] - REST_WINDOW_S for t in times_after))
    fall_time, fall_reason = summary.get("fall_time"), log.meta.get("outcome", {}).get("fall_reason")
    if fall_reason is None and summary.get("runtime_disarmed_unhealthy"):
        # The drives went to damping and the session was stopped before the robot hit the floor.
        fall_time, fall_reason = summary["duration_s"], "controller disarmed itself (unhealthy)"
    metrics = {
        "survived": bool(summary["survived"]),
        "fall_time": fall_time,
        "fall_reason": fall_reason,
        "duration_s": summary["duration_s"],
        "push_interval_s": interval,
        "max_pitch_deg": float(np.max(np.abs(pitch_deg(quat_to_matrix(truth["base_quat_xyzw"]))))),
        "largest_step_m": max((lengths[i] for i in after), default=0.0),
        "steps_after_push": len(after),
        "steps_to_rest": len(after) if at_rest else None,
        "step_time_mean_s": float(np.mean(intervals[1:])) if intervals.size > 1 else None,
        "step_time_min_s": float(np.min(intervals[1:])) if intervals.size > 1 else None,
        "push_after_touchdown_s": push_start - before[-1]["time"] if before else None,
        "stance_at_push": before[-1]["side"] if before else None,
        "max_planned_step_m": None,
        "max_gait_frequency_scale": None,
        "qp_failures": summary.get("qp_failures"),
        "qp_relaxed": summary.get("qp_relaxed"),
        "lmpc_failures": summary.get("lmpc_failures"),
        "realtime_factor": summary.get("realtime_factor"),
    }
    data = session.runtime
    if data is not None and "estimate/step_target" in data:
        window = data["estimate/hw_time"] >= push_start
        planned = data["estimate/step_target"][window, :2] - data["estimate/com_position"][window, :2]
        norms = np.linalg.norm(planned, axis=1)
        norms = norms[np.isfinite(norms)]
        metrics["max_planned_step_m"] = float(norms.max()) if norms.size else None
        metrics["max_gait_frequency_scale"] = float(np.max(data["estimate/gait_frequency_scale"]))
    return metrics
