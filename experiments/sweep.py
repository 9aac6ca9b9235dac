"""`stepmpc experiment push-sweep`: survival against push impulse (beyond the paper).

The grid: impulse (N s, pushes of 0.2 s at the top of the torso while standing) x direction
(forward, backward, left, right) x controller x seed (x AGF on/off). Every grid point is one
campaign job (experiments.campaign), so the sweep runs in a local process pool, resumes where it
stopped, and can be split over machines with `--shard I/N` (each machine runs every N-th job
into its own directory; copy the `results/` files into one directory and run the same command
there without --shard: it finds every job done and writes the table and plot).

The figure of merit: the largest impulse survived per controller and direction, defined
conservatively as the largest grid impulse at which every seed survived, and every smaller grid
impulse too (a lucky survival above a fall does not count).
"""

from __future__ import annotations

import sys
from pathlib import Path

from .campaign import run_campaign
from .jobs import AGF_CHOICES, has_log, push_job, run_push_job, session_dir
from .manifest import markdown_table, write_manifest
from .pushes import DIRECTIONS, base_scenario_path

DEFAULT_IMPULSES = (10.0, 20.0, 30.0, 40.0, 50.0, 60.0)  # N s
DEFAULT_SEEDS = (0, 1, 2)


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


def aggregate(results: dict[str, dict], jobs) -> dict:
    """Survival by label, direction and impulse; the largest impulse survived; mean step time."""
    outcomes: dict[str, dict[str, dict[float, list[bool]]]] = {}
    step_times: dict[str, list[float]] = {}
    errors = []
    for job in jobs:
        result = results.get(job.key)
        if result is None:
            continue
        if "error" in result:
            errors.append({"job": job.key, "error": result["error"]})
            continue
        p = job.params
        label = label_of(p["controller"], p["agf"])
        outcomes.setdefault(label, {}).setdefault(p["direction"], {}).setdefault(p["impulse"], []).append(
            bool(result["survived"]))
        if result.get("survived") and result.get("step_time_mean_s") is not None:
            step_times.setdefault(label, []).append(result["step_time_mean_s"])
    survival = {label: {d: {j: sum(v) / len(v) for j, v in by_impulse.items()} for d, by_impulse in dirs.items()}
                for label, dirs in outcomes.items()}
    largest = {label: {d: largest_survived(by_impulse) for d, by_impulse in dirs.items()}
               for label, dirs in outcomes.items()}
    mean_step = {label: (sum(v) / len(v) if v else None) for label, v in step_times.items()}
    return {"survival": survival, "largest_survived": largest, "mean_step_time_s": mean_step, "errors": errors}


def run_push_sweep(out_dir: Path, controllers: tuple[str, ...], impulses=DEFAULT_IMPULSES, directions=tuple(DIRECTIONS),
                   seeds=DEFAULT_SEEDS, agf: str = "on", base: str = "push", sim_duration: float | None = 3.5,
                   processes: int | None = None, shard: tuple[int, int] | None = None, clips: bool = True,
                   config_dir: str | None = None, progress=sys.stderr, command: str | None = None) -> dict:
    """Run (this shard of) the sweep and, when every job has a result, write table.md, sweep.png
    and experiment.json; returns the aggregate (see `aggregate`)."""
    from stepmpc.config import active_overrides, load_config

    out_dir = Path(out_dir)
    base_path = base_scenario_path(base, config_dir)
    overrides = active_overrides()
    for direction in directions:
        if direction not in DIRECTIONS:
            raise ValueError(f"unknown push direction {direction!r} (known: {', '.join(DIRECTIONS)})")
    jobs = [push_job(c, d, j, a, s, base_path, sim_duration, config_dir, overrides)
            for a in AGF_CHOICES[agf] for c in controllers for d in directions for j in impulses for s in seeds]
    results = run_campaign(jobs, run_push_job, out_dir, processes, shard, progress)
    summary = aggregate(results, jobs)
    summary["jobs_done"], summary["jobs_total"] = len(results), len(jobs)
    if shard is not None and len(results) < len(jobs):
        return summary  # this machine's share is done; the table waits for every shard's results
    headers = ["controller", *[f"{d} [N s]" for d in directions], "mean step time [s]"]
    rows = [[label, *[summary["largest_survived"][label].get(d) for d in directions],
             summary["mean_step_time_s"].get(label)] for label in summary["largest_survived"]]
    table = ("Largest impulse survived (N s, 0.2 s pushes at the top of the torso, standing; every seed "
             f"survived it and every smaller impulse; '-' = fell at {min(impulses):g} N s)\n\n"
             + markdown_table(headers, rows))
    (out_dir / "table.md").write_text(table)
    from .figures import sweep_figure

    sweep_figure(summary["survival"], list(directions), out_dir / "sweep.png",
                 f"Push sweep: survival against impulse ({len(seeds)} seed(s) per point)")
    summary["table"], summary["figures"], summary["clips"] = "table.md", ["sweep.png"], {}
    if clips:
        summary["clips"] = _clip_of_hardest_survived(out_dir, jobs, results, summary["largest_survived"],
                                                     load_config(config_dir, overrides))
    settings = {"controllers": list(controllers), "impulses": list(impulses), "directions": list(directions),
                "seeds": list(seeds), "agf": agf, "base": str(base_path), "sim_duration": sim_duration,
                "overrides": overrides}
    write_manifest(out_dir, "push-sweep", settings, summary, command)
    return summary


def _clip_of_hardest_survived(out_dir: Path, jobs, results: dict, largest: dict, config) -> dict:
    """A clip of the first controller's seed-0 session at its largest impulse survived in the
    first direction (by the sweep's rule), or at the smallest impulse if it fell there."""
    from .clip import render_clip

    first = jobs[0].params
    candidates = [j for j in jobs if all(j.params[k] == first[k] for k in ("controller", "agf", "direction"))
                  and j.key in results and has_log(out_dir, j.key)]
    if not candidates:
        return {}
    impulse = largest.get(label_of(first["controller"], first["agf"]), {}).get(first["direction"])
    at = [j for j in candidates if j.params["impulse"] == impulse] if impulse is not None else []
    job = min(at or candidates, key=lambda j: (j.params["impulse"], j.params["seed"]))
    clip = render_clip(session_dir(out_dir, job.key), config, out_dir / "clips" / f"{job.key}.gif",
                       title=f"{first['controller']} {job.params['impulse']:g} N s {job.params['direction']}")
    clip["path"] = str(Path(clip["path"]).relative_to(out_dir))
    return {job.key: clip}
