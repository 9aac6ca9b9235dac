"""One push session as a campaign job: its parameters, its key, and the worker that runs it.

A job's parameters are plain JSON (so a job list can be shipped to another machine): controller,
push impulse (N s), direction (its label and its angle in degrees from the robot's heading,
experiments.pushes) and start time (s), the gait it is pushed in (stand, or walk at push phase k
of n over one stride), seed, AGF on/off, the base scenario (its TOML text, so a job runs the same
on a machine with the repository elsewhere), the simulated duration (s), the config directory
and the configuration overrides in force when the campaign was made. The worker writes the job's scenario TOML under `<campaign>/scenarios/`, runs `stepmpc session` into
`<campaign>/sessions/<key>/` and returns the push-recovery figures (experiments.metrics).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from .campaign import Job
from .pushes import base_push, direction_angle, direction_label, write_push_scenario

# AGF (Ding et al. 2022, eq. (15)) off: the gait frequency scale K pinned to its nominal 1.
AGF_OFF = ["gait.adaptive_frequency.k_min=1.0", "gait.adaptive_frequency.k_max=1.0"]
AGF_CHOICES = {"on": ("on",), "off": ("off",), "both": ("on", "off")}


def agf_overrides(agf: str) -> list[str]:
    """Config overrides for AGF `on` (none: the config's own) or `off`."""
    if agf not in ("on", "off"):
        raise ValueError(f"agf must be 'on' or 'off' (got {agf!r})")
    return [] if agf == "on" else list(AGF_OFF)


def job_key(controller: str, direction: str, impulse: float, agf: str, seed: int,
            phase: tuple[int, int] | None = None) -> str:
    """The job's name: standing pushes keep the names they had before walking pushes existed (so
    an older sweep directory resumes); a walking push at phase k of n adds `-walk<k>of<n>`."""
    walking = "" if phase is None else f"-walk{phase[0]}of{phase[1]}"
    return f"{controller}{walking}-{direction_label(direction)}-{impulse:g}Ns-agf{agf}-s{seed}"


def push_job(controller: str, direction: str | float, impulse: float, agf: str, seed: int, base: Path,
             sim_duration: float | None, config_dir: str | None, overrides: list[str],
             start: float | None = None, phase: tuple[int, int] | None = None) -> Job:
    """A push session job (see module docstring); `overrides` are the user's --set values;
    `start` the push's start (s, default the base scenario's); `phase` (k, n) makes it a walking
    push at phase k of n (the base scenario must walk)."""
    agf_overrides(agf)  # refuse a bad value when the job is made, not when it runs
    base_text = Path(base).read_text()
    start = float(base_push(base_text)["start"] if start is None else start)
    return Job(job_key(controller, direction, impulse, agf, seed, phase), {
        "controller": controller, "direction": direction_label(direction),
        "direction_deg": direction_angle(direction), "impulse": float(impulse), "push_time": start,
        "gait": "stand" if phase is None else "walk", "phase": None if phase is None else list(phase),
        "agf": agf, "seed": int(seed), "base_scenario": base_text, "sim_duration": sim_duration,
        "config_dir": config_dir, "overrides": list(overrides),
    })


def session_dir(out_dir: Path, key: str) -> Path:
    return Path(out_dir) / "sessions" / key


class LostLog(RuntimeError):
    """A job's session lost a log (stepmpc.app.session, `lost_logs`): its figures would lack
    what that log held."""


def require_logs(summary: dict) -> None:
    """Raise LostLog, naming on one line each log the session lost and why: the campaign stores
    that as the job's error, and a rerun of the campaign runs the job again."""
    lost = summary["lost_logs"]
    if lost:
        raise LostLog("; ".join(f"{log} lost: {why}" for log, why in lost.items()))


def has_log(out_dir: Path, key: str, name: str = "emulator.npz") -> bool:
    """Whether job `key` left a log `name` (the emulator's: what clips are drawn from)."""
    return (session_dir(out_dir, key) / name).exists()


def session_overrides(params: dict) -> list[str]:
    """A job's configuration overrides (the user's, then AGF's), put where the session's two
    processes read them: the environment, as `stepmpc --set` does. Returns them."""
    from stepmpc.config import OVERRIDES_ENV

    overrides = params["overrides"] + agf_overrides(params["agf"])
    os.environ[OVERRIDES_ENV] = json.dumps(overrides)
    return overrides


def run_push_job(job: Job, out_dir: Path) -> dict:
    """Campaign worker: run one push session, return its figures (experiments.metrics)."""
    from stepmpc.config import load_config
    from stepmpc.app.session import run_session

    from .metrics import session_metrics

    p = job.params
    overrides = session_overrides(p)
    scenario = write_push_scenario(Path(out_dir) / "scenarios" / f"{job.key}.toml", p["base_scenario"],
                                   p["impulse"], p["direction_deg"], sim_duration=p["sim_duration"],
                                   start=p["push_time"])
    directory = session_dir(out_dir, job.key)
    try:
        summary = run_session(str(scenario), p["controller"], p["seed"], directory, config_dir=p["config_dir"],
                              plots=False, progress=None)
    except RuntimeError:
        gave_up = controller_gave_up(directory)
        if gave_up is None:
            raise
        return gave_up
    require_logs(summary)
    return session_metrics(directory, load_config(p["config_dir"], overrides))


def controller_gave_up(directory: Path) -> dict | None:
    """The outcome of a session whose controller disarmed itself as unhealthy (the drives go to
    damping: the robot falls) and whose emulator, stopped early, left no log: not survived, at
    the last answered packet's time (s). None if the runtime's log does not say so."""
    import numpy as np

    path = Path(directory) / "runtime.npz"
    if not path.exists():
        return None
    with np.load(path, allow_pickle=False) as data:
        meta = json.loads(str(data["meta"]))
        if not meta.get("disarmed_unhealthy"):
            return None
        last = float(data["estimate/hw_time"][-1]) if data["estimate/hw_time"].size else None
    return {"survived": False, "fall_time": last, "end": "controller disarmed (unhealthy); no emulator log",
            "qp_failures": meta.get("qp_failures"), "qp_relaxed": meta.get("qp_relaxed"),
            "lmpc_failures": meta.get("lmpc_failures")}
