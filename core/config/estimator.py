"""State estimator settings (`config/estimator.toml`): noise levels of the base Kalman filter and
the joint-velocity filter, and when a new stance foot gives the terrain plane (runtime/terrain.py).
Units SI."""

from __future__ import annotations

from dataclasses import dataclass, field

from .loader import check


@dataclass(frozen=True)
class EstimatorConfig:
    joint_velocity_cutoff: float = field(metadata=check(gt=0.0, le=500.0, unit="Hz",
                                                        doc="first-order low-pass on encoder velocities"))
    acceleration_std: float = field(metadata=check(gt=0.0, unit="m/s^2/sqrt(Hz)", doc="IMU input noise"))
    position_process_std: float = field(metadata=check(gt=0.0, unit="m/sqrt(s)"))
    stance_foot_std: float = field(metadata=check(gt=0.0, unit="m/sqrt(s)", doc="drift of a stance sole"))
    swing_foot_std: float = field(metadata=check(gt=0.0, unit="m/sqrt(s)", doc="a swing sole moves freely"))
    kinematics_std: float = field(metadata=check(gt=0.0, unit="m", doc="leg kinematics, sole vs base"))
    velocity_std: float = field(metadata=check(gt=0.0, unit="m/s", doc="stance leg velocity measurement"))
    touchdown_settle_time: float = field(metadata=check(ge=0.0, le=0.2, unit="s",
                                                        doc="a new stance foot measures only after this"))
    terrain_settle_time: float = field(metadata=check(ge=0.0, le=0.2, unit="s",
                                                      doc="a new stance foot gives the terrain plane after this"))
    terrain_max_slope: float = field(metadata=check(gt=0.0, lt=1.0472, unit="rad",
                                     doc="a steeper estimate is not terrain (a foot not flat): the plane is kept"))

    def validate(self) -> None:
        if self.swing_foot_std <= self.stance_foot_std:
            raise ValueError(f"swing_foot_std {self.swing_foot_std} must exceed stance_foot_std "
                             f"{self.stance_foot_std}: a swing foot moves, a stance foot does not")
