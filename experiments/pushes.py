"""Push scenarios at a chosen impulse, direction and time, written as scenario TOML files.

A push experiment takes a base scenario (by default `config/scenarios/push.toml`: standing, zero
velocity command, the paper's push at the top of the torso) and replaces its pushes with one of
impulse J (N s) over `duration` (s) in a horizontal direction: force J / duration (N, world frame),
optionally at another start time (s). A direction is a name (forward, backward, left, right) or
an angle in degrees from the robot's initial heading, counter-clockwise seen from above (0
forward, 90 left, 180 backward, 270 or -90 right); the robot's initial heading is the base
scenario's initial yaw (world +x in every scenario here). The files go into the experiment's own
directory, never into config/; each is loaded back with `load_scenario`, so a generated scenario
is validated like a hand-written one.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

from stepmpc.config import config_dir
from stepmpc.config.scenario import load_scenario, scenario_dir

# The named push directions: degrees from the robot's heading, counter-clockwise seen from above.
DIRECTIONS: dict[str, float] = {"forward": 0.0, "backward": 180.0, "left": 90.0, "right": 270.0}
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


def direction_angle(direction: str | float) -> float:
    """A push direction (a name, an angle in degrees as a number or text, or a label such as
    '45deg') as degrees in [0, 360) from the robot's heading, counter-clockwise."""
    if isinstance(direction, str):
        text = direction.strip()
        if text in DIRECTIONS:
            return DIRECTIONS[text]
        try:
            angle = float(text.removesuffix("deg"))
        except ValueError:
            raise ValueError(f"unknown push direction {direction!r}: give a name ({', '.join(DIRECTIONS)}) "
                             "or an angle in degrees (0 forward, 90 left)") from None
    else:
        angle = float(direction)
    if not math.isfinite(angle):
        raise ValueError(f"push direction {direction!r} is not a finite angle in degrees")
    # Rounded so that 360.0000000001 and -90 land on the same label as 0 and 270.
    return round(angle % 360.0, 6) % 360.0 + 0.0


def direction_label(direction: str | float) -> str:
    """The direction's name in tables and job keys: the name for the four named directions (so
    `--directions 90` and `--directions left` share their sessions), else e.g. '45deg'."""
    angle = direction_angle(direction)
    names = [name for name, named in DIRECTIONS.items() if named == angle]
    return names[0] if names else f"{angle:g}deg"


def direction_title(label: str) -> str:
    """A direction label as a table heading: 'left', '45 deg'."""
    return label if label in DIRECTIONS else f"{direction_angle(label):g} deg"


def unit_vector(direction: str | float, heading: float = 0.0) -> tuple[float, float]:
    """World-frame horizontal unit vector of `direction` for a robot facing `heading` (rad from
    world x), rounded to 1e-12 so that 90 degrees is exactly +y."""
    angle = math.radians(direction_angle(direction)) + heading
    return round(math.cos(angle), 12) + 0.0, round(math.sin(angle), 12) + 0.0


def push_force(impulse: float, direction: str | float, duration: float = PUSH_DURATION,
               heading: float = 0.0) -> list[float]:
    """World-frame force (N) of a horizontal push of `impulse` N s over `duration` s toward
    `direction` (see `direction_angle`) of a robot facing `heading` (rad from world x)."""
    ux, uy = unit_vector(direction, heading)
    if not impulse > 0 or not duration > 0:
        raise ValueError(f"impulse ({impulse} N s) and duration ({duration} s) must be > 0")
    magnitude = impulse / duration
    return [round(magnitude * ux, 9) + 0.0, round(magnitude * uy, 9) + 0.0, 0.0]


def base_push(base_text: str) -> dict[str, Any]:
    """The first [[push]] of a base scenario's TOML text: what a push experiment takes its start,
    link and application point from."""
    data = tomllib.loads(base_text)
    pushes = data.get("push") or []
    if not pushes:
        raise ValueError(f"base scenario {data.get('name')!r} has no [[push]] to take the start, link and point from")
    return dict(pushes[0])


def write_push_scenario(path: Path, base_text: str, impulse: float, direction: str | float,
                        duration: float = PUSH_DURATION, sim_duration: float | None = None,
                        start: float | None = None) -> Path:
    """Write the base scenario (its TOML text) with its first push replaced by one of `impulse`
    N s toward `direction` over `duration` s (same link and application point; the base scenario
    must have a push), starting at `start` s (default: the base push's start); `sim_duration` (s)
    replaces the scenario's duration if given."""
    data = tomllib.loads(base_text)
    push = base_push(base_text)
    if start is not None:
        push["start"] = float(start)
    push["duration"] = duration
    push["force"] = push_force(impulse, direction, duration, heading=data.get("initial", {}).get("yaw", 0.0))
    label = direction_label(direction)
    data["push"] = [push]
    data["name"] = f"{data['name']}-{label}-{impulse:g}Ns"
    data["description"] = (f"{data['description']} [experiment: {impulse:g} N s {label} over {duration:g} s "
                           f"from t = {push['start']:g} s, {math.hypot(*push['force'][:2]):g} N]")
    if sim_duration is not None:
        data["duration"] = float(sim_duration)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(toml_text(data))
    load_scenario(path)  # the written file must be a valid scenario
    return path
