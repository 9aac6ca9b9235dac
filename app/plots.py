"""Session plots in the spirit of the paper's Fig. 2 and Fig. 3, from a session directory.

`session_plots(out_dir, config)` reads the session's `session.mcap` and writes:

    path.png      (Fig. 2a) CoM path in x-y with the footsteps: the sole segment heel-to-toe of
                  each foot at touchdown
    pitch.png     (Fig. 2b) torso pitch against time, with the push intervals shaded and a cross
                  where the robot fell
    step_size.png (Fig. 2c) planned step (swing-foot target) relative to the CoM, x and y
    velocity.png  (Fig. 3b) commanded and measured forward velocity
    timing.png    (Fig. 3a) step timing: duration of each single-support phase at its touchdown time
    terrain.png   (Fig. 3, on a terrain that is not flat) (a) the swing time of each step at its
                  touchdown's x over the terrain profile, (b) commanded and measured forward
                  velocity, (c) torso pitch
    recovery.png  (a scenario with a push; recovery-N.png for the N-th push after the first) from
                  RECOVERY_BEFORE_S before the push to RECOVERY_AFTER_S after its end: the top
                  view in the heading frame at the push (origin at the CoM then) of the CoM, the
                  capture point (ground truth, the pendulum's length the CoM above the ground),
                  the steps taken (heel-toe) and planned (the runtime's step target per tick, and
                  at each step's end); against time: the CoP along each foot (sole frame, from
                  the ground truth's foot_wrench, where the normal force is at least COP_FZ_MIN)
                  between the heel and toe limits, the normal force per foot, the joints within
                  1 % of their effort limit (the applied torque of the sensor packets), and the
                  bounds active: the planned step within STRIDE_BOUND_TOL of the stride limit's
                  forward, lateral_min (no crossing) or lateral_max bound, and the ticks whose
                  TSC QP failed (from the runtime log)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stepmpc.model import yaw_of

from .summary import heading_velocity, pitch_deg, push_events, quat_to_matrix, scenario_terrain, swings, to_heading

RECOVERY_BEFORE_S = 0.5  # s of recovery.png before the push
RECOVERY_AFTER_S = 2.5  # s of recovery.png after the push's end
COP_FZ_MIN = 10.0  # N: a CoP is drawn for a foot bearing at least this much
STRIDE_BOUND_TOL = 1e-3  # m: a planned step this close to a stride bound has it active
SIDE_COLORS = {"left": "tab:red", "right": "tab:orange"}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def footsteps(truth: dict[str, np.ndarray], config) -> list[dict]:
    """Touchdowns from the ground truth: time (s), side, swing time (s), heel and toe points (m,
    world)."""
    from stepmpc.model import SIDES, RobotModel

    model = RobotModel(config.robot)
    steps = []
    for tick, side, swing in swings(truth["hw_time"], truth["contact"]):
        q = model.configuration(truth["joint_position"][tick], truth["base_position"][tick],
                                truth["base_quat_xyzw"][tick])
        points = model.contact_points_in_world(q)
        name = SIDES[side]
        steps.append({"time": float(truth["hw_time"][tick]), "side": name, "swing_time": swing,
                      "heel": points[f"{name}_heel"], "toe": points[f"{name}_toe"]})
    return steps


def _plot_pitch(ax, time: np.ndarray, truth: dict[str, np.ndarray], pushes, fallen: bool) -> None:
    """Torso pitch against time (Fig. 2b, 3c), pushes shaded, a cross at a fall."""
    pitch = pitch_deg(quat_to_matrix(truth["base_quat_xyzw"]))
    ax.plot(time, pitch, color="tab:blue")
    for t0, duration in pushes:
        ax.axvspan(t0, t0 + duration, color="tab:red", alpha=0.2)
    if fallen:
        ax.plot(time[-1], pitch[-1], "x", color="k", ms=10, mew=2)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("torso pitch [deg]")


def _plot_velocity(ax, time: np.ndarray, truth: dict[str, np.ndarray], log) -> None:
    """Commanded and measured forward velocity against time (Fig. 3b)."""
    forward = heading_velocity(truth["hw_time"], truth["base_quat_xyzw"], truth["com_velocity"], 0.3)[:, 0]
    ax.plot(truth["hw_time"], forward, color="tab:blue", label="measured (0.3 s mean)")
    if "velocity" in log.streams:
        ax.plot(time[: len(log["velocity"]["forward"])], log["velocity"]["forward"], "--", color="tab:red",
                label="commanded")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("forward velocity [m/s]")
    ax.legend()


def _plot_swing_over_terrain(ax, steps: list[dict], truth: dict[str, np.ndarray], terrain) -> None:
    """Fig. 3a: each step's swing time at its touchdown's x (mid-sole), the mean dashed, over the
    terrain profile z(x) along the CoM's path."""
    x = np.linspace(min(truth["com_position"][:, 0].min(), 0.0), truth["com_position"][:, 0].max() + 0.3, 400)
    profile = ax.twinx()
    profile.plot(x, terrain.height(x), color="tab:blue")
    profile.set_ylabel("terrain height [m]", color="tab:blue")
    if steps:
        at = np.array([0.5 * (s["heel"][0] + s["toe"][0]) for s in steps])
        swing = np.array([s["swing_time"] for s in steps])
        ax.plot(at, swing, "o-", color="tab:red", ms=3, label="swing time")
        ax.axhline(np.mean(swing), ls="--", color="tab:red", lw=1)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("swing time [s]", color="tab:red")


def cop_in_feet(wrench: np.ndarray, sole_rotation: np.ndarray, fz_min: float = COP_FZ_MIN) -> tuple[np.ndarray, np.ndarray]:
    """Per tick and foot (n, 2): the CoP in the sole frame {F} (m, (n, 2, 2): along the foot, x,
    and across it, y, from the sole point; NaN where the normal force is below `fz_min` N) and
    the normal force (N, (n, 2)). `wrench` (n, 2, 6): the ground's force and moment about the sole
    point on each foot, world axes (the ground truth's foot_wrench); `sole_rotation` (n, 2, 3, 3)
    sole -> world. A CoP p on the sole gives the moment p x f: m_x = p_y f_z, m_y = -p_x f_z."""
    force = np.einsum("nsji,nsj->nsi", sole_rotation, wrench[..., :3])
    moment = np.einsum("nsji,nsj->nsi", sole_rotation, wrench[..., 3:])
    fz = force[..., 2]
    loaded = fz >= fz_min
    with np.errstate(divide="ignore", invalid="ignore"):
        cop = np.stack([-moment[..., 1] / fz, moment[..., 0] / fz], axis=-1)
    cop[~loaded] = np.nan
    return cop, fz


def joints_at_torque_limit(joint_torque: np.ndarray, effort_limit: np.ndarray, within: float = 0.01) -> np.ndarray:
    """Per tick, how many joints apply a torque within `within` (a fraction) of their effort limit."""
    return np.sum(np.abs(joint_torque) >= (1.0 - within) * np.asarray(effort_limit), axis=1)


def stride_bounds_active(step_target: np.ndarray, sole: np.ndarray, stance_side: np.ndarray, yaw_ref: np.ndarray,
                         limit, tol: float = STRIDE_BOUND_TOL) -> dict[str, np.ndarray]:
    """Per runtime tick, whether the planned step (stance sole to `step_target`, heading frame of
    `yaw_ref`) is within `tol` m of a bound of the stride limit (`config.gait.stride_limit`): the
    fore-aft bound `forward`, the no-crossing bound `lateral_min`, the outer bound `lateral_max`.
    False while standing (`stance_side` -1). World inputs from the runtime log (m, rad)."""
    walking = np.asarray(stance_side) >= 0
    rows = np.arange(len(stance_side))
    stance = sole[rows, np.where(walking, stance_side, 0), :2]
    delta = step_target[:, :2] - stance
    forward, across = to_heading(yaw_ref, delta)
    outward = np.where(np.asarray(stance_side) == 1, 1.0, -1.0) * across  # the swing foot is on the other side
    with np.errstate(invalid="ignore"):
        return {"forward": walking & (np.abs(forward) >= limit.forward - tol),
                "lateral_min": walking & (outward <= limit.lateral_min + tol),
                "lateral_max": walking & (outward >= limit.lateral_max - tol)}


def _recovery_figure(plt, log, truth: dict[str, np.ndarray], runtime: dict | None, config, push: tuple[float, float],
                     steps: list[dict]):
    """recovery.png of one push: see the module docstring."""
    from stepmpc.model import GRAVITY, SIDES, RobotModel

    start, duration = push
    time = truth["hw_time"]
    ticks = np.flatnonzero((time >= start - RECOVERY_BEFORE_S) & (time <= start + duration + RECOVERY_AFTER_S))
    model = RobotModel(config.robot)
    # The heading frame at the push: origin at the CoM, x along the base's yaw.
    at_push = min(int(np.searchsorted(time, start)), len(time) - 1)
    yaw0 = float(yaw_of(quat_to_matrix(truth["base_quat_xyzw"][at_push])))
    origin = truth["com_position"][at_push, :2]
    to_heading = np.array([[np.cos(yaw0), np.sin(yaw0)], [-np.sin(yaw0), np.cos(yaw0)]])

    def heading(points):
        return (np.asarray(points, float)[..., :2] - origin) @ to_heading.T

    fig = plt.figure(figsize=(12, 9))
    grid = fig.add_gridspec(4, 2, width_ratios=[1.1, 1.0])
    top = fig.add_subplot(grid[:, 0])
    com = truth["com_position"][ticks]
    terrain = scenario_terrain(log.meta)
    ground = terrain.height(com[:, 0], com[:, 1]) if terrain is not None else 0.0
    height = np.maximum(com[:, 2] - ground, 0.2)  # the pendulum's length: the CoM above the ground
    capture = com[:, :2] + truth["com_velocity"][ticks, :2] / np.sqrt(GRAVITY / height)[:, None]
    top.plot(*heading(com).T, color="tab:blue", label="CoM")
    top.plot(*heading(capture).T, color="tab:purple", label="capture point")
    t_lo, t_hi = time[ticks[0]], time[ticks[-1]]
    labelled = set()
    for step in (s for s in steps if t_lo <= s["time"] <= t_hi):
        seg = heading(np.array([step["heel"], step["toe"]]))
        top.plot(seg[:, 0], seg[:, 1], color=SIDE_COLORS[step["side"]], lw=3,
                 label=None if step["side"] in labelled else f"taken step, {step['side']}")
        labelled.add(step["side"])
    if runtime is not None and "estimate/stance_side" in runtime:
        rt = runtime["estimate/hw_time"]
        rows = np.flatnonzero((rt >= t_lo) & (rt <= t_hi) & (runtime["estimate/stance_side"] >= 0))
        if rows.size:
            # The runtime's world is its estimate's: moved onto the ground truth by the CoM estimate's error.
            truth_rows = np.clip(np.searchsorted(time, rt[rows]), 0, len(time) - 1)
            planned = (runtime["estimate/step_target"][rows, :2] + truth["com_position"][truth_rows, :2]
                       - runtime["estimate/com_position"][rows, :2])
            top.plot(*heading(planned).T, ".", color="tab:green", ms=2, alpha=0.4, label="planned step (per tick)")
            # The last plan of each step: before the stance foot changes.
            last = np.flatnonzero(np.diff(np.concatenate([runtime["estimate/stance_side"][rows], [-2]])) != 0)
            top.plot(*heading(planned[last]).T, "x", color="tab:green", ms=8, mew=2, label="planned step at touchdown")
    top.set_xlabel("x along the heading at the push [m]")
    top.set_ylabel("y [m]")
    top.set_aspect("equal", adjustable="box")
    top.legend(fontsize=7, loc="best")
    top.set_title(f"top view, push at {start:.2f} s for {duration:.2f} s", fontsize=9)

    axes = [fig.add_subplot(grid[i, 1]) for i in range(4)]
    t = time[ticks]
    rotation = np.array([[model.foot_placement(model.configuration(truth["joint_position"][k],
                                                                   truth["base_position"][k],
                                                                   truth["base_quat_xyzw"][k]), side).rotation
                          for side in SIDES] for k in ticks]).reshape(-1, 2, 3, 3)
    cop, fz = cop_in_feet(truth["foot_wrench"][ticks], rotation)
    foot = config.robot.foot
    for i, side in enumerate(SIDES):
        axes[0].plot(t, cop[:, i, 0], color=SIDE_COLORS[side], label=side)
        axes[1].plot(t, fz[:, i], color=SIDE_COLORS[side], label=side)
    axes[0].axhline(foot.toe_length, ls="--", color="k", lw=1)
    axes[0].axhline(-foot.heel_length, ls="--", color="k", lw=1)
    axes[0].set_ylabel("CoP along foot [m]\n(toe +, heel -)")
    axes[1].set_ylabel("normal force [N]")
    # The emulator's touchdown impacts peak at several kN for a tick: the scale is the TSC's F_z^max.
    fz_max = config.tsc.contact.fz_max
    axes[1].set_ylim(0.0, fz_max)
    if fz.size and np.nanmax(fz) > fz_max:
        axes[1].text(0.01, 0.9, f"peak {np.nanmax(fz):.0f} N (clipped)", transform=axes[1].transAxes, fontsize=7)
    limits = np.array([j.effort_limit for j in config.robot.actuated_joints])
    sensor = log["sensor"]
    srows = np.flatnonzero((sensor["hw_time"] >= t_lo) & (sensor["hw_time"] <= t_hi))
    axes[2].step(sensor["hw_time"][srows], joints_at_torque_limit(sensor["joint_torque"][srows], limits), where="post",
                 color="tab:brown")
    axes[2].set_ylabel("joints at torque\nlimit (1 %)")
    if runtime is not None and "estimate/stance_side" in runtime:
        rt = runtime["estimate/hw_time"]
        rows = np.flatnonzero((rt >= t_lo) & (rt <= t_hi))
        active = stride_bounds_active(runtime["estimate/step_target"][rows], runtime["estimate/sole"][rows],
                                      runtime["estimate/stance_side"][rows], runtime["estimate/yaw_ref"][rows],
                                      config.gait.stride_limit)
        active["TSC failed"] = runtime["estimate/tsc_failed"][rows].astype(bool)
        for level, (name, flags) in enumerate(active.items()):
            axes[3].fill_between(rt[rows], level + 0.1, level + 0.9, where=flags, step="post", color=f"C{level}")
        axes[3].set_yticks(np.arange(len(active)) + 0.5, list(active))
        axes[3].set_ylim(0, len(active))
    axes[3].set_ylabel("active bound")
    for ax in axes:
        ax.axvspan(start, start + duration, color="tab:red", alpha=0.15)
        ax.set_xlim(t_lo, t_hi)
    axes[0].legend(fontsize=7)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"{log.meta['scenario']}: recovery from the push")
    return fig


def session_plots(out_dir: Path, config) -> list[Path]:
    """Write the plots of a session directory; returns their paths."""
    from .session_mcap import read_session

    plt = _pyplot()
    out_dir = Path(out_dir)
    session = read_session(out_dir)
    log, runtime = session.emulator, session.runtime
    truth = log["truth"]
    time = truth["hw_time"]
    outcome = log.meta.get("outcome", {})
    pushes = push_events(log["event"])
    steps = footsteps(truth, config)
    written = []

    def save(fig, name):
        path = out_dir / name
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(truth["com_position"][:, 0], truth["com_position"][:, 1], color="tab:blue", label="CoM")
    for step in steps:
        seg = np.array([step["heel"], step["toe"]])
        ax.plot(seg[:, 0], seg[:, 1], color="tab:red", lw=2)
        ax.plot(*step["heel"][:2] * 0.5 + step["toe"][:2] * 0.5, "s", color="tab:red", ms=3)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(f"{log.meta['scenario']}: CoM path and footsteps ({len(steps)} steps)")
    save(fig, "path.png")

    fig, ax = plt.subplots(figsize=(7, 3))
    _plot_pitch(ax, time, truth, pushes, bool(outcome.get("fallen")))
    save(fig, "pitch.png")

    if runtime is not None and "estimate/step_target" in runtime:
        fig, ax = plt.subplots(figsize=(7, 3))
        target = runtime["estimate/step_target"] - runtime["estimate/com_position"]
        ax.plot(runtime["estimate/hw_time"], target[:, 0], label="x")
        ax.plot(runtime["estimate/hw_time"], target[:, 1], label="y")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("planned step - CoM [m]")
        ax.legend()
        save(fig, "step_size.png")

    fig, ax = plt.subplots(figsize=(7, 3))
    _plot_velocity(ax, time, truth, log)
    save(fig, "velocity.png")

    fig, ax = plt.subplots(figsize=(7, 3))
    if len(steps) > 1:
        times = np.array([s["time"] for s in steps])
        ax.plot(times[1:], np.diff(times), "o-", color="tab:red", label="step duration")
        ax.axhline(np.mean(np.diff(times)), ls="--", color="tab:red", lw=1)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("touchdown to touchdown [s]")
    save(fig, "timing.png")

    terrain = scenario_terrain(log.meta)
    if terrain is not None and terrain.type != "flat" and time.size:
        fig, axes = plt.subplots(3, 1, figsize=(7, 8))
        _plot_swing_over_terrain(axes[0], steps, truth, terrain)
        _plot_velocity(axes[1], time, truth, log)
        _plot_pitch(axes[2], time, truth, pushes, bool(outcome.get("fallen")))
        for ax, label in zip(axes, "abc"):
            ax.set_title(f"({label})", loc="left")
        fig.suptitle(f"{log.meta['scenario']}: terrain not given to the controller")
        save(fig, "terrain.png")
    for i, push in enumerate(pushes):
        if np.any((time >= push[0]) & (time <= push[0] + push[1] + RECOVERY_AFTER_S)):
            save(_recovery_figure(plt, log, truth, runtime, config, push, steps),
                 "recovery.png" if i == 0 else f"recovery-{i + 1}.png")
    return written
