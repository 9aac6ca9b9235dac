"""`stepmpc experiment push-comparison`: the paper's push comparison (Ding et al. 2022, sec. IV-B,
Fig. 2). The robot stands with a zero velocity command and takes 140 N for 0.2 s (28 N s)
forward at the top of the torso, once per controller (LMPC, CP-unbounded, CP-bounded); only the
stepping strategy differs between them.

A controller that survives the paper's push is pushed again, harder, by ESCALATION steps (each
1.25x the last, up to MAX_ESCALATION times the paper's impulse), to show by how much the impulse
must grow before it falls. No controller is tuned here: the configuration is the repository's.

Writes into the output directory: results/ sessions/ scenarios/ (the campaign), table.md,
fig2.png, clips/<job>.gif and experiment.json (settings, machine, figures).
"""

from __future__ import annotations

import sys
from pathlib import Path

from .campaign import run_campaign
from .jobs import AGF_CHOICES, has_log, push_job, run_push_job, session_dir
from .manifest import markdown_table, write_manifest
from .pushes import PAPER_IMPULSE, base_scenario_path, unit_vector

ESCALATION = 1.25
MAX_ESCALATION = 3.0
TABLE_HEADERS = ["controller", "AGF", "impulse [N s]", "survived", "fall time [s]", "fall", "max |pitch| [deg]",
                 "largest step [m]", "max planned step - CoM [m]", "steps to rest", "mean step time [s]",
                 "max K (eq. 15)", "falls at [N s]"]


def escalation_impulses(impulse: float) -> list[float]:
    """The harder pushes tried on a survivor: impulse * 1.25^k up to 3x, rounded to 0.1 N s."""
    out, k = [], 1
    while ESCALATION ** k <= MAX_ESCALATION + 1e-9:
        out.append(round(impulse * ESCALATION ** k, 1))
        k += 1
    return out


def run_push_comparison(out_dir: Path, controllers: tuple[str, ...], agf: str = "on", seed: int = 0,
                        base: str = "push", sim_duration: float | None = None, escalate: bool = True,
                        clips: bool = True, processes: int | None = None, config_dir: str | None = None,
                        progress=sys.stderr, command: str | None = None, scheduler: str | None = None) -> dict:
    """Run the comparison (see module docstring) on Dask (experiments.campaign: a local cluster of
    `processes` workers, or the cluster whose scheduler is at `scheduler`); returns the figures
    written to experiment.json."""
    from stepmpc.config import active_overrides, load_config

    out_dir = Path(out_dir)
    base_path = base_scenario_path(base, config_dir)
    overrides = active_overrides()
    agf_settings = AGF_CHOICES[agf]

    def jobs_at(impulses: dict[tuple[str, str], float]):
        return [push_job(c, "forward", j, a, seed, base_path, sim_duration, config_dir, overrides)
                for (c, a), j in impulses.items()]

    cases = [(c, a) for a in agf_settings for c in controllers]
    first = {case: PAPER_IMPULSE for case in cases}
    jobs = jobs_at(first)
    cluster = dict(scheduler=scheduler, config_dir=config_dir)
    results = run_campaign(jobs, run_push_job, out_dir, processes, progress, **cluster)
    rows = {case: {"job": job.key, **results[job.key]} for case, job in zip(cases, jobs)}
    falls_at: dict[tuple[str, str], float | None] = {case: None for case in cases}
    if escalate:
        pending = [case for case in cases if rows[case].get("survived")]
        for impulse in escalation_impulses(PAPER_IMPULSE):
            if not pending:
                break
            round_jobs = jobs_at({case: impulse for case in pending})
            round_results = run_campaign(round_jobs, run_push_job, out_dir, processes, progress, **cluster)
            survivors = []
            for case, job in zip(pending, round_jobs):
                if round_results[job.key].get("survived"):
                    survivors.append(case)
                else:
                    falls_at[case] = impulse
            pending = survivors
    config = load_config(config_dir, overrides)
    figures = {"cases": [], "clips": {}}
    table_rows = []
    for (controller, agf_setting), row in rows.items():
        falls = falls_at[(controller, agf_setting)]
        escalated = escalate and row.get("survived")
        figures["cases"].append({"controller": controller, "agf": agf_setting, "impulse": PAPER_IMPULSE,
                                 "falls_at": falls, "escalated_to": (escalation_impulses(PAPER_IMPULSE)[-1]
                                                                     if escalated and falls is None else None),
                                 **row})
        falls_text = ("-" if not escalated else f"{falls:g}" if falls is not None
                      else f"> {escalation_impulses(PAPER_IMPULSE)[-1]:g}")
        table_rows.append([controller, agf_setting, PAPER_IMPULSE, row.get("survived"), row.get("fall_time"),
                           row.get("fall_reason") or row.get("end") if not row.get("survived") else None,
                           row.get("max_pitch_deg"), row.get("largest_step_m"), row.get("max_planned_step_m"),
                           row.get("steps_to_rest"), row.get("step_time_mean_s"),
                           row.get("max_gait_frequency_scale"), falls_text if "error" not in row else f"error: {row['error']}"])
    table = markdown_table(TABLE_HEADERS, table_rows)
    (out_dir / "table.md").write_text(table)
    for agf_setting in agf_settings:
        sessions = {f"{c} (AGF {agf_setting})": session_dir(out_dir, rows[(c, agf_setting)]["job"])
                    for c in controllers if has_log(out_dir, rows[(c, agf_setting)]["job"], "runtime.npz")}
        name = "fig2.png" if len(agf_settings) == 1 else f"fig2-agf{agf_setting}.png"
        from .figures import push_comparison_figure

        push_comparison_figure(sessions, config, unit_vector("forward"), out_dir / name,
                               f"Push comparison: {PAPER_IMPULSE:g} N s forward over 0.2 s, standing, AGF {agf_setting}")
        figures.setdefault("figures", []).append(name)
    if clips:
        from .clip import render_clip

        for case, row in rows.items():
            if has_log(out_dir, row["job"]):
                clip = render_clip(session_dir(out_dir, row["job"]), config, out_dir / "clips" / f"{row['job']}.gif",
                                   title=f"{case[0]} AGF {case[1]}")
                clip["path"] = str(Path(clip["path"]).relative_to(out_dir))
                figures["clips"][row["job"]] = clip
    figures["table"] = "table.md"
    settings = {"controllers": list(controllers), "agf": agf, "seed": seed, "base": str(base_path),
                "sim_duration": sim_duration, "escalate": escalate, "overrides": overrides}
    write_manifest(out_dir, "push-comparison", settings, figures, command)
    return figures
