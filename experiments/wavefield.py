"""`stepmpc experiment wavefield`: the wave field of Ding et al. 2022 (sec. IV-C, Fig. 1 and 3).

The robot walks forward at the scenario's command (config/scenarios/wavefield.toml: 0.4 m/s over
a sine terrain along x, wavelength 2 m, amplitude growing from 0 to 5 cm) without being given
the terrain: the runtime estimates the slope at each touchdown from proprioception
(`stepmpc.runtime.terrain`). One session per controller and AGF setting (eq. (15) on or off), a
campaign job on Dask like the push experiments.

Per session: survived, fall time, the largest terrain amplitude crossed (the amplitude at the
farthest x the CoM reached), the slope estimate's error against the true terrain at each
touchdown (RMS and max, degrees), the mean forward velocity and the RMS error of the
stride-averaged forward velocity against the command (m/s), and the mean swing time (s).

Writes into the output directory: results/ sessions/ (the campaign), table.md, one Fig. 3-style
figure per session (`terrain-<job>.png`, from the session's plots), clips/<job>.gif and
experiment.json, whose figures carry `largest_amplitude_m` and `velocity_tracking` for the
report's headline and AGF comparison (experiments.report).
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import numpy as np

from .campaign import Job, run_campaign
from .jobs import AGF_CHOICES, agf_overrides, has_log, require_logs, session_dir, session_overrides
from .manifest import markdown_table, write_manifest

TABLE_HEADERS = ["controller", "AGF", "survived", "fall time [s]", "largest amplitude crossed [m]",
                 "slope error RMS [deg]", "slope error max [deg]", "touchdowns", "mean forward velocity [m/s]",
                 "velocity RMS error [m/s]", "mean swing time [s]"]
SESSION_FIGURE = "terrain.png"  # the session's Fig. 3-style plot (stepmpc.app.plots)


def wavefield_job(controller: str, agf: str, seed: int, scenario: str, sim_duration: float | None,
                  config_dir: str | None, overrides: list[str]) -> Job:
    """One wave-field session: `scenario` a name or path (see `stepmpc session --scenario`)."""
    agf_overrides(agf)  # refuse a bad value when the job is made
    return Job(f"{controller}-agf{agf}-s{seed}", {
        "controller": controller, "agf": agf, "seed": int(seed), "scenario": scenario,
        "sim_duration": sim_duration, "config_dir": config_dir, "overrides": list(overrides)})


def stride_velocity_error(time: np.ndarray, com: np.ndarray, commanded: np.ndarray, heading: float,
                          stride_s: float, window: np.ndarray) -> float | None:
    """RMS (m/s) over the ticks of `window` of the forward velocity averaged over one stride
    (`stride_s` s: two steps, so that the step-to-step sway cancels) against the commanded
    forward velocity; forward is the horizontal direction `heading` (rad). None if the window
    holds no full stride. time (s), com (n, 3) m, commanded (n,) m/s."""
    direction = np.array([np.cos(heading), np.sin(heading)])
    forward = com[:, :2] @ direction
    rows = np.flatnonzero(window & (time >= time[0] + stride_s))
    if rows.size == 0:
        return None
    back = np.searchsorted(time, time[rows] - stride_s)
    velocity = (forward[rows] - forward[back]) / (time[rows] - time[back])
    return float(np.sqrt(np.mean((velocity - commanded[rows]) ** 2)))


def run_wavefield_job(job: Job, out_dir: Path) -> dict:
    """Campaign worker: run one wave-field session, return its figures (module docstring)."""
    from stepmpc.config import load_config
    from stepmpc.app.session import run_session
    from stepmpc.app.session_mcap import read_session
    from stepmpc.model import yaw_of
    from stepmpc.app.summary import forward_window, quat_to_matrix, swings

    p = job.params
    overrides = session_overrides(p)
    directory = session_dir(out_dir, job.key)
    summary = run_session(p["scenario"], p["controller"], p["seed"], directory, config_dir=p["config_dir"],
                          duration=p["sim_duration"], progress=None)
    require_logs(summary)
    config = load_config(p["config_dir"], overrides)
    log = read_session(directory).emulator
    truth = log["truth"]
    time = truth["hw_time"]
    commanded = log.streams.get("velocity", {}).get("forward", np.zeros_like(time))
    window = forward_window(time, commanded)
    heading = float(yaw_of(quat_to_matrix(truth["base_quat_xyzw"][:1]))[0])
    swing_times = [s for _, _, s in swings(time, truth["contact"])]
    terrain = summary.get("terrain", {})
    return {
        "survived": summary["survived"], "fall_time": summary["fall_time"], "end": summary.get("end"),
        "largest_amplitude_crossed_m": terrain.get("largest_amplitude_crossed_m"),
        "slope_error_deg": terrain.get("slope_error_deg", {"rms": None, "max": None}),
        "terrain_touchdowns": terrain.get("touchdowns"),
        "mean_forward_velocity": summary["mean_forward_velocity"],
        "commanded_forward_velocity": summary["commanded_forward_velocity"],
        "velocity_rms_error_mps": stride_velocity_error(time, truth["com_position"], commanded, heading,
                                                        2.0 * config.gait.stance_duration, window),
        "swing_time_mean_s": float(np.mean(swing_times)) if swing_times else None,
        "qp_failures": summary["qp_failures"], "lmpc_failures": summary["lmpc_failures"],
        "realtime_factor": summary["realtime_factor"],
    }


def run_wavefield(out_dir: Path, controllers: tuple[str, ...], agf: str = "on", seed: int = 0,
                  scenario: str = "wavefield", sim_duration: float | None = None, clips: bool = True,
                  processes: int | None = None, config_dir: str | None = None, progress=sys.stderr,
                  command: str | None = None, scheduler: str | None = None) -> dict:
    """Run the experiment (see module docstring) on Dask (experiments.campaign: a local cluster of
    `processes` workers, or the cluster whose scheduler is at `scheduler`); returns the figures
    written to experiment.json."""
    from stepmpc.config import active_overrides, load_config
    from stepmpc.config.scenario import load_scenario

    from .sweep import label_of

    out_dir = Path(out_dir)
    terrain = load_scenario(scenario, config_dir).terrain  # a bad scenario is refused before any session
    overrides = active_overrides()
    cases = [(c, a) for a in AGF_CHOICES[agf] for c in controllers]
    jobs = [wavefield_job(c, a, seed, scenario, sim_duration, config_dir, overrides) for c, a in cases]
    results = run_campaign(jobs, run_wavefield_job, out_dir, processes, progress, scheduler=scheduler,
                           config_dir=config_dir)
    config = load_config(config_dir, overrides)
    figures: dict = {"cases": [], "figures": [], "clips": {}, "largest_amplitude_m": {}, "velocity_tracking": {}}
    rows = []
    for (controller, agf_setting), job in zip(cases, jobs):
        result = results[job.key]
        label = label_of(controller, agf_setting)
        figures["cases"].append({"job": job.key, "controller": controller, "agf": agf_setting, **result})
        if "error" in result:
            rows.append([controller, agf_setting, f"error: {result['error']}", *[None] * (len(TABLE_HEADERS) - 3)])
            continue
        figures["largest_amplitude_m"][label] = result["largest_amplitude_crossed_m"]
        figures["velocity_tracking"][label] = {"rms_error_mps": result["velocity_rms_error_mps"]}
        slope = result["slope_error_deg"]
        rows.append([controller, agf_setting, result["survived"], result["fall_time"],
                     result["largest_amplitude_crossed_m"], slope["rms"], slope["max"], result["terrain_touchdowns"],
                     result["mean_forward_velocity"], result["velocity_rms_error_mps"], result["swing_time_mean_s"]])
        session_figure = session_dir(out_dir, job.key) / SESSION_FIGURE
        if session_figure.exists():
            name = f"terrain-{job.key}.png"
            shutil.copyfile(session_figure, out_dir / name)
            figures["figures"].append(name)
        if clips and has_log(out_dir, job.key):
            from .clip import render_clip

            clip = render_clip(session_dir(out_dir, job.key), config, out_dir / "clips" / f"{job.key}.gif",
                               terrain=terrain, title=label)
            clip["path"] = str(Path(clip["path"]).relative_to(out_dir))
            figures["clips"][job.key] = clip
    (out_dir / "table.md").write_text(markdown_table(TABLE_HEADERS, rows))
    figures["table"] = "table.md"
    settings = {"controllers": list(controllers), "agf": agf, "seed": seed, "scenario": scenario,
                "sim_duration": sim_duration, "overrides": overrides}
    write_manifest(out_dir, "wavefield", settings, figures, command)
    return figures
