"""Gait settings (`config/gait.toml`): step timing, swing foot, standing and its transitions,
adaptive gait frequency (Ding et al. 2022, eq. (15)) and the capture-point stepping limits.
Units SI; step offsets are in the heading frame (x along the torso's yaw, y to its left), from
the stance foot's sole point to the swing foot's target."""

from __future__ import annotations

from dataclasses import dataclass, field

from .loader import check


@dataclass(frozen=True)
class StrideLimit:
    """Kinematic limit of a step, heading frame, from the stance sole to the new sole (m). The
    lateral bounds are for a left step; a right step mirrors them."""

    forward: float = field(metadata=check(gt=0.0, le=1.0, unit="m", doc="|dx| limit"))
    lateral_min: float = field(metadata=check(gt=0.0, unit="m", doc="least sideways distance (no crossing)"))
    lateral_max: float = field(metadata=check(gt=0.0, le=1.0, unit="m"))

    def validate(self) -> None:
        if self.lateral_min >= self.lateral_max:
            raise ValueError(f"lateral_min {self.lateral_min} m must be below lateral_max {self.lateral_max} m")


@dataclass(frozen=True)
class AdaptiveFrequency:
    """Eq. (15): dK/dt = c_k (1 - K) + c_acc |pdd_c|^2 - c_momentum |k_G|^2, rate and range bounded."""

    c_k: float = field(metadata=check(ge=0.0, unit="1/s"))
    c_acc: float = field(metadata=check(ge=0.0, unit="s^3/m^2", doc="0 disables the push heuristic"))
    c_momentum: float = field(metadata=check(ge=0.0, unit="1/(s (N m s)^2)"))
    k_min: float = field(metadata=check(gt=0.0, le=1.0, doc="K's range holds the nominal K = 1"))
    k_max: float = field(metadata=check(ge=1.0, le=3.0))
    rate_min: float = field(metadata=check(le=0.0, unit="1/s"))
    rate_max: float = field(metadata=check(ge=0.0, unit="1/s"))


@dataclass(frozen=True)
class GaitConfig:
    stance_duration: float = field(metadata=check(gt=0.1, le=1.5, unit="s", doc="one step at K = 1"))
    reactive_step_duration: float = field(metadata=check(gt=0.05, le=1.5, unit="s",
                                                      doc="a step forced by a push from standing, at most"))
    reactive_step_min_duration: float = field(metadata=check(gt=0.05, le=1.5, unit="s",
                                                          doc="a step forced by a push, at least"))
    capture_timed_steps: bool = field(metadata=check(
        doc="time every walking step by the capture point's reach, as the reactive step (false: the paper's "
            "stance_duration / K)"))
    swing_height: float = field(metadata=check(gt=0.0, le=0.3, unit="m", doc="swing clearance above the line"))
    touchdown_height: float = field(metadata=check(gt=0.0, le=0.05, unit="m",
                                                   doc="a late-swing sole this low counts as landed"))
    touchdown_stall_speed: float = field(metadata=check(gt=0.0, le=1.0, unit="m/s",
                                                        doc="a swing foot held above its target descends slower"))
    early_touchdown_phase: float = field(metadata=check(gt=0.0, lt=1.0, doc="earliest phase a touchdown counts"))
    late_touchdown_time: float = field(metadata=check(ge=0.0, le=0.5, unit="s",
                                                      doc="swing extended at most this long waiting for contact"))
    descent_speed: float = field(metadata=check(gt=0.0, unit="m/s", doc="sole lowering while extended"))
    walk_speed_threshold: float = field(metadata=check(gt=0.0, unit="m/s", doc="a command this large starts walking"))
    capture_margin: float = field(metadata=check(ge=0.0, unit="m", doc="capture point this far outside the feet starts stepping"))
    rest_speed: float = field(metadata=check(gt=0.0, unit="m/s", doc="CoM speed under which walking may stop"))
    stop_stagger: float = field(metadata=check(gt=0.0, le=0.2, unit="m",
                                               doc="walking stops only with the feet at most this far apart fore-aft"))
    velocity_trim_gain: float = field(metadata=check(ge=0.0, le=1.0,
                                                     doc="per step, share of the velocity error added to the stride command"))
    velocity_trim_max: float = field(metadata=check(ge=0.0, le=1.0, unit="m/s"))
    velocity_trim_error_max: float = field(metadata=check(gt=0.0, unit="m/s",
                                                          doc="a stride further off its command is not integrated"))
    lmpc_period: float = field(metadata=check(gt=0.0, le=0.1, unit="s", doc="LMPC re-plan period"))
    com_height_cap: float = field(metadata=check(
        ge=0.0, unit="m", doc="the TSC's CoM height reference at most this far above the nominal "
            "(a height the legs cannot reach, e.g. 1.0 m: the plan's)"))
    recovery_com_height_cap: float = field(metadata=check(
        ge=0.0, unit="m", doc="com_height_cap in the first recovery_com_height_steps steps of a push recovery "
            "from standing (no walking command); 1.0 m: com_height_cap's"))
    recovery_com_height_steps: int = field(metadata=check(
        ge=0, doc="how many steps of a push recovery from standing recovery_com_height_cap holds for, the "
            "reactive step first (0: none)"))
    stride_limit: StrideLimit
    adaptive_frequency: AdaptiveFrequency

    def validate(self) -> None:
        if self.reactive_step_min_duration > self.reactive_step_duration:
            raise ValueError(f"reactive_step_min_duration {self.reactive_step_min_duration} s must not exceed "
                             f"reactive_step_duration {self.reactive_step_duration} s")
        if self.reactive_step_duration > self.stance_duration:
            raise ValueError(f"reactive_step_duration {self.reactive_step_duration} s must not exceed stance_duration "
                             f"{self.stance_duration} s")
