"""`stepmpc experiment push-sweep`: survival against push impulse (beyond the paper).

The grid: impulse (N s, pushes of 0.2 s at the top of the torso) x direction (the four names or
any angles in degrees from the robot's heading, experiments.pushes) x gait x controller x seed
(x AGF on/off). The gait is standing (base scenario `push`: zero command, pushed at its push's
start, 1 s) or walking (base scenario `default`: 0.5 m/s forward from 1 s) pushed at each of N
times spread evenly over one stride from the base's push start (6 s, once the gait has settled).
The stride is the nominal one, two steps of config/gait.toml's stance_duration at K = 1: with AGF
the step time changes (eq. (15)), so a push time is a phase of the nominal stride, not of the
actual one; each job records its push time, and each result the time since the last touchdown
(experiments.metrics). Every session runs until AFTER_PUSH_S after its push, unless a total
duration is given.

Every grid point is one campaign job (experiments.campaign), so the sweep runs on Dask (a local
cluster, or the machines of a cluster given by its scheduler's address), stores each result as it
comes back and resumes where it stopped.

The figure of merit: the largest impulse survived per controller and direction, defined
conservatively as the largest grid impulse at which every seed survived, and every smaller grid
impulse too (a lucky survival above a fall does not count); walking, at every push time too, and
per push time. Writes table.md (standing; walking; walking per push time), sweep.png and
sweep-walk.png (survival against impulse), survival.png (the largest impulse survived against
direction, polar, one panel per controller) and experiment.json, whose figures hold the standing
results at the top level (`survival`, `largest_survived`, `mean_step_time_s`, as before walking
pushes existed, for experiments.report) and the walking ones under `walking` (the same keys,
`largest_survived_by_phase` and the push times).
"""

from __future__ import annotations

import sys
from pathlib import Path

from .campaign import run_campaign
from .jobs import AGF_CHOICES, has_log, push_job, run_push_job, session_dir
from .manifest import markdown_table, write_manifest
from .pushes import DIRECTIONS, base_push, base_scenario_path, direction_angle, direction_label, direction_title

DEFAULT_IMPULSES = (10.0, 20.0, 30.0, 40.0, 50.0, 60.0)  # N s
DEFAULT_SEEDS = (0, 1, 2)
DEFAULT_PHASES = 8
GAITS = {"stand": ("stand",), "walk": ("walk",), "both": ("stand", "walk")}
AFTER_PUSH_S = 2.5  # s simulated after a push starts: time enough to recover or to fall


class SweepSettingsError(ValueError):
    """Sweep settings that make no grid; the message names the setting."""


def largest_survived(by_impulse: dict[float, list[bool]]) -> float | None:
    """The largest impulse (N s) at and below which every run survived (None: the smallest fell)."""
    best = None
    for impulse in sorted(by_impulse):
        if not by_impulse[impulse] or not all(by_impulse[impulse]):
            break
        best = impulse
    return best


def label_of(controller: str, agf: str) -> str:
    return f"{controller} AGF {agf}"


def walk_push_times(first: float, stride_s: float, phases: int) -> list[float]:
    """`phases` push times (s) spread evenly over one stride of `stride_s` s from `first` s:
    first + k stride / phases, k = 0 .. phases - 1 (rounded to the microsecond)."""
    if phases < 1:
        raise SweepSettingsError(f"--phases must be >= 1 (got {phases})")
    return [round(first + k * stride_s / phases, 6) for k in range(phases)]


def push_start(base: Path) -> float:
    """The start (s) of a base scenario's push, which a push experiment moves and replaces."""
    try:
        return float(base_push(base.read_text())["start"])
    except ValueError as err:
        raise SweepSettingsError(str(err)) from None


def walking_grid(walk_base: Path, stride_s: float, phases: int) -> dict:
    """The walking pushes: push times (s), the stride (s) and the forward command at the first
    push (m/s); refuses a base scenario that does not walk at its push."""
    from stepmpc.config.scenario import load_scenario

    first = push_start(walk_base)
    command = load_scenario(walk_base).velocity_at(first)
    if not (command.forward or command.lateral or command.yaw_rate):
        raise SweepSettingsError(f"walking base scenario {walk_base} commands no velocity at its push (t = {first:g} s)")
    return {"push_times_s": walk_push_times(first, stride_s, phases), "stride_s": stride_s,
            "forward_mps": command.forward}


def session_duration(push_time: float, sim_duration: float | None) -> float:
    """Simulated seconds of a session pushed at `push_time` s: `sim_duration` if given (it must
    outlast the push's start), else AFTER_PUSH_S after the push."""
    if sim_duration is None:
        return round(push_time + AFTER_PUSH_S, 6)
    if not sim_duration > push_time:
        raise SweepSettingsError(f"--sim-duration {sim_duration:g} s ends before the push at {push_time:g} s")
    return sim_duration


def sweep_jobs(controllers, impulses, directions, seeds, agf: str, gait: str, phases: int, base: Path,
               walk_base: Path, sim_duration: float | None, config_dir: str | None, overrides: list[str]):
    """The sweep's jobs in grid order and the walking grid (see `walking_grid`; None standing only).
    `directions`: names or angles in degrees (experiments.pushes)."""
    from stepmpc.config import load_config

    if gait not in GAITS:
        raise SweepSettingsError(f"gait must be one of {', '.join(GAITS)} (got {gait!r})")
    try:
        labels = [direction_label(d) for d in directions]
    except ValueError as err:
        raise SweepSettingsError(str(err)) from None
    for label in dict.fromkeys(labels):
        same = [str(d) for d, other in zip(directions, labels) if other == label]
        if len(same) > 1:
            raise SweepSettingsError(f"push directions {', '.join(same)} are one direction ({label})")
    pushes = []  # (base scenario, push time in s, phase (k, n) or None)
    if "stand" in GAITS[gait]:
        pushes.append((base, push_start(base), None))
    walking = None
    if "walk" in GAITS[gait]:
        stride_s = 2.0 * load_config(config_dir, overrides).gait.stance_duration
        walking = walking_grid(walk_base, stride_s, phases)
        pushes += [(walk_base, t, (k, phases)) for k, t in enumerate(walking["push_times_s"])]
    jobs = [push_job(c, d, j, a, s, scenario, session_duration(t, sim_duration), config_dir, overrides,
                     start=t, phase=phase)
            for a in AGF_CHOICES[agf] for scenario, t, phase in pushes for c in controllers for d in labels
            for j in impulses for s in seeds]
    return jobs, walking


def _gait_figures(outcomes: dict, step_times: dict, phases: int | None) -> dict:
    """One gait's figures from outcomes[label][direction][phase][impulse] -> [survived]; with
    `phases` (the number of push times), the largest impulse survived per push time too."""
    def merged(by_phase: dict) -> dict[float, list[bool]]:
        out: dict[float, list[bool]] = {}
        for by_impulse in by_phase.values():
            for impulse, survived in by_impulse.items():
                out.setdefault(impulse, []).extend(survived)
        return out

    figures = {
        "survival": {label: {d: {j: sum(v) / len(v) for j, v in merged(by_phase).items()}
                             for d, by_phase in dirs.items()} for label, dirs in outcomes.items()},
        "largest_survived": {label: {d: largest_survived(merged(by_phase)) for d, by_phase in dirs.items()}
                             for label, dirs in outcomes.items()},
        "mean_step_time_s": {label: (sum(v) / len(v) if v else None) for label, v in step_times.items()},
    }
    if phases is not None:
        figures["largest_survived_by_phase"] = {
            label: {d: [largest_survived(by_phase.get(k, {})) for k in range(phases)] for d, by_phase in dirs.items()}
            for label, dirs in outcomes.items()}
    return figures


def aggregate(results: dict[str, dict], jobs) -> dict:
    """Survival by label, direction and impulse (the fraction over seeds, and over push times
    walking); the largest impulse survived; mean step time after the push of the survivors.
    Standing at the top level, walking under `walking` (with `largest_survived_by_phase`: per
    direction, a list in phase order) when the jobs have walking pushes; failed jobs in `errors`."""
    outcomes: dict[str, dict] = {"stand": {}, "walk": {}}  # gait -> label -> direction -> phase -> impulse
    step_times: dict[str, dict[str, list[float]]] = {"stand": {}, "walk": {}}
    errors = []
    for job in jobs:
        result = results.get(job.key)
        if result is None:
            continue
        if "error" in result:
            errors.append({"job": job.key, "error": result["error"]})
            continue
        p = job.params
        label, phase = label_of(p["controller"], p["agf"]), p["phase"][0] if p["phase"] else 0
        outcomes[p["gait"]].setdefault(label, {}).setdefault(p["direction"], {}).setdefault(phase, {}).setdefault(
            p["impulse"], []).append(bool(result["survived"]))
        if result.get("survived") and result.get("step_time_mean_s") is not None:
            step_times[p["gait"]].setdefault(label, []).append(result["step_time_mean_s"])
    summary = {**_gait_figures(outcomes["stand"], step_times["stand"], None), "errors": errors}
    walking_phases = [job.params["phase"][1] for job in jobs if job.params["gait"] == "walk"]
    if walking_phases:
        summary["walking"] = _gait_figures(outcomes["walk"], step_times["walk"], max(walking_phases))
    return summary


def _impulse_table(caption: str, figures: dict, directions: list[str]) -> str:
    headers = ["controller", *[f"{direction_title(d)} [N s]" for d in directions], "mean step time [s]"]
    rows = [[label, *[by_direction.get(d) for d in directions], figures["mean_step_time_s"].get(label)]
            for label, by_direction in figures["largest_survived"].items()]
    return caption + "\n\n" + markdown_table(headers, rows)


def _phase_table(walking: dict, directions: list[str]) -> str:
    times, count = walking["push_times_s"], len(walking["push_times_s"])
    headers = ["controller", "push time [s]", "stride phase", *[f"{direction_title(d)} [N s]" for d in directions]]
    rows = [[label, times[k], f"{k}/{count}", *[by_direction.get(d, [None] * count)[k] for d in directions]]
            for label, by_direction in walking["largest_survived_by_phase"].items() for k in range(count)]
    return ("Walking, per push time (the largest impulse survived by every seed pushed at that time, and every "
            "smaller impulse)\n\n" + markdown_table(headers, rows))


def tables(summary: dict, directions: list[str], impulses) -> str:
    """table.md: the largest impulse survived per controller and direction, standing and walking,
    and walking per push time."""
    fell = f"'-' = fell at {min(impulses):g} N s"
    parts = []
    if summary["largest_survived"]:
        parts.append(_impulse_table("Largest impulse survived (N s, 0.2 s pushes at the top of the torso, standing; "
                                    f"every seed survived it and every smaller impulse; {fell})",
                                    summary, directions))
    walking = summary.get("walking")
    if walking:
        times = walking["push_times_s"]
        parts.append(_impulse_table(
            f"Largest impulse survived walking at {walking['forward_mps']:g} m/s (N s, 0.2 s pushes at the top of "
            f"the torso at {len(times)} times over one nominal stride of {walking['stride_s']:.2f} s from "
            f"{times[0]:g} s; every seed at every push time survived it and every smaller impulse; {fell})",
            walking, directions))
        parts.append(_phase_table(walking, directions))
    return "\n".join(parts)


def survival_panels(summary: dict, directions: list[str]) -> dict:
    """The polar figure's data: per label, its series (name, kind, {direction angle in deg:
    largest impulse survived in N s or None}) for standing, walking at every push time, and
    walking per push time."""
    def by_angle(by_direction: dict) -> dict[float, float | None]:
        return {direction_angle(d): by_direction.get(d) for d in directions}

    panels: dict[str, list] = {}
    for label, by_direction in summary["largest_survived"].items():
        panels.setdefault(label, []).append(("standing", "stand", by_angle(by_direction)))
    walking = summary.get("walking")
    if walking:
        for label, by_direction in walking["largest_survived"].items():
            panels.setdefault(label, []).append(("walking, every push time", "walk", by_angle(by_direction)))
        for label, by_direction in walking["largest_survived_by_phase"].items():
            for k, t in enumerate(walking["push_times_s"]):
                panels[label].append((f"walking, t = {t:g} s", "phase",
                                      by_angle({d: values[k] for d, values in by_direction.items()})))
    return panels


def run_push_sweep(out_dir: Path, controllers: tuple[str, ...], impulses=DEFAULT_IMPULSES, directions=tuple(DIRECTIONS),
                   seeds=DEFAULT_SEEDS, agf: str = "on", base: str = "push", sim_duration: float | None = None,
                   processes: int | None = None, clips: bool = True, config_dir: str | None = None,
                   progress=sys.stderr, command: str | None = None, gait: str = "stand",
                   phases: int = DEFAULT_PHASES, walk_base: str = "default", scheduler: str | None = None) -> dict:
    """Run the sweep (module docstring) and write table.md, the figures and experiment.json;
    returns the aggregate (see `aggregate`). `processes`: local Dask workers (default one per
    core); `scheduler`: the address of a Dask cluster's scheduler to run on instead.
    `directions`: names or angles in degrees (experiments.pushes); `sim_duration` (s): every
    session's total, default AFTER_PUSH_S after its push; `gait`: stand, walk or both; `phases`:
    walking push times per stride; `base`, `walk_base`: the standing and walking base scenarios.
    Raises SweepSettingsError (a ValueError) for settings that make no grid."""
    from stepmpc.config import active_overrides, load_config

    out_dir = Path(out_dir)
    base_path, walk_path = base_scenario_path(base, config_dir), base_scenario_path(walk_base, config_dir)
    overrides = active_overrides()
    jobs, walking = sweep_jobs(controllers, impulses, directions, seeds, agf, gait, phases, base_path, walk_path,
                               sim_duration, config_dir, overrides)
    results = run_campaign(jobs, run_push_job, out_dir, processes, progress, scheduler=scheduler,
                           config_dir=config_dir)
    summary = aggregate(results, jobs)
    summary["jobs_done"], summary["jobs_total"] = len(results), len(jobs)
    if walking:
        summary["walking"].update(walking)
    labels = [direction_label(d) for d in directions]
    (out_dir / "table.md").write_text(tables(summary, labels, impulses))
    from .figures import survival_figure, sweep_figure

    figures = []
    for name, figures_of, what in (("sweep.png", summary, "standing"),
                                   ("sweep-walk.png", summary.get("walking"), "walking, every push time")):
        if figures_of and figures_of["survival"]:
            sweep_figure(figures_of["survival"], labels, out_dir / name,
                         f"Push sweep, {what}: survival against impulse ({len(seeds)} seed(s) per point)")
            figures.append(name)
    survival_figure(survival_panels(summary, labels), out_dir / "survival.png", max(impulses),
                    "Largest impulse survived [N s] against push direction\n(0.2 s pushes at the top of the torso)")
    figures.append("survival.png")
    summary["table"], summary["figures"], summary["clips"] = "table.md", figures, {}
    if clips:
        summary["clips"] = _clip_of_hardest_survived(out_dir, jobs, results, load_config(config_dir, overrides))
    settings = {"controllers": list(controllers), "impulses": list(impulses), "directions": labels,
                "seeds": list(seeds), "agf": agf, "gait": gait, "phases": phases, "base": str(base_path),
                "walk_base": str(walk_path), "sim_duration": sim_duration, "after_push_s": AFTER_PUSH_S,
                "overrides": overrides}
    write_manifest(out_dir, "push-sweep", settings, summary, command)
    return summary


def _clip_of_hardest_survived(out_dir: Path, jobs, results: dict, config) -> dict:
    """A clip of the first job's grid line (its controller, AGF, gait, push time and direction):
    its seed-0 session at the largest impulse survived (by the sweep's rule), or at the smallest
    impulse if it fell there."""
    from .clip import render_clip

    first = jobs[0].params
    line = [j for j in jobs if all(j.params[k] == first[k] for k in ("controller", "agf", "gait", "phase", "direction"))
            and j.key in results and "error" not in results[j.key]]
    by_impulse: dict[float, list[bool]] = {}
    for job in line:
        by_impulse.setdefault(job.params["impulse"], []).append(bool(results[job.key]["survived"]))
    impulse = largest_survived(by_impulse)
    candidates = [j for j in line if has_log(out_dir, j.key)]
    if not candidates:
        return {}
    at = [j for j in candidates if j.params["impulse"] == impulse]
    job = min(at or candidates, key=lambda j: (j.params["impulse"], j.params["seed"]))
    walking = f", walking, pushed at {first['push_time']:g} s" if first["gait"] == "walk" else ""
    clip = render_clip(session_dir(out_dir, job.key), config, out_dir / "clips" / f"{job.key}.gif",
                       title=f"{first['controller']} {job.params['impulse']:g} N s {direction_title(first['direction'])}"
                             f"{walking}")
    clip["path"] = str(Path(clip["path"]).relative_to(out_dir))
    return {job.key: clip}
