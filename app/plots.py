"""Session plots in the spirit of the paper's Fig. 2 and Fig. 3, from a session directory.

`session_plots(out_dir, config)` reads `emulator.npz` (and `runtime.npz` if present) and writes:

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
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from stepmpc.model import yaw_of
from .summary import pitch_deg, quat_to_matrix, scenario_terrain, swings

_PUSH_EVENT = re.compile(r"push .* for ([0-9.eE+-]+) s")  # the emulator's push event text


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


def _heading_velocity(truth: dict[str, np.ndarray], window_s: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    """CoM forward velocity in the heading frame, averaged over `window_s` (s) to remove the sway."""
    time = truth["hw_time"]
    yaw = yaw_of(quat_to_matrix(truth["base_quat_xyzw"]))
    forward = np.cos(yaw) * truth["com_velocity"][:, 0] + np.sin(yaw) * truth["com_velocity"][:, 1]
    if time.size < 2:
        return time, forward
    n = max(1, int(round(window_s / np.median(np.diff(time)))))
    if forward.size < n:
        return time, forward
    mean = np.convolve(forward, np.ones(n) / n, mode="valid")  # only where the whole window is in
    return time[n // 2: n // 2 + mean.size], mean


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
    t, forward = _heading_velocity(truth)
    ax.plot(t, forward, color="tab:blue", label="measured (0.3 s mean)")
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


def session_plots(out_dir: Path, config) -> list[Path]:
    """Write the plots of a session directory; returns their paths."""
    from stepmpc.session_log import read_log

    plt = _pyplot()
    out_dir = Path(out_dir)
    log = read_log(out_dir / "emulator.npz")
    truth = log["truth"]
    time = truth["hw_time"]
    runtime = None
    if (out_dir / "runtime.npz").exists():
        with np.load(out_dir / "runtime.npz", allow_pickle=False) as data:
            runtime = {name: data[name] for name in data.files}
    outcome = log.meta.get("outcome", {})
    pushes = [(float(t), float(match.group(1))) for t, text in zip(log["event"]["time"], log["event"]["text"])
              if (match := _PUSH_EVENT.match(str(text)))]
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
    return written
