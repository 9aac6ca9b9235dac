"""The stepping strategy's interface, and the capture-point strategies behind it.

A strategy answers each walking tick with where the swing foot lands and, if it plans the whole
body's motion (the LMPC), the plan's sample for the TSC's references; it hears when a new walking
sequence starts and is closed with the controller. The Controller picks one by name once, at
construction (`controller.STEPPING`); `stepping.STRATEGIES` lists the names. Units SI; world frame
x forward, y left, z up; velocities commanded in the heading frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from stepmpc.config import Config
from stepmpc.config.gait import StrideLimit
from stepmpc.model import RobotModel

from .counters import ControllerCounters
from .gait import GaitPhase, GaitScheduler
from .geometry import StanceGeometry
from .planner import PlanSample
from .stepping import capture_point_step
from .tick import Tick


@dataclass(frozen=True)
class StepPlan:
    """A walking tick's plan: the swing sole's landing point `target` (m, world), and `sample`, the
    whole-body plan now for the TSC's references (None: the references follow the pendulum)."""

    target: np.ndarray
    sample: PlanSample | None = None


class SteppingStrategy(Protocol):
    def plan(self, tick: Tick, phase: GaitPhase, velocity_heading: np.ndarray) -> StepPlan:
        """The plan of a walking tick; `velocity_heading` the stride's (forward, lateral) velocity
        command in the heading frame, m/s."""

    def new_walking_sequence(self) -> None:
        """The robot starts walking from standing (what was planned before is void)."""

    def after_step(self) -> None:
        """The work of the last `plan` that the tick's command does not wait for
        (`Controller.after_step`)."""

    def close(self) -> None:
        """Release what the strategy holds (threads)."""


@dataclass(frozen=True)
class StrategySetup:
    """What a strategy is built from (see `controller.STEPPING`): the configuration, the robot,
    its nominal stance, the gait schedule it steps to, the counters it reports into, whether the
    LMPC solves on a worker thread, and the LMPC's shared library (None: the current build)."""

    config: Config
    model: RobotModel
    geometry: StanceGeometry
    gait: GaitScheduler
    counters: ControllerCounters
    lmpc_thread: bool
    lmpc_library: Path | None


class CapturePointStepping:
    """The capture-point step of `stepping`, placed on the estimated terrain; `stride_limit` None
    steps where the capture point asks (cp-unbounded), else clamps the step to it (cp-bounded)."""

    def __init__(self, step_width: float, stride_limit: StrideLimit | None):
        self.step_width = step_width  # m, the periodic gait's lateral offset
        self.stride_limit = stride_limit

    @classmethod
    def unbounded(cls, setup: StrategySetup) -> CapturePointStepping:
        return cls(setup.geometry.step_width, None)

    @classmethod
    def bounded(cls, setup: StrategySetup) -> CapturePointStepping:
        return cls(setup.geometry.step_width, setup.config.gait.stride_limit)

    def plan(self, tick: Tick, phase: GaitPhase, velocity_heading: np.ndarray) -> StepPlan:
        state = tick.state
        stance = state.sole[phase.stance]
        xy = capture_point_step(state.com, state.com_velocity, stance, phase.swing, phase.remaining, phase.duration,
                                velocity_heading, tick.yaw_ref, self.step_width, self.stride_limit)
        return StepPlan(tick.plane.point_at(xy))

    def new_walking_sequence(self) -> None:
        pass  # plans nothing ahead

    def after_step(self) -> None:
        pass  # nothing left after the tick

    def close(self) -> None:
        pass
