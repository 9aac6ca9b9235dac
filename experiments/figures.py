"""Experiment figures (PNG, matplotlib Agg).

`push_comparison_figure`: in the spirit of Ding et al. 2022, Fig. 2: (a) the LMPC's CoM path in
x-y with each touchdown's sole segment (heel to toe) and midpoint; (b) torso pitch against time
for every controller, the push shaded, a cross where one fell; (c) the planned step (swing-foot
target minus CoM) along the push direction. `sweep_figure`: survival against impulse, one panel
per push direction, one line per controller (and AGF setting). `survival_figure`: the largest
impulse survived against push direction, polar, one panel per controller (and AGF setting),
forward up and left to the left as seen from above the robot.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stepmpc.app.plots import _pyplot, footsteps
from stepmpc.app.summary import pitch_deg, quat_to_matrix

from .metrics import push_interval
from .pushes import DIRECTIONS

COLOURS = {"lmpc": "tab:blue", "cp-unbounded": "tab:orange", "cp-bounded": "tab:green"}


def _load(session_dir: Path):
    """(emulator log or None, runtime log dict or None) of a session directory."""
    from stepmpc.app.session_mcap import SESSION_LOG, read_session

    session_dir = Path(session_dir)
    if (session_dir / SESSION_LOG).exists():
        session = read_session(session_dir)
        return session.emulator, session.runtime
    # No session log (the emulator left none: a session stopped after the runtime disarmed): the
    # runtime's own log, if it wrote one.
    runtime = None
    if (session_dir / "runtime.npz").exists():
        with np.load(session_dir / "runtime.npz", allow_pickle=False) as data:
            runtime = {name: data[name] for name in data.files}
    return None, runtime


def _mark_end(ax, time: np.ndarray, values: np.ndarray, colour) -> None:
    finite = np.flatnonzero(np.isfinite(values))
    if finite.size:
        ax.plot(time[finite[-1]], values[finite[-1]], "x", color=colour or "k", ms=11, mew=2.5)


def push_comparison_figure(sessions: dict[str, Path], config, direction: tuple[float, float], path: Path,
                           title: str) -> Path:
    """Write the Fig. 2-style figure for sessions by label (the label's first word is the
    controller; 'lmpc' gives panel a); `direction` is the push's unit vector in x-y. A session
    without an emulator log (its controller disarmed itself and the emulator was stopped) is
    drawn from the runtime's estimate, dashed, and counts as fallen."""
    plt = _pyplot()
    fig, (ax_path, ax_pitch, ax_step) = plt.subplots(3, 1, figsize=(7.5, 9.5))
    ax_step.sharex(ax_pitch)
    unit = np.asarray(direction, float)
    interval = None
    for label, session_dir in sessions.items():
        controller = label.split()[0]
        colour = COLOURS.get(controller)
        log, runtime = _load(session_dir)
        if log is not None:
            truth = log["truth"]
            time, pitch = truth["hw_time"], pitch_deg(quat_to_matrix(truth["base_quat_xyzw"]))
            fell, style = bool(log.meta.get("outcome", {}).get("fallen")), "-"
            interval = interval or push_interval(truth)
        elif runtime is not None:
            time, pitch = runtime["estimate/hw_time"], pitch_deg(runtime["estimate/rotation"])
            fell, style, label = True, "--", f"{label}: estimate (disarmed itself)"
        else:
            continue
        if log is not None and controller == "lmpc" and ax_path.get_title() == "":
            com = truth["com_position"]
            ax_path.plot(com[:, 0], com[:, 1], color="tab:blue", label="CoM")
            for step in footsteps(truth, config):
                segment = np.array([step["heel"], step["toe"]])
                ax_path.plot(segment[:, 0], segment[:, 1], color="tab:red", lw=2.5)
                mid = 0.5 * (step["heel"] + step["toe"])
                ax_path.plot(mid[0], mid[1], "s", color="tab:red", ms=4)
            ax_path.set_title(f"(a) {label}: CoM path and footsteps")
        ax_pitch.plot(time, pitch, style, color=colour, label=label)
        if fell:
            _mark_end(ax_pitch, time, pitch, colour)
        if runtime is not None and "estimate/step_target" in runtime:
            planned = (runtime["estimate/step_target"][:, :2] - runtime["estimate/com_position"][:, :2]) @ unit
            ax_step.plot(runtime["estimate/hw_time"], planned, style, color=colour, label=label)
            if fell:
                _mark_end(ax_step, runtime["estimate/hw_time"], planned, colour)
    ax_path.set_xlabel("x [m]")
    ax_path.set_ylabel("y [m]")
    ax_path.set_aspect("equal", adjustable="datalim")
    for ax in (ax_pitch, ax_step):
        if interval:
            ax.axvspan(interval[0], interval[1], color="tab:red", alpha=0.2)
        ax.set_xlabel("time [s]")
        ax.legend(fontsize=8)
    ax_pitch.set_ylabel("torso pitch [deg]")
    ax_pitch.set_title("(b) torso pitch (x: fell)")
    ax_step.set_ylabel("planned step - CoM [m]")
    ax_step.set_title("(c) predicted step along the push")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def sweep_figure(survival: dict[str, dict[str, dict[float, float]]], directions: list[str], path: Path,
                 title: str) -> Path:
    """Survival fraction (over seeds) against impulse (N s): `survival[label][direction][impulse]`."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(directions), figsize=(3.2 * len(directions), 3.2), sharey=True, squeeze=False)
    for ax, direction in zip(axes[0], directions):
        for index, (label, by_direction) in enumerate(survival.items()):
            points = sorted(by_direction.get(direction, {}).items())
            if points:
                impulses, fractions = zip(*points)
                # A small vertical offset per line keeps coinciding lines apart.
                shift = 0.025 * (index - 0.5 * (len(survival) - 1))
                ax.plot(impulses, np.array(fractions) + shift, "o-" if "off" not in label else "s--", label=label,
                        color=COLOURS.get(label.split()[0]), ms=4)
        ax.set_title(direction)
        ax.set_xlabel("impulse [N s]")
        ax.set_ylim(-0.1, 1.1)
    axes[0][0].set_ylabel("survived (fraction of seeds;\nlines offset slightly)")
    axes[0][-1].legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


# Line styles of the survival figure's series, by kind: standing, walking at every push time,
# walking at one push time (thin, coloured along the stride from a colour map: there may be many).
SURVIVAL_STYLES = {"stand": dict(color="k", lw=2.0, marker="o", ms=5),
                   "walk": dict(color="tab:red", lw=2.0, marker="s", ms=5),
                   "phase": dict(lw=0.9, ls="--", marker=".", ms=4)}


def survival_figure(panels: dict[str, list[tuple[str, str, dict[float, float | None]]]], path: Path,
                    max_impulse: float, title: str) -> Path:
    """Polar plot of the largest impulse survived (N s, radius) against push direction (degrees
    from the robot's heading, counter-clockwise: 0 forward, up; 90 left, to the left), one panel
    per label: `panels[label]` is a list of series (name, kind of SURVIVAL_STYLES, {angle: N s or
    None}); the series of kind 'phase' are coloured in their order. None (fell at the grid's
    smallest impulse) is drawn at the centre with a cross. A line closes around when its series
    has three directions or more."""
    plt = _pyplot()
    names = {int(angle): name for name, angle in DIRECTIONS.items()}
    count = max(len(panels), 1)
    fig, axes = plt.subplots(1, count, figsize=(4.2 * count, 4.6), subplot_kw={"projection": "polar"}, squeeze=False)
    for ax, (label, series) in zip(axes[0], panels.items()):
        phases = [name for name, kind, _ in series if kind == "phase"]
        for name, kind, by_angle in series:
            angles = sorted(by_angle)
            radii = np.array([np.nan if by_angle[a] is None else by_angle[a] for a in angles], float)
            theta = np.radians(angles)
            drawn = np.nan_to_num(radii)
            if len(angles) >= 3:
                theta, drawn = np.append(theta, theta[0]), np.append(drawn, drawn[0])
            style = dict(SURVIVAL_STYLES[kind])
            if kind == "phase":
                style["color"] = plt.cm.viridis(phases.index(name) / max(len(phases) - 1, 1))
            ax.plot(theta, drawn, label=name, **style)
            fell = np.isnan(radii)
            if fell.any():
                ax.plot(np.radians(np.array(angles)[fell]), np.zeros(fell.sum()), "x", color=style["color"], ms=8)
        ax.set_theta_zero_location("N")  # forward up, and counter-clockwise puts left (90 deg) on the left
        ax.set_thetagrids(range(0, 360, 45), [f"{names[angle]}\n{angle} deg" if angle in names else f"{angle} deg"
                                               for angle in range(0, 360, 45)], fontsize=7)
        ax.set_ylim(0.0, 1.1 * max_impulse)  # room beyond the largest impulse, so its points stay visible
        ax.set_title(label, fontsize=9)
        ax.tick_params(axis="y", labelsize=7)
        ax.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")  # "tight" takes in the legends below the panels
    plt.close(fig)
    return Path(path)
