"""A simulation scenario (`config/scenarios/NAME.toml`): terrain, pushes, initial state, the
schedule of velocity commands for the controller, duration and fall detection. Units SI; world
frame x forward, y left, z up, the robot starting above the origin facing +x."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from .loader import ConfigError, check, load_section

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Terrain:
    """flat: the plane z = 0. slope: z = tan(slope) x for x > x_start (0 before).
    wavefield: z = A(x) sin(2 pi (x - x_start) / wavelength) for x > x_start, the amplitude A
    growing linearly from 0 at x_start to `amplitude` at x_start + ramp_length (Ding et al.
    2022, Fig. 1). slope and wavefield are built as a heightfield of spacing `resolution`
    covering x in [x_min, x_max], |y| <= half_width."""

    type: Literal["flat", "slope", "wavefield"]
    slope: float = field(default=0.0, metadata=check(ge=-0.5, le=0.5, unit="rad"))
    wavelength: float = field(default=2.0, metadata=check(gt=0.0, unit="m"))
    amplitude: float = field(default=0.0, metadata=check(ge=0.0, le=0.5, unit="m"))
    ramp_length: float = field(default=1.0, metadata=check(gt=0.0, unit="m"))
    x_start: float = field(default=0.5, metadata=check(unit="m"))
    x_min: float = field(default=-2.0, metadata=check(unit="m"))
    x_max: float = field(default=12.0, metadata=check(unit="m"))
    half_width: float = field(default=2.0, metadata=check(gt=0.0, unit="m"))
    resolution: float = field(default=0.05, metadata=check(gt=0.001, le=0.5, unit="m"))

    def validate(self) -> None:
        if not self.x_min < 0.0 < self.x_max:
            raise ValueError(f"the terrain must cover the start: need x_min {self.x_min} < 0 < x_max {self.x_max} m")
        if not self.x_min <= self.x_start <= self.x_max:
            raise ValueError(f"x_start {self.x_start} m must lie in [x_min, x_max]")
        if self.wavelength < 4 * self.resolution:
            raise ValueError(f"wavelength {self.wavelength} m needs at least 4 heightfield samples "
                             f"(resolution {self.resolution} m)")

    def height(self, x, y=0.0):
        """Analytic terrain height at world (x, y), m (numpy arrays accepted)."""
        import numpy as np

        x = np.asarray(x, float)
        s = np.clip(x - self.x_start, 0.0, None)
        if self.type == "flat":
            return np.zeros_like(x + np.asarray(y, float))
        if self.type == "slope":
            return math.tan(self.slope) * s + 0.0 * np.asarray(y, float)
        amplitude = self.amplitude * np.clip(s / self.ramp_length, 0.0, 1.0)
        return amplitude * np.sin(2.0 * math.pi * s / self.wavelength) + 0.0 * np.asarray(y, float)

    def amplitude_at(self, x):
        """How much terrain there is at x (m): the wave field's amplitude A(x), the slope's rise
        above the flat start, 0 for flat ground. m, numpy arrays accepted."""
        import numpy as np

        if self.type == "wavefield":
            return self.amplitude * np.clip((np.asarray(x, float) - self.x_start) / self.ramp_length, 0.0, 1.0)
        return self.height(x)

    def slope_along(self, x, y, heading, step: float = 1e-4):
        """The terrain's slope (rad, positive uphill) at (x, y) along the horizontal direction
        `heading` (rad from world x): the height's central difference over +-`step` m. At the
        slope's kink this is the mean of the two sides."""
        import numpy as np

        dx, dy = step * np.cos(heading), step * np.sin(heading)
        rise = self.height(np.asarray(x) + dx, np.asarray(y) + dy) - self.height(np.asarray(x) - dx, np.asarray(y) - dy)
        return np.arctan(rise / (2.0 * step))


@dataclass(frozen=True)
class Push:
    """An external force on a link, constant over [start, start + duration)."""

    start: float = field(metadata=check(ge=0.0, unit="s"))
    duration: float = field(metadata=check(gt=0.0, unit="s"))
    force: Vec3 = field(metadata=check(unit="N", doc="world frame"))
    link: str = "torso"
    point: Vec3 = field(default=(0.0, 0.0, 0.0), metadata=check(unit="m", doc="application point, link frame"))


@dataclass(frozen=True)
class InitialState:
    base_xy: tuple[float, float] = field(default=(0.0, 0.0), metadata=check(unit="m"))
    yaw: float = field(default=0.0, metadata=check(ge=-math.pi, le=math.pi, unit="rad"))
    height_offset: float = field(default=0.0, metadata=check(ge=0.0, le=5.0, unit="m",
                                                                doc="lift above first contact"))
    base_velocity: Vec3 = field(default=(0.0, 0.0, 0.0), metadata=check(unit="m/s", doc="world frame"))


@dataclass(frozen=True)
class VelocityStep:
    """From `time` on (until the next step) the controller is asked for this velocity."""

    time: float = field(metadata=check(ge=0.0, unit="s"))
    forward: float = field(default=0.0, metadata=check(ge=-3.0, le=3.0, unit="m/s"))
    lateral: float = field(default=0.0, metadata=check(ge=-2.0, le=2.0, unit="m/s"))
    yaw_rate: float = field(default=0.0, metadata=check(ge=-3.0, le=3.0, unit="rad/s"))


@dataclass(frozen=True)
class FallDetection:
    min_torso_height: float = field(metadata=check(gt=0.0, unit="m", doc="base above the terrain below it"))
    max_tilt: float = field(metadata=check(gt=0.0, le=math.pi, unit="rad", doc="base z axis from vertical"))


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    duration: float = field(metadata=check(gt=0.0, unit="s"))
    terrain: Terrain
    fall: FallDetection
    initial: InitialState = field(default_factory=InitialState)
    pushes: tuple[Push, ...] = field(default=(), metadata={"toml": "push"})
    velocity: tuple[VelocityStep, ...] = field(default=(), metadata={"toml": "velocity"})

    def validate(self) -> None:
        times = [step.time for step in self.velocity]
        if times != sorted(times):
            raise ValueError(f"velocity steps must be in time order (got times {times})")

    def velocity_at(self, t: float) -> VelocityStep:
        """The velocity command in force at time t, s (zero before the first step)."""
        current = VelocityStep(time=0.0)
        for step in self.velocity:
            if step.time <= t:
                current = step
        return current


def scenario_dir(config_directory: Path) -> Path:
    return Path(config_directory) / "scenarios"


def load_scenario(name_or_path: str | Path, config_directory: str | Path | None = None) -> Scenario:
    """A scenario by name (config/scenarios/NAME.toml) or by path to a TOML file."""
    from . import config_dir

    path = Path(name_or_path)
    if path.suffix != ".toml":
        path = scenario_dir(config_dir(config_directory)) / f"{name_or_path}.toml"
    if not path.exists():
        known = sorted(p.stem for p in scenario_dir(config_dir(config_directory)).glob("*.toml"))
        raise ConfigError(str(path), "(file)", f"no such scenario (known: {', '.join(known)})")
    return load_section(Scenario, path)
