"""The LMPC as the stepping strategy (Ding et al. 2022, sec. II-III): when to re-plan, the solve
inside the tick or on the worker thread (`lmpc_worker`), and the plan's step and sample.

It re-plans every lmpc_period and at every touchdown. Until the first usable plan for the current
stance the capture-point step (unbounded) stands in, and it is always the footstep regulariser's
first nominal step. The plan's step is clamped to the stride limit: the SRB model knows no legs.
A new walking sequence forgets the plan (the next one linearises about the weight and starts
cold) and drops a solve still running for the sequence that ended. Units SI; world frame.

On the worker thread, the tick that re-plans only decides to: the problem is built from that
tick's state and handed to the worker in `after_step`, once the tick's command is out (its
command samples the current plan either way, and the new one is adopted at a later tick); a
caller that never calls `after_step` gets it at the start of the next tick's
`Controller.step` first, from the same state: the same problem either way.
"""

from __future__ import annotations

import time

import numpy as np

from stepmpc.config.gait import GaitConfig
from stepmpc.lmpc_abi import LmpcParameters, LmpcSolution
from stepmpc.model import GRAVITY, yaw_of

from .counters import ControllerCounters
from .gait import GaitPhase, GaitScheduler
from .geometry import StanceGeometry
from .lmpc_worker import PlanWorker
from .planner import LmpcPlanner, PlanSample, nominal_steps
from .stepping import clamp_stride, heading_matrix
from .strategy import CapturePointStepping, StepPlan, StrategySetup
from .tick import Tick


class LmpcStepping:
    """`planner` solves inside the tick, or on `worker` when given (realtime: the plan is adopted
    when it arrives); `gait` gives the step schedule eta; solve times and unusable solves go to
    `counters`."""

    def __init__(self, planner: LmpcPlanner, worker: PlanWorker | None, gait: GaitScheduler, gait_cfg: GaitConfig,
                 geometry: StanceGeometry, mass: float, counters: ControllerCounters):
        self.planner = planner
        self._worker = worker
        self.gait = gait
        self.gait_cfg = gait_cfg
        self.geometry = geometry
        self.mass = mass  # kg
        self.counters = counters
        self._capture_point = CapturePointStepping(geometry.step_width, None)
        self._walk_sequence = 0  # counts walking sequences: a plan solved for an ended one is dropped
        self._planned_stance: str | None = None  # the stance foot of the current plan
        self._last_plan_time = -np.inf
        # The re-plan decided by a tick and not yet handed to the worker (module text): the tick's
        # inputs, its gait schedule eta and its walking sequence.
        self._replan: tuple[Tick, GaitPhase, np.ndarray, np.ndarray, int] | None = None

    @classmethod
    def build(cls, setup: StrategySetup) -> LmpcStepping:
        foot = setup.config.robot.foot
        mass = setup.model.total_mass
        planner = LmpcPlanner(setup.config.lmpc, mass, foot.heel_length, foot.toe_length, setup.lmpc_library)
        worker = PlanWorker(planner.solver) if setup.lmpc_thread else None
        return cls(planner, worker, setup.gait, setup.config.gait, setup.geometry, mass, setup.counters)

    def close(self) -> None:
        """Stop the worker thread, if any."""
        if self._worker is not None:
            self._worker.close()

    def new_walking_sequence(self) -> None:
        # Linearise about the weight, not the last plan's end.
        self.planner.reset()
        self._planned_stance = None
        self._walk_sequence += 1

    def after_step(self) -> None:
        """Hand the worker the re-plan this tick decided, if any (module text)."""
        if self._replan is None:
            return
        (tick, phase, velocity_heading, eta, sequence), self._replan = self._replan, None
        self._worker.submit(self._parameters(tick, phase, velocity_heading, eta), (tick.time, phase.stance, sequence),
                            self.planner.take_cold_start())

    def plan(self, tick: Tick, phase: GaitPhase, velocity_heading: np.ndarray) -> StepPlan:
        sample = self._sample(tick, phase, velocity_heading)
        if sample is None:  # the capture-point step until the stance has a plan
            return self._capture_point.plan(tick, phase, velocity_heading)
        # The SRB model knows no legs: a step across the stance foot is clamped back (the stride
        # limit's lateral_min), as are steps beyond the stride limit.
        stance_xy, rot = tick.state.sole[phase.stance][:2], heading_matrix(tick.yaw_ref)
        # `.dot`: the BLAS products of `@`, without the matmul ufunc's overhead (per tick)
        step = clamp_stride(rot.T.dot(self.planner.plan.step1[:2] - stance_xy), phase.swing,
                            self.gait_cfg.stride_limit)
        return StepPlan(tick.plane.point_at(stance_xy + rot.dot(step)), sample)

    def _linearisation_wrench(self, now: float) -> np.ndarray:
        """u_t of eqs. (5)-(7) (N, N m; world, about the stance sole): the last plan's wrench now,
        or the weight on the sole before the first plan. Not the TSC's last wrench: at a touchdown
        that is the swing foot's zero, and linearising the SRB's (c - p_c) x F about F = 0 drops
        the pendulum's coupling of CoM and torso rotation from the whole plan."""
        sample = self.planner.sample(now)
        if sample is not None:
            return sample.wrench
        return np.array([0.0, 0.0, self.mass * GRAVITY, 0.0, 0.0, 0.0])

    def _sample(self, tick: Tick, phase: GaitPhase, velocity_heading: np.ndarray) -> PlanSample | None:
        """Re-plan when due; the plan's sample now (None: no plan for this stance yet). With the
        worker thread, a plan is adopted when its solve finishes, as the plan from its state's time."""
        now = tick.time
        if self._worker is not None:
            finished = self._worker.poll()
            if finished is not None:
                state_time, stance, sequence = finished.tag
                self.counters.lmpc_solve_us.append(finished.solve_us)
                self.counters.lmpc_c_us.append(1e6 * finished.solution.solve_time_s)
                self.counters.lmpc_solve_at.append(state_time)
                if sequence == self._walk_sequence:  # else: solved for a walk that has ended, not a plan
                    self._took_plan(self.planner.adopt(finished.solution, finished.params, state_time), stance)
        due = now - self._last_plan_time >= self.gait_cfg.lmpc_period - 1e-9
        if (due or self._planned_stance != phase.stance) and (self._worker is None or self._worker.idle):
            self._last_plan_time = now
            eta = self.gait.eta(self.planner.horizon, self.planner.cfg.nominal_ts / tick.k)  # the gait's schedule now
            if self._worker is not None:
                self._replan = (tick, phase, velocity_heading, eta, self._walk_sequence)
            else:
                params = self._parameters(tick, phase, velocity_heading, eta)
                start = time.perf_counter_ns()
                solution = self.planner.solve(params, now)
                self.counters.lmpc_solve_us.append((time.perf_counter_ns() - start) * 1e-3)
                self.counters.lmpc_c_us.append(1e6 * solution.solve_time_s)
                self.counters.lmpc_solve_at.append(now)
                self._took_plan(solution, phase.stance)
        if self._planned_stance != phase.stance:
            return None
        return self.planner.sample(now)

    def _parameters(self, tick: Tick, phase: GaitPhase, velocity_heading: np.ndarray,
                    eta: np.ndarray) -> LmpcParameters:
        """The LMPC problem from a re-planning tick's state and the gait's schedule `eta` then
        (`LmpcPlanner.parameters`)."""
        planner, state, command, now = self.planner, tick.state, tick.command, tick.time
        ts = planner.cfg.nominal_ts / tick.k
        first_yaw = tick.yaw_ref + command.yaw_rate * phase.remaining
        sole_yaw = float(yaw_of(state.sole_rotation[phase.stance]))
        # The footstep regulariser's first step: the capture-point step (computed only when planning).
        nominal_step = self._capture_point.plan(tick, phase, velocity_heading).target
        return planner.parameters(
            state.com, state.com_velocity, state.rotation, state.angular_velocity, state.sole[phase.stance],
            self._linearisation_wrench(now), eta, ts,
            self.geometry.com_height, tick.plane, tick.yaw_ref, command.yaw_rate,
            nominal_steps(nominal_step, phase.swing, first_yaw, velocity_heading, phase.duration,
                          self.geometry.step_width, tick.plane),
            [sole_yaw, first_yaw, first_yaw + command.yaw_rate * phase.duration],
            now, self._planned_stance == phase.stance)

    def _took_plan(self, solution: LmpcSolution, stance: str) -> None:
        """After the planner adopted (or refused) a finished solve: a usable one is the plan for
        `stance`; one that is not is counted."""
        if solution.status.usable:
            self._planned_stance = stance
        else:
            self.counters.lmpc_failures += 1
