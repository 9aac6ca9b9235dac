"""Configuration of the whole product, one TOML file per section in a config directory.

`load_config()` reads every section from the config directory (default: `$STEPMPC_CONFIG`, else
the shipped configuration, `stepmpc.paths.default_config_dir()`) into typed, validated dataclasses; see `loader` for the rules.
Each process loads only what it needs with `load_section(name)`.

Layers: the files of the config directory, then overrides `SECTION.KEY[.KEY...]=VALUE` (VALUE in
TOML syntax, e.g. `gait.stance_duration=0.3`, `robot.link[0].mass=9.0`, `lmpc.solver="x"`), from
the `overrides` argument or else from `$STEPMPC_SET` (a JSON list of such strings, which is how
`stepmpc --set` reaches the processes a session starts). Overridden values are validated like
the files' own.
"""

from __future__ import annotations

import json
import os
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..paths import REPO_ROOT, default_config_dir
from .loader import ConfigError, build_section, read_toml, to_plain
from .estimator import EstimatorConfig
from .gait import GaitConfig
from .hardware import HardwareConfig
from .lmpc import LmpcConfig
from .robot import RobotConfig
from .tsc import TscConfig

# section name -> (file name in the config directory, dataclass)
SECTIONS: dict[str, tuple[str, type]] = {
    "robot": ("robot.toml", RobotConfig),
    "hardware": ("hardware.toml", HardwareConfig),
    "lmpc": ("lmpc.toml", LmpcConfig),
    "tsc": ("tsc.toml", TscConfig),
    "estimator": ("estimator.toml", EstimatorConfig),
    "gait": ("gait.toml", GaitConfig),
}


def config_dir(override: str | os.PathLike | None = None) -> Path:
    """The config directory: `override`, else $STEPMPC_CONFIG, else the shipped configuration
    (the checkout's config/, or the installed package's)."""
    if override is not None:
        return Path(override)
    env = os.environ.get("STEPMPC_CONFIG")
    return Path(env) if env else default_config_dir()


OVERRIDES_ENV = "STEPMPC_SET"
_PATH_PART = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?$")


def parse_override(text: str) -> tuple[str, list[str | int], Any]:
    """`SECTION.KEY[.KEY...]=VALUE` -> (section, path of keys and list indices, value)."""
    source = f"override {text!r}"
    if "=" not in text:
        raise ConfigError(source, "(override)", "must be SECTION.KEY=VALUE")
    dotted, raw = (part.strip() for part in text.split("=", 1))
    parts = dotted.split(".")
    if len(parts) < 2 or parts[0] not in SECTIONS:
        raise ConfigError(source, dotted, f"must start with a section ({', '.join(SECTIONS)}) and name a key")
    path: list[str | int] = []
    for part in parts[1:]:
        match = _PATH_PART.match(part)
        if not match:
            raise ConfigError(source, dotted, f"bad key {part!r}")
        path.append(match.group(1))
        if match.group(2) is not None:
            path.append(int(match.group(2)))
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        raise ConfigError(source, dotted, f"value {raw!r} is not TOML (quote strings: \"text\")") from None
    return parts[0], path, value


def _apply(data: dict, path: list[str | int], value: Any, source: str) -> None:
    node: Any = data
    for position, key in enumerate(path[:-1]):
        following = path[position + 1]
        if isinstance(key, int):
            if not isinstance(node, list) or key >= len(node):
                raise ConfigError(source, str(key), "index out of range")
            node = node[key]
        else:
            node = node.setdefault(key, [] if isinstance(following, int) else {})
    last = path[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            raise ConfigError(source, str(last), "index out of range")
    node[last] = value


def active_overrides(overrides: list[str] | None = None) -> list[str]:
    """The overrides in force: `overrides`, else those of $STEPMPC_SET."""
    if overrides is not None:
        return list(overrides)
    env = os.environ.get(OVERRIDES_ENV)
    if not env:
        return []
    try:
        values = json.loads(env)
    except json.JSONDecodeError:
        raise ConfigError(f"${OVERRIDES_ENV}", "(environment)", "must be a JSON list of SECTION.KEY=VALUE") from None
    if not isinstance(values, list) or not all(isinstance(v, str) for v in values):
        raise ConfigError(f"${OVERRIDES_ENV}", "(environment)", "must be a JSON list of strings")
    return values


def load_section(name: str, directory: str | os.PathLike | None = None, overrides: list[str] | None = None) -> Any:
    """Load one named section (see SECTIONS) from the config directory, with overrides."""
    if name not in SECTIONS:
        raise ConfigError(str(config_dir(directory)), name, f"unknown section (known: {', '.join(SECTIONS)})")
    file_name, cls = SECTIONS[name]
    path = config_dir(directory) / file_name
    data = read_toml(path)
    applied = []
    for text in active_overrides(overrides):
        section, keys, value = parse_override(text)
        if section == name:
            _apply(data, keys, value, f"override {text!r}")
            applied.append(text)
    source = str(path) + (f" (with {', '.join(applied)})" if applied else "")
    return build_section(cls, data, source)


@dataclass(frozen=True)
class Config:
    """All sections, keyed by section name: `cfg["robot"]`, or `cfg.robot`."""

    sections: dict[str, Any]

    def __getitem__(self, name: str) -> Any:
        return self.sections[name]

    def __getattr__(self, name: str) -> Any:
        try:
            return self.sections[name]
        except KeyError:
            raise AttributeError(name) from None


def load_config(directory: str | os.PathLike | None = None, overrides: list[str] | None = None) -> Config:
    """Load and validate every section from the config directory, with overrides."""
    for text in active_overrides(overrides):
        parse_override(text)  # a malformed override is refused even if its section is not loaded
    return Config({name: load_section(name, directory, overrides) for name in SECTIONS})


__all__ = [
    "Config",
    "ConfigError",
    "OVERRIDES_ENV",
    "REPO_ROOT",
    "SECTIONS",
    "build_section",
    "config_dir",
    "load_config",
    "load_section",
    "read_toml",
    "to_plain",
]
