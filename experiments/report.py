"""`stepmpc report DIR...`: one Markdown report from experiment directories.

Each directory holds an `experiment.json` (experiments.manifest) naming its experiment. The report
opens with a headline table (per controller: the paper's push, the largest impulse survived per
named direction standing, the largest survived walking in every direction of the sweep at every
push time, the largest wave amplitude walked), then a section per directory: the command that
made it, the machine and code version, its table, figures and clips, then the AGF comparison
(eq. (15) on against off) wherever both were run.

Any experiment slots in through its manifest: a section shows `figures["table"]` (a Markdown
file in its directory), `figures["figures"]` (image files) and `figures["clips"]` (key ->
{path, ...}). A wave-field experiment contributes to the headline through
`figures["largest_amplitude_m"]` ({"CONTROLLER AGF on|off": m}), and to the AGF comparison
through `figures["velocity_tracking"]` ({label: {"rms_error_mps": ...}}).
"""

from __future__ import annotations

import os
from pathlib import Path

from .manifest import fmt, markdown_table, read_manifest
from .pushes import DIRECTIONS, PAPER_IMPULSE
from .sweep import label_of

TITLES = {"push-comparison": "Push comparison (Ding et al. 2022, Fig. 2)",
          "push-sweep": "Push sweep: largest impulse survived",
          "wavefield": "Wave field (Ding et al. 2022, Fig. 1)"}


def _comparison_outcomes(manifests) -> dict[str, str]:
    """label -> text of the paper's push outcome ('survived; falls at X N s' or 'fell at t s')."""
    out = {}
    for _, manifest in manifests:
        if manifest["experiment"] != "push-comparison":
            continue
        for case in manifest["figures"]["cases"]:
            if "error" in case:
                text = "error"
            elif case["survived"]:
                extra = (f"; falls at {case['falls_at']:g} N s" if case.get("falls_at")
                         else f"; survives {case['escalated_to']:g} N s" if case.get("escalated_to") else "")
                text = "survived" + extra
            else:
                gave_up = "disarmed" in (case.get("end") or "")
                text = f"fell at {fmt(case['fall_time'])} s" + (" (controller disarmed itself)" if gave_up else "")
            out[label_of(case["controller"], case["agf"])] = text
    return out


def _comparison_step_times(manifests) -> dict[str, float | None]:
    """label -> mean touchdown-to-touchdown time (s) after the paper's push."""
    return {label_of(case["controller"], case["agf"]): case.get("step_time_mean_s")
            for _, manifest in manifests if manifest["experiment"] == "push-comparison"
            for case in manifest["figures"]["cases"]}


def _collect(manifests, experiment: str, key: str) -> dict:
    merged: dict = {}
    for _, manifest in manifests:
        if manifest["experiment"] == experiment:
            merged.update(manifest["figures"].get(key, {}))
    return merged


def _walking_everywhere(manifests) -> dict[str, float | None]:
    """label -> the largest impulse (N s) survived walking in every direction of its sweep at every
    push time (None: some direction fell at the smallest impulse)."""
    out = {}
    for _, manifest in manifests:
        if manifest["experiment"] == "push-sweep" and "walking" in manifest["figures"]:
            for label, by_direction in manifest["figures"]["walking"]["largest_survived"].items():
                values = list(by_direction.values())
                out[label] = None if None in values else min(values)
    return out


def headline(manifests) -> str:
    """The headline table: controller x (paper push, largest impulse per direction standing and in
    every direction walking, wave amplitude)."""
    outcomes = _comparison_outcomes(manifests)
    largest = _collect(manifests, "push-sweep", "largest_survived")
    walking = _walking_everywhere(manifests)
    amplitude = _collect(manifests, "wavefield", "largest_amplitude_m")
    labels = list(dict.fromkeys([*outcomes, *largest, *walking, *amplitude]))
    headers = ["controller", f"paper push ({PAPER_IMPULSE:g} N s forward)",
               *[f"largest {d} [N s]" for d in DIRECTIONS], "largest walking, every direction [N s]",
               "largest wave amplitude [m]"]
    rows = [[label, outcomes.get(label), *[largest.get(label, {}).get(d) for d in DIRECTIONS], walking.get(label),
             amplitude.get(label)] for label in labels]
    return markdown_table(headers, rows)


def agf_comparison(manifests) -> str | None:
    """AGF on vs off per controller, where both were run: survival impulses, step timing and the
    wave field's velocity tracking (when present)."""
    largest = _collect(manifests, "push-sweep", "largest_survived")
    step_time = _collect(manifests, "push-sweep", "mean_step_time_s")
    outcomes = _comparison_outcomes(manifests)
    comparison_step = _comparison_step_times(manifests)
    tracking = _collect(manifests, "wavefield", "velocity_tracking")
    controllers = sorted({label.rsplit(" AGF ", 1)[0] for label in [*largest, *outcomes, *tracking]})
    rows = []
    for controller in controllers:
        on, off = label_of(controller, "on"), label_of(controller, "off")
        if not any(on in d and off in d for d in (largest, outcomes, tracking)):
            continue
        for label in (on, off):
            rows.append([label, outcomes.get(label), comparison_step.get(label),
                         *[largest.get(label, {}).get(d) for d in DIRECTIONS], step_time.get(label),
                         tracking.get(label, {}).get("rms_error_mps")])
    if not rows:
        return None
    headers = ["controller", "paper push", "step time, paper push [s]", *[f"largest {d} [N s]" for d in DIRECTIONS],
               "step time, sweep mean [s]", "wave-field velocity RMS error [m/s]"]
    return markdown_table(headers, rows)


def _machine_text(machine: dict) -> str:
    return (f"{machine['host']} ({machine['cpu']}, {machine['cores']} cores, {machine['os']}, "
            f"Python {machine['python']})")


def _section(directory: Path, manifest: dict, report_dir: Path) -> list[str]:
    def link(name: str) -> str:
        return os.path.relpath(directory / name, report_dir)

    figures = manifest["figures"]
    lines = [f"## {TITLES.get(manifest['experiment'], manifest['experiment'])}", "",
             f"`{manifest['command']}`", "",
             f"Ran on {_machine_text(manifest['machine'])}, code version {manifest['code_version']}. Directory: `{directory}`.", ""]
    if figures.get("table") and (directory / figures["table"]).exists():
        lines += [(directory / figures["table"]).read_text().rstrip(), ""]
    for name in figures.get("figures", []):
        lines += [f"![{name}]({link(name)})", ""]
    for key, clip in figures.get("clips", {}).items():
        lines += [f"![{key}]({link(clip['path'])}) clip `{key}`: {clip['frames']} frames, "
                  f"{clip['bytes'] / 1e3:.0f} kB, rendered in {clip['render_s']:.1f} s", ""]
    errors = figures.get("errors") or [c for c in figures.get("cases", []) if "error" in c]
    if errors:
        lines += [f"{len(errors)} job(s) failed: " + "; ".join(f"{e.get('job')}: {e['error']}" for e in errors), ""]
    return lines


def write_report(dirs: list[str | Path], out: str | Path | None = None) -> Path:
    """Write the report (see module docstring); returns its path (default: REPORT.md beside the
    first directory)."""
    manifests = [(Path(d), read_manifest(Path(d))) for d in dirs]
    path = Path(out) if out else Path(dirs[0]).resolve().parent / "REPORT.md"
    report_dir = path.resolve().parent
    lines = ["# stepmpc experiments", "", "## Headline", "", headline(manifests).rstrip(), "",
             "Produced by " + "; ".join(f"`{m['command']}`" for _, m in manifests) + " on "
             + "; ".join(sorted({_machine_text(m["machine"]) for _, m in manifests})) + ".", ""]
    for directory, manifest in manifests:
        lines += _section(directory.resolve(), manifest, report_dir)
    comparison = agf_comparison(manifests)
    if comparison:
        lines += ["## Adaptive gait frequency (eq. (15)): on against off", "", comparison.rstrip(), ""]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    return path
