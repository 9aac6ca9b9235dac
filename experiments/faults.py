"""`stepmpc experiment faults`: the walk and the paper's push under each fault at graded levels.

Each fault (FAULTS) is a list of levels, mildest first, each level a list of configuration
overrides of the emulator alone (`stepmpc session --sim-set`): the link's faults
(`[hardware.faults]`, stepmpc.sim.faults), or a robot that is not the controller's model (torso
mass, link inertias, friction: model mismatch). The controller keeps the shipped configuration.
Per level two sessions per seed: `walk` (0.5 m/s for 20 s after 1 s of standing) and `push` (the
paper's 28 N s forward push while standing, Ding et al. 2022, sec. IV-B), plus the same two
without faults (`none`).

Per session: survived, the walk's mean forward velocity over the commanded window against the
command (stepmpc.app.summary, `velocity_tracking`), deadline misses (ticks whose answer did not
reach the drivers in time: lost, late, or not sent), refusals (messages the emulator refused),
watchdog trips, and what the faults did (packets lost, duplicated, reordered; commands
superseded under jitter). The goal (issue 13): with 5 % loss each way, +-1 tick of jitter, or
a 10 % heavier torso (the first level of `loss`, `jitter`, `torso_mass`) the walk holds its
speed within 10 % and the push is survived.

Writes into the output directory: results/ sessions/ (the campaign, resumable: a rerun runs only
the sessions without a result), table.md, faults.png and experiment.json (settings, machine, code
version, figures).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from .campaign import Job, run_campaign
from .jobs import require_logs, session_dir, session_overrides
from .manifest import markdown_table, write_manifest

SCENARIOS = ("walk", "push")
TRACKING_TOLERANCE = 0.10  # the goal: the walk's mean forward velocity within 10 % of the command
BURST_RATE = 0.002  # per packet: a burst starts about once a second at 500 Hz


@dataclass(frozen=True)
class Fault:
    """A fault's graded levels: `overrides(level, config)` gives the emulator's overrides;
    `label(level)` names the level in tables."""

    description: str
    levels: tuple
    label: Callable[[object], str]
    overrides: Callable[[object, object], list[str]]


def _each_way(key: str, value) -> list[str]:
    return [f"hardware.faults.sensor.{key}={value}", f"hardware.faults.command.{key}={value}"]


def _link_index(config, name: str) -> int:
    return [link.name for link in config.robot.links].index(name)


def _inertia_table(inertia, scale: float) -> str:
    """A link's inertia (robot.toml's inline table) times `scale`, as TOML."""
    return "{" + ", ".join(f"{k} = {getattr(inertia, k) * scale!r}"
                           for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")) + "}"


def _torso_mass(scale: float, config) -> list[str]:
    torso = _link_index(config, "torso")
    return [f"robot.link[{torso}].mass={config.robot.links[torso].mass * scale!r}"]


def _link_inertias(scale: float, config) -> list[str]:
    return [f"robot.link[{i}].inertia={_inertia_table(link.inertia, scale)}"
            for i, link in enumerate(config.robot.links)]


def _friction(scale: float, config) -> list[str]:
    return [f"hardware.contact.lateral_friction={config.hardware.contact.lateral_friction * scale!r}"]


def _encoder_offset(offset: float, config) -> list[str]:
    joints = ", ".join(f"{name} = {offset!r}" for name in config.robot.actuated_joint_names)
    return [f"hardware.faults.encoder_offset={{{joints}}}"]


def _percent(value: float) -> str:
    return f"{value * 100:g} %"


def _relative(scale: float) -> str:
    return f"{(scale - 1.0) * 100:+g} %"


FAULTS: dict[str, Fault] = {
    "loss": Fault("sensor and command packets lost, each way, independently", (0.05, 0.1, 0.2),
                  _percent, lambda p, _: _each_way("loss", p)),
    "burst": Fault(f"bursts of lost packets each way (a burst starts at {BURST_RATE * 100:g} % of packets)",
                   (5, 10, 25), lambda n: f"{n} ticks",
                   lambda n, _: _each_way("burst_rate", BURST_RATE) + _each_way("burst_length", n)),
    "jitter": Fault("command latency jitter, latency_ticks + U{-J..J}", (1, 2, 3), lambda j: f"+-{j} ticks",
                    lambda j, _: [f"hardware.faults.latency_jitter_ticks={j}"]),
    "duplicate_reorder": Fault("packets duplicated and reordered, each way, each with this probability",
                               (0.05, 0.2), _percent,
                               lambda p, _: _each_way("duplicate", p) + _each_way("reorder", p)),
    "gyro_bias": Fault("constant gyro bias about the IMU's x and y axes", (0.01, 0.03, 0.1),
                       lambda b: f"{b:g} rad/s", lambda b, _: [f"hardware.faults.imu_gyro_bias=[{b!r}, {b!r}, 0.0]"]),
    "imu_noise": Fault("every IMU noise and bias walk scaled", (3.0, 10.0, 30.0), lambda s: f"x{s:g}",
                       lambda s, _: [f"hardware.faults.imu_noise_scale={s!r}"]),
    "encoder_offset": Fault("every joint's measured angle offset", (0.005, 0.01, 0.02),
                            lambda o: f"{o:g} rad", _encoder_offset),
    "torque_derating": Fault("the drives' torque limits derated", (0.8, 0.6, 0.4), lambda s: f"x{s:g}",
                             lambda s, _: [f"hardware.faults.torque_limit_scale={s!r}"]),
    "torso_mass": Fault("model mismatch: the emulated torso heavier", (1.1, 1.2, 1.3), _relative, _torso_mass),
    "link_inertia": Fault("model mismatch: every emulated link's inertia scaled", (1.25, 1.5, 2.0), _relative,
                          _link_inertias),
    "friction": Fault("model mismatch: the emulated ground's friction lower", (0.7, 0.5, 0.35), _relative, _friction),
}
NO_FAULT = "none"


def fault_job(fault: str, level_index: int, scenario: str, controller: str, seed: int, config,
              config_dir: str | None, overrides: list[str]) -> Job:
    """One session: `fault` at its level `level_index` (fault `none`: level 0, no overrides)."""
    if fault == NO_FAULT:
        label, sim_overrides = "-", []
    else:
        spec = FAULTS[fault]
        level = spec.levels[level_index]
        label, sim_overrides = spec.label(level), spec.overrides(level, config)
    return Job(f"{fault}-{level_index}-{scenario}-{controller}-s{seed}", {
        "fault": fault, "level": level_index, "level_label": label, "scenario": scenario,
        "controller": controller, "seed": int(seed), "sim_overrides": sim_overrides,
        "config_dir": config_dir, "overrides": list(overrides)})


def run_fault_job(job: Job, out_dir: Path) -> dict:
    """Campaign worker: one session with the job's emulator overrides; its figures."""
    from stepmpc.app.session import run_session

    p = job.params
    session_overrides(p | {"agf": "on"})
    summary = run_session(p["scenario"], p["controller"], p["seed"], session_dir(out_dir, job.key),
                          config_dir=p["config_dir"], plots=False, progress=None, sim_overrides=p["sim_overrides"])
    require_logs(summary)
    forward = (summary.get("velocity_tracking") or {}).get("forward") or {}
    recovery = summary.get("recovery") or [{}]
    return {
        "survived": bool(summary["survived"]), "fall_time": summary.get("fall_time"),
        "forward_commanded": forward.get("commanded"), "forward_measured": forward.get("measured"),
        "deadline_misses": summary["deadline_misses"], "refusals": summary["rejected_packets"],
        "watchdog_trips": summary["watchdog_trips"], "qp_failures": summary.get("qp_failures"),
        "steps_to_rest": recovery[0].get("steps_to_rest"), "faults": summary.get("faults", {}),
        "duration_s": summary.get("duration_s"),
    }


def tracking_error(result: dict) -> float | None:
    """The walk's mean forward velocity relative to the command, (measured - commanded) / commanded."""
    measured, commanded = result.get("forward_measured"), result.get("forward_commanded")
    if measured is None or not commanded:
        return None
    return (measured - commanded) / commanded


def _mean(values: list) -> float | None:
    values = [v for v in values if v is not None]
    return float(np.mean(values)) if values else None


TABLE_HEADERS = ["fault", "level", "walk survived", "walk forward [m/s]", "vs command", "walk deadline misses",
                 "walk refusals", "walk watchdog trips", "push survived", "push steps to rest",
                 "push deadline misses", "push refusals", "walk within 10 %, push survived", "injected in the walk"]


def _cases(faults: tuple[str, ...], levels: int) -> list[tuple[str, int]]:
    return [(NO_FAULT, 0)] + [(f, i) for f in faults for i in range(min(levels, len(FAULTS[f].levels)))]


def run_faults(out_dir: Path, faults: tuple[str, ...] = tuple(FAULTS), levels: int = 3,
               seeds: tuple[int, ...] = (0,), controller: str = "lmpc", processes: int | None = None,
               config_dir: str | None = None, progress=sys.stderr, command: str | None = None,
               scheduler: str | None = None) -> dict:
    """Run the experiment (module docstring): `faults` by name, each at its first `levels`
    levels, on the local Dask cluster or the one at `scheduler` (`campaign.run_campaign`);
    returns the figures written to experiment.json."""
    from stepmpc.config import active_overrides, load_config

    unknown = [f for f in faults if f not in FAULTS]
    if unknown:
        raise ValueError(f"unknown fault {unknown[0]!r} (known: {', '.join(FAULTS)})")
    out_dir = Path(out_dir)
    overrides = active_overrides()
    config = load_config(config_dir, overrides)
    cases = _cases(faults, levels)
    jobs = {(fault, level, scenario, seed): fault_job(fault, level, scenario, controller, seed, config,
                                                      config_dir, overrides)
            for fault, level in cases for scenario in SCENARIOS for seed in seeds}
    for job in jobs.values():  # a bad override is refused before any session starts
        load_config(config_dir, overrides + job.params["sim_overrides"])
    results = run_campaign(list(jobs.values()), run_fault_job, out_dir, processes, progress=progress,
                           scheduler=scheduler, config_dir=config_dir)
    rows, figures = [], {"cases": [], "table": "table.md"}
    for fault, level in cases:
        walks = [results[jobs[(fault, level, "walk", s)].key] for s in seeds]
        pushes = [results[jobs[(fault, level, "push", s)].key] for s in seeds]
        case = _case_figures(fault, level, jobs[(fault, level, "walk", seeds[0])].params, walks, pushes)
        figures["cases"].append(case)
        rows.append(_table_row(case))
    (out_dir / "table.md").write_text(markdown_table(TABLE_HEADERS, rows))
    figures["figures"] = [faults_figure(figures["cases"], out_dir / "faults.png").name]  # as `stepmpc report` reads them
    settings = {"faults": list(faults), "levels": levels, "seeds": list(seeds), "controller": controller,
                "overrides": overrides, "tracking_tolerance": TRACKING_TOLERANCE}
    write_manifest(out_dir, "faults", settings, figures, command)
    return figures


def _fraction(results: list[dict], key: str) -> str:
    done = [r for r in results if "error" not in r]
    return f"{sum(bool(r.get(key)) for r in done)}/{len(results)}"


def _case_figures(fault: str, level: int, params: dict, walks: list[dict], pushes: list[dict]) -> dict:
    ok_walks = [r for r in walks if "error" not in r]
    ok_pushes = [r for r in pushes if "error" not in r]
    errors = [r["error"] for r in walks + pushes if "error" in r]
    tracking = [tracking_error(r) for r in ok_walks]
    goal = (not errors and all(r["survived"] for r in ok_walks + ok_pushes)
            and all(t is not None and abs(t) <= TRACKING_TOLERANCE for t in tracking))
    return {
        "fault": fault, "level": level, "level_label": params["level_label"], "sim_overrides": params["sim_overrides"],
        "walk_survived": _fraction(walks, "survived"), "push_survived": _fraction(pushes, "survived"),
        "walk_forward_mps": _mean([r.get("forward_measured") for r in ok_walks]),
        "walk_tracking_error": _mean(tracking),
        "walk_deadline_misses": _mean([r["deadline_misses"] for r in ok_walks]),
        "walk_refusals": _mean([r["refusals"] for r in ok_walks]),
        "walk_watchdog_trips": _mean([r["watchdog_trips"] for r in ok_walks]),
        "push_steps_to_rest": _mean([r.get("steps_to_rest") for r in ok_pushes]),
        "push_deadline_misses": _mean([r["deadline_misses"] for r in ok_pushes]),
        "push_refusals": _mean([r["refusals"] for r in ok_pushes]),
        "walk_faults": {kind: _mean([r["faults"].get(kind) for r in ok_walks])
                        for kind in sorted({kind for r in ok_walks for kind in r["faults"]})},
        "goal_met": goal, "errors": errors,
    }


def _count(value: float | None) -> str | None:
    """A per-session count (a mean over seeds) as a table cell."""
    return None if value is None else f"{value:.0f}" if float(value).is_integer() else f"{value:.1f}"


def _injected(faults: dict[str, float | None]) -> str:
    """What the faults did in the walk, e.g. 'sensor lost 521, command lost 498' ('-': nothing)."""
    done = [f"{kind.replace('_', ' ')} {_count(n)}" for kind, n in faults.items() if n]
    return ", ".join(done) or "-"


def _table_row(case: dict) -> list:
    error, forward = case["walk_tracking_error"], case["walk_forward_mps"]
    return [case["fault"], case["level_label"], case["walk_survived"], None if forward is None else f"{forward:.3f}",
            None if error is None else f"{error * 100:+.1f} %", _count(case["walk_deadline_misses"]),
            _count(case["walk_refusals"]), _count(case["walk_watchdog_trips"]), case["push_survived"],
            _count(case["push_steps_to_rest"]), _count(case["push_deadline_misses"]), _count(case["push_refusals"]),
            ("met" if case["goal_met"] else "missed") + (f" (error: {case['errors'][0]})" if case["errors"] else ""),
            _injected(case["walk_faults"])]


FIGURE_COLUMNS = 4  # faults side by side; more wrap to a further block of rows


def faults_figure(cases: list[dict], path: Path) -> Path:
    """One column per fault (the no-fault case as its level 0), FIGURE_COLUMNS to a block of
    three rows: the walk's forward velocity against the command's +-10 % band, survival of the
    walk and the push, deadline misses and refusals per session."""
    from stepmpc.app.plots import _pyplot

    plt = _pyplot()
    baseline = next(c for c in cases if c["fault"] == NO_FAULT)
    faults = list(dict.fromkeys(c["fault"] for c in cases if c["fault"] != NO_FAULT)) or [NO_FAULT]
    columns = min(FIGURE_COLUMNS, len(faults))
    blocks = -(-len(faults) // columns)
    fig, axes = plt.subplots(3 * blocks, columns, figsize=(3.0 * columns + 0.8, 6.2 * blocks), squeeze=False)
    for index, fault in enumerate(faults):
        block, column = divmod(index, columns)
        series = [baseline] + [c for c in cases if c["fault"] == fault and fault != NO_FAULT]
        x = np.arange(len(series))
        labels = ["none"] + [c["level_label"] for c in series[1:]]
        ax_v, ax_s, ax_m = axes[3 * block:3 * block + 3, column]
        forward = [np.nan if c["walk_forward_mps"] is None else c["walk_forward_mps"] for c in series]
        commanded = next((c["walk_forward_mps"] / (1 + c["walk_tracking_error"]) for c in series
                          if c["walk_forward_mps"] is not None and c["walk_tracking_error"] is not None), None)
        if commanded is not None:
            ax_v.axhspan(commanded * (1 - TRACKING_TOLERANCE), commanded * (1 + TRACKING_TOLERANCE), color="0.9")
            ax_v.set_ylim(commanded * (1 - 2 * TRACKING_TOLERANCE), commanded * (1 + 2 * TRACKING_TOLERANCE))
        ax_v.plot(x, forward, "o-", color="tab:blue")
        ax_v.set_title(fault, fontsize=9)
        for key, marker, colour, name in (("walk_survived", "o", "tab:blue", "walk"),
                                          ("push_survived", "s", "tab:red", "push")):
            done = [c[key].split("/") for c in series]
            ax_s.plot(x, [int(a) / int(b) for a, b in done], marker + "-", color=colour, label=name, ms=5)
        for key, style, name in (("walk_deadline_misses", "o-", "walk misses"),
                                 ("push_deadline_misses", "s-", "push misses"),
                                 ("walk_refusals", "o:", "walk refusals"),
                                 ("push_refusals", "s:", "push refusals")):
            ax_m.plot(x, [np.nan if c[key] is None else c[key] + 1 for c in series], style, label=name, ms=4)
        ax_m.set_yscale("log")
        ax_m.set_ylim(0.5, 2e4)
        ax_s.set_ylim(-0.1, 1.1)
        for ax in (ax_v, ax_s, ax_m):
            ax.set_xticks(x, labels, fontsize=7, rotation=30)
        if column == 0:
            ax_v.set_ylabel("walk: mean forward\nvelocity [m/s] (band: +-10 %)", fontsize=8)
            ax_s.set_ylabel("survived\n(fraction of seeds)", fontsize=8)
            ax_m.set_ylabel("count per session + 1", fontsize=8)
    for index in range(len(faults), columns * blocks):  # the last block's empty columns
        block, column = divmod(index, columns)
        for ax in axes[3 * block:3 * block + 3, column]:
            ax.set_visible(False)
    axes[1][0].legend(fontsize=7)
    axes[2][0].legend(fontsize=6)
    fig.suptitle("LMPC under injected faults and model mismatch, per level (lockstep)", fontsize=10)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.985))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)

