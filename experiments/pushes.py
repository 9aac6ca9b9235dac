"""Push scenarios at a chosen impulse and direction, written as scenario TOML files.

A push experiment takes a base scenario (by default `config/scenarios/push.toml`: standing, zero
velocity command, the paper's push at the top of the torso) and replaces its pushes with one of
impulse J (N s) over `duration` (s) in a horizontal direction: force J / duration (N, world frame).
The files go into the experiment's own directory, never into config/; each is loaded back with
`load_scenario`, so a generated scenario is validated like a hand-written one.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

from stepmpc.config import config_dir
from stepmpc.config.scenario import load_scenario, scenario_dir

# Unit vectors of the push directions in the world frame (the robot starts facing +x).
DIRECTIONS: dict[str, tuple[float, float]] = {
    "forward": (1.0, 0.0),
    "backward": (-1.0, 0.0),
    "left": (0.0, 1.0),
    "right": (0.0, -1.0),
}
PAPER_IMPULSE = 28.0  # N s: 140 N for 0.2 s (Ding et al. 2022, sec. IV-B)
PUSH_DURATION = 0.2   # s


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def toml_text(data: dict[str, Any]) -> str:
    """TOML of a scenario-shaped dict: scalars and arrays at the top, then tables (one level of
    nesting), then arrays of tables; keys in the dict's order (deterministic text)."""
    lines = [f"{k} = {_toml_value(v)}" for k, v in data.items() if not isinstance(v, (dict, list))
             or (isinstance(v, list) and not (v and isinstance(v[0], dict)))]
    for key, value in data.items():
        if isinstance(value, dict):
            lines += ["", f"[{key}]"] + [f"{k} = {_toml_value(v)}" for k, v in value.items()]
    for key, value in data.items():
        if isinstance(value, list) and value and isinstance(value[0], dict):
            for table in value:
                lines += ["", f"[[{key}]]"] + [f"{k} = {_toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


def base_scenario_path(base: str | Path, config_directory: str | Path | None = None) -> Path:
    """A scenario name (config/scenarios/NAME.toml) or a path, as a path to an existing file."""
    path = Path(base)
    if path.suffix != ".toml":
        path = scenario_dir(config_dir(config_directory)) / f"{base}.toml"
    load_scenario(path)  # refuses a missing or bad base scenario with a ConfigError
    return path


def push_force(impulse: float, direction: str, duration: float = PUSH_DURATION) -> list[float]:
    """World-frame force (N) of a push of `impulse` N s over `duration` s toward `direction`."""
    if direction not in DIRECTIONS:
        raise ValueError(f"unknown push direction {direction!r} (known: {', '.join(DIRECTIONS)})")
    if not impulse > 0 or not duration > 0:
        raise ValueError(f"impulse ({impulse} N s) and duration ({duration} s) must be > 0")
    ux, uy = DIRECTIONS[direction]
    magnitude = impulse / duration
    return [round(magnitude * ux, 9) + 0.0, round(magnitude * uy, 9) + 0.0, 0.0]


def write_push_scenario(path: Path, base_text: str, impulse: float, direction: str,
                        duration: float = PUSH_DURATION, sim_duration: float | None = None) -> Path:
    """Write the base scenario (its TOML text) with its first push replaced by one of `impulse`
    N s toward `direction` over `duration` s (same start, link and application point; the base
    scenario must have a push); `sim_duration` (s) replaces the scenario's duration if given."""
    data = tomllib.loads(base_text)
    pushes = data.get("push") or []
    if not pushes:
        raise ValueError(f"base scenario {data.get('name')!r} has no [[push]] to take the start, link and point from")
    push = dict(pushes[0])
    push["duration"] = duration
    push["force"] = push_force(impulse, direction, duration)
    data["push"] = [push]
    data["name"] = f"{data['name']}-{direction}-{impulse:g}Ns"
    data["description"] = (f"{data['description']} [experiment: {impulse:g} N s {direction} over {duration:g} s, "
                           f"{math.hypot(*push['force'][:2]):g} N]")
    if sim_duration is not None:
        data["duration"] = float(sim_duration)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(toml_text(data))
    load_scenario(path)  # the written file must be a valid scenario
    return path
