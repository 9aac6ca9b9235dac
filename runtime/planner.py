"""The LMPC as the stepping strategy: builds its problem from the estimate and the gait, keeps
the last usable plan, and samples it for the TSC between re-plans (Ding et al. 2022, sec. II).

Problem. x_t = [CoM, torso roll-pitch-yaw, CoM velocity, torso angular velocity (world; the LMPC
identifies it with Theta_dot), stance sole point c]; u_t the previous plan's wrench now (the weight
before the first plan); eta from the gait schedule with Ts = nominal_ts / K (eq. (15)); the
estimated terrain plane as eq. (9)'s P (`terrain.TerrainPlane`); the nominal steps of the footstep
regulariser from the capture-point heuristic of `stepping` (the first step; the second one stride
further), which carries the velocity command. x_ref: the horizontal CoM of the 3D linear inverted
pendulum rolled out from the estimate about the stance sole and then about the nominal steps from
their scheduled stages on, at the nominal height above the terrain plane under it; torso level at
the commanded heading. (A reference advancing straight at the commanded velocity asks the CoM to
stop its sway between the feet: the LMPC then narrowed the steps toward the CoM, and lost the
lateral balance after the push.)

Linearisation (eqs. (5)-(7), `LmpcConfig.linearisation`): "current" linearises every stage about
(x_t, u_t), as the paper; "plan" stage k about the previous usable plan read at the stage's time
(states interpolated, the wrench of the stage), its c replaced by the foot standing at stage k of
this problem's schedule eta: the stance now, then the plan's step 1 and step 2 (after a touchdown,
the plan of the stance before: its step 2, then the nominal second step). Before the first plan of a
walking sequence: x_t and the weight, the feet at the nominal steps. The lever (c - p_c) x F is
bilinear; about x_t a stage after a step turns the body with the old foot's lever
(codegen/formulation.py).

Fault handling: a solve that is not usable (iteration cap, infeasible, ...) keeps the previous
plan, read further along in time (the plan "shifted"), and is counted by the caller.
Units SI; world frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from stepmpc.config.lmpc import LmpcConfig
from stepmpc.model import GRAVITY
from stepmpc.lmpc_abi import LmpcParameters, LmpcSolution, foot_per_stage

from .lmpc import LmpcSolver
from .stepping import heading_matrix
from .terrain import TerrainPlane


@dataclass
class PlanSample:
    """The plan at one instant: CoM position, velocity (m, m/s), acceleration (m/s^2), torso
    roll-pitch-yaw Theta (rad, the LMPC's) and angular velocity (rad/s), stance wrench u (world,
    about c)."""

    com: np.ndarray
    com_velocity: np.ndarray
    com_acceleration: np.ndarray
    torso_rpy: np.ndarray
    torso_angular_velocity: np.ndarray
    wrench: np.ndarray

    @property
    def torso_rotation(self) -> np.ndarray:
        """The torso's rotation (base -> world) of `torso_rpy`; computed when read (the
        references keep the torso level and do not, every tick)."""
        return pin.rpy.rpyToMatrix(self.torso_rpy)


def lipm_reference(com, com_velocity, stance, eta, ts: float, steps, height: float):
    """Horizontal CoM positions (N, 2, m) and velocities (N, 2, m/s) at stages k = 1..N: the
    3D linear inverted pendulum of height `height` (m) rolled out from (com, com_velocity) about
    the stance sole, then about the nominal steps (2, 3) from their scheduled stages on (eta, as
    in eq. (8): the wrench of a step's stage acts at the new foot). World frame."""
    # In Python floats, component by component: the same IEEE operations, in the same order, as
    # the 2-vector formulas of the comments (numpy's elementwise ones), without numpy's overhead per
    # operation (some 60 us a re-plan with cold caches).
    omega = math.sqrt(GRAVITY / height)
    ch, sh = math.cosh(omega * ts), math.sinh(omega * ts)
    px, py = np.asarray(com, float)[:2].tolist()
    vx, vy = np.asarray(com_velocity, float)[:2].tolist()
    feet = [np.asarray(stance, float)[:2].tolist(), *(np.asarray(s, float)[:2].tolist() for s in steps)]
    foot, positions, velocities = 0, [], []
    for k in range(len(eta)):
        if eta[k] and foot < 2:
            foot += 1
        fx, fy = feet[foot]
        rx, ry = px - fx, py - fy  # r = p - foot
        # p <- foot + r cosh + v sinh / omega, v <- r omega sinh + v cosh
        px, py, vx, vy = (fx + rx * ch + vx * sh / omega, fy + ry * ch + vy * sh / omega,
                          rx * omega * sh + vx * ch, ry * omega * sh + vy * ch)
        positions.append((px, py))
        velocities.append((vx, vy))
    return np.array(positions), np.array(velocities)


class LmpcPlanner:
    def __init__(self, cfg: LmpcConfig, mass: float, heel_length: float, toe_length: float,
                 library_path: Path | None = None):
        self.cfg = cfg
        self.mass = mass
        self.heel_length = heel_length
        self.toe_length = toe_length
        self.solver = LmpcSolver(library_path, solver=cfg.solver)
        self.horizon = self.solver.horizon
        self.plan: LmpcSolution | None = None
        self.plan_time = 0.0
        self.plan_ts = cfg.nominal_ts
        self.plan_stance = np.zeros(3)
        self.cold_start = False  # the solver starts cold anyway
        self._gravity = np.array([0.0, 0.0, -GRAVITY])  # m/s^2, world

    def reset(self) -> None:
        """Forget the plan (a new walking sequence begins); the next solve starts cold."""
        self.plan = None
        self.cold_start = True

    def take_cold_start(self) -> bool:
        """Whether the next solve must start cold (once per reset)."""
        cold, self.cold_start = self.cold_start, False
        return cold

    def parameters(self, com, com_velocity, rotation, angular_velocity, stance, wrench, eta, ts: float,
                   height: float, plane: TerrainPlane, yaw_ref: float, yaw_rate: float, nominal_steps,
                   foot_yaw, now: float, plan_is_for_stance: bool) -> LmpcParameters:
        """The problem of the module docstring (arguments SI, world frame; `height` the nominal CoM
        height above the terrain `plane`, on which the new steps are placed (eq. (9));
        `nominal_steps` (2, 3) the footstep regulariser's targets; `now` (s) the state's time;
        `plan_is_for_stance` whether the plan was solved for this stance, not the one before)."""
        x_t = np.concatenate([com, pin.rpy.matrixToRpy(rotation), com_velocity, angular_velocity, stance])
        x_t[5] = yaw_ref + np.angle(np.exp(1j * (x_t[5] - yaw_ref)))  # yaw unwrapped next to the reference
        steps = np.arange(1, self.horizon + 1) * ts
        x_ref = np.zeros((self.horizon, 15))
        x_ref[:, 0:2], x_ref[:, 6:8] = lipm_reference(com, com_velocity, stance, eta, ts, nominal_steps, height)
        x_ref[:, 2] = [plane.height(x, y) + height for x, y in x_ref[:, 0:2].tolist()]
        x_ref[:, 5] = yaw_ref + yaw_rate * steps
        x_ref[:, 11] = yaw_rate
        x_ref[:, 12:15] = stance
        u_t = np.asarray(wrench, float)
        x_lin = u_lin = None
        if self.cfg.linearisation == "plan":
            x_lin, u_lin = self.plan_linearisation(x_t, u_t, eta, ts, now, nominal_steps, plan_is_for_stance)
        return LmpcParameters(x_t=x_t, u_t=u_t, x_ref=x_ref, eta=np.asarray(eta, float),
                              ts=ts, plane_normal=np.array(plane.normal), plane_offset=plane.offset,
                              nominal_steps=np.asarray(nominal_steps, float), foot_yaw=np.asarray(foot_yaw, float),
                              heel_length=self.heel_length, toe_length=self.toe_length, x_lin=x_lin, u_lin=u_lin)

    def plan_linearisation(self, x_t, u_t, eta, ts: float, now: float, nominal_steps,
                           plan_is_for_stance: bool) -> tuple[np.ndarray, np.ndarray]:
        """The "plan" linearisation points (x_lin (N, 15), u_lin (N, 6)) of the module docstring for
        stages k = 0..N-1 at times now + k ts (s), world frame; x_t and u_t (the weight before the
        first plan) where there is no plan."""
        n = self.horizon
        if self.plan is None:
            x_lin, u_lin = np.tile(x_t, (n, 1)), np.tile(u_t, (n, 1))
            feet = (x_t[12:15], nominal_steps[0], nominal_steps[1])
        else:
            tau = np.maximum(0.0, now + ts * np.arange(n) - self.plan_time) / self.plan_ts
            k = np.minimum(tau.astype(int), n - 1)
            frac = np.minimum(tau - k, 1.0)[:, None]
            x_lin = (1.0 - frac) * self.plan.x[k] + frac * self.plan.x[k + 1]
            u_lin = self.plan.u[k]
            feet = ((x_t[12:15], self.plan.step1, self.plan.step2) if plan_is_for_stance
                    else (x_t[12:15], self.plan.step2, nominal_steps[1]))
        x_lin[:, 12:15] = np.asarray(feet)[foot_per_stage(eta)]
        return x_lin, u_lin

    def solve(self, params: LmpcParameters, now: float) -> LmpcSolution:
        """Solve; a usable solution becomes the plan from time `now` (s)."""
        return self.adopt(self.solver.solve(params, self.take_cold_start()), params, now)

    def adopt(self, solution: LmpcSolution, params: LmpcParameters, now: float) -> LmpcSolution:
        """Make a usable `solution` of `params` the plan from time `now` (s): the time of the state
        it started from, also when it arrives later (`lmpc_worker`)."""
        if solution.status.usable:
            self.plan, self.plan_time, self.plan_ts = solution, now, params.ts
            self.plan_stance = params.x_t[12:15].copy()
        return solution

    def sample(self, now: float) -> PlanSample | None:
        """The plan at time `now` (s): states interpolated between stages, the wrench of the stage."""
        if self.plan is None:
            return None
        tau = max(0.0, now - self.plan_time) / self.plan_ts
        k = min(int(tau), self.horizon - 1)
        frac = min(tau - k, 1.0)
        x = (1.0 - frac) * self.plan.x[k] + frac * self.plan.x[k + 1]
        u = self.plan.u[k]
        acc = u[:3] / self.mass + self._gravity
        return PlanSample(com=x[0:3], com_velocity=x[6:9], com_acceleration=acc, torso_rpy=x[3:6],
                          torso_angular_velocity=x[9:12], wrench=u.copy())


def nominal_steps(first: np.ndarray, swing_side: str, yaw: float, velocity_heading, step_time: float,
                  step_width: float, plane: TerrainPlane) -> np.ndarray:
    """The footstep regulariser's targets (2, 3): `first` (m, world, e.g. the capture-point step)
    and the step after it, one commanded stride further and back across by the step width, both
    on the terrain `plane` (so that they satisfy eq. (9))."""
    sign = -1.0 if swing_side == "left" else 1.0  # the second step is taken by the other foot
    # `.dot`: the BLAS product of `@`, without the matmul ufunc's overhead; the heights from Python
    # floats (the same IEEE operations as from numpy's scalars)
    second = np.array(first[:2], float) + heading_matrix(yaw).dot(np.asarray(velocity_heading, float) * step_time
                                                                  + np.array([0.0, sign * step_width]))
    return np.array([[x, y, plane.height(x, y)] for x, y in (np.asarray(first, float)[:2].tolist(), second.tolist())])
