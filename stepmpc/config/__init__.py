"""Configuration of the whole product, one TOML file per section in a config directory.

`load_config()` reads every section from the config directory (default: the repository's
`config/`, or `$STEPMPC_CONFIG`) into typed, validated dataclasses; see `loader` for the rules.
Each process loads only what it needs with `load_section(name)`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .loader import ConfigError, build_section, load_section as _load_file, read_toml, to_plain
from .estimator import EstimatorConfig
from .gait import GaitConfig
from .hardware import HardwareConfig
from .lmpc import LmpcConfig
from .robot import RobotConfig
from .tsc import TscConfig

REPO_ROOT = Path(__file__).resolve().parents[2]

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
    """The config directory: `override`, else $STEPMPC_CONFIG, else the repository's config/."""
    if override is not None:
        return Path(override)
    env = os.environ.get("STEPMPC_CONFIG")
    return Path(env) if env else REPO_ROOT / "config"


def load_section(name: str, directory: str | os.PathLike | None = None) -> Any:
    """Load one named section (see SECTIONS) from the config directory."""
    if name not in SECTIONS:
        raise ConfigError(str(config_dir(directory)), name, f"unknown section (known: {', '.join(SECTIONS)})")
    file_name, cls = SECTIONS[name]
    return _load_file(cls, config_dir(directory) / file_name)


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


def load_config(directory: str | os.PathLike | None = None) -> Config:
    """Load and validate every section from the config directory."""
    return Config({name: load_section(name, directory) for name in SECTIONS})


__all__ = [
    "Config",
    "ConfigError",
    "REPO_ROOT",
    "SECTIONS",
    "build_section",
    "config_dir",
    "load_config",
    "load_section",
    "read_toml",
    "to_plain",
]
