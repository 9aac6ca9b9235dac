"""Synthetic, walking-like LMPC problems (until the closed loop exists): for parity tests and
`stepmpc bench lmpc`.

A gait cycle of alternating single stances (stance time T, no flight, no double support, as the
paper assumes in sec. II-A), the CoM going forward at a commanded speed and swaying towards the
stance foot; the LMPC is called every `tick` seconds. Each problem gets seeded perturbations of
the state, the terrain slope and the foot yaw, so a sequence is randomised yet feasible.
Units SI, world frame x forward, y left, z up.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from stepmpc.model import GRAVITY
from stepmpc.lmpc_abi import LmpcParameters, foot_per_stage


@dataclass(frozen=True)
class Gait:
    speed: float = 0.3          # m/s forward
    stance_time: float = 0.3    # s per single stance (shorter than the 0.4 s horizon: one or two steps)
    step_width: float = 0.2     # m between the feet
    sway: float = 0.03          # m lateral CoM amplitude
    tick: float = 0.02          # s between LMPC calls
    slope_deg: float = 4.0      # max terrain pitch/roll perturbation
    noise: float = 1.0          # scale of the state perturbations (0: none)


def walking_problem(t: float, horizon: int, ts: float, mass: float, com_height: float, foot_lengths,
                    gait: Gait, rng: np.random.Generator) -> LmpcParameters:
    """The LMPC problem at time t (s) of the synthetic gait."""
    stance_index = int(np.floor(t / gait.stance_time))
    side = 1.0 if stance_index % 2 == 0 else -1.0       # +1: left foot in stance
    half = gait.step_width / 2.0
    step_length = gait.speed * gait.stance_time
    c_t = np.array([(stance_index + 0.5) * step_length, side * half, 0.0])
    omega = np.pi / gait.stance_time
    phase = t - stance_index * gait.stance_time
    sway_y = side * gait.sway * np.sin(omega * phase)
    x_t = np.zeros(15)
    x_t[0:3] = [gait.speed * t, sway_y, com_height]
    x_t[6:9] = [gait.speed, side * gait.sway * omega * np.cos(omega * phase), 0.0]
    x_t[12:15] = c_t
    x_t[0:12] += gait.noise * rng.normal(0.0, [0.01, 0.01, 0.005, 0.02, 0.02, 0.02,
                                              0.05, 0.05, 0.02, 0.1, 0.1, 0.1])
    u_t = np.array([0.0, 0.0, mass * GRAVITY, 0.0, 0.0, 0.0]) + gait.noise * rng.normal(0.0, [5, 5, 10, 1, 1, 0.5])

    stage_times = t + ts * np.arange(horizon)
    stances = np.floor(stage_times / gait.stance_time).astype(int)
    eta = np.r_[0.0, (np.diff(stances) > 0).astype(float)]
    ref = np.tile(x_t, (horizon, 1))
    ref[:, 0] = x_t[0] + gait.speed * ts * np.arange(1, horizon + 1)
    ref[:, 1] = 0.0
    ref[:, 2] = com_height
    ref[:, 3:6] = 0.0
    ref[:, 6] = gait.speed
    ref[:, 7:12] = 0.0
    nominal = np.array([[(stance_index + 1.5 + i) * step_length, -side * half * (-1) ** i, 0.0] for i in range(2)])

    pitch, roll = np.deg2rad(gait.slope_deg) * rng.uniform(-1.0, 1.0, 2) * min(gait.noise, 1.0)
    normal = np.array([-np.sin(pitch), np.sin(roll), 1.0])
    yaw = gait.noise * rng.normal(0.0, 0.05, 3)
    return LmpcParameters(
        x_t=x_t, u_t=u_t, x_ref=ref, eta=eta, ts=ts, plane_normal=normal, plane_offset=float(normal @ c_t),
        nominal_steps=nominal, foot_yaw=yaw,
        heel_length=float(foot_lengths[0]), toe_length=float(foot_lengths[1]))


def walking_sequence(count: int, horizon: int, ts: float, mass: float, com_height: float, foot_lengths,
                     gait: Gait = Gait(), seed: int = 0) -> list[LmpcParameters]:
    """`count` consecutive problems of the synthetic gait, one per `gait.tick`."""
    rng = np.random.default_rng(seed)
    return [walking_problem(k * gait.tick, horizon, ts, mass, com_height, foot_lengths, gait, rng)
            for k in range(count)]


def along_the_reference(problem: LmpcParameters, mass: float, rng: np.random.Generator,
                        noise: float = 1.0) -> LmpcParameters:
    """`problem` linearised per stage (the runtime's "plan" setting) about a plan-like trajectory:
    stage k about x_ref_k (x_t at k = 0) with the foot standing at stage k in c (the nominal steps
    from their scheduled stages on) and a perturbed weight wrench (N, N m), `noise` scaling the
    perturbations as in `Gait.noise`."""
    n = problem.eta.size
    x_lin = np.vstack([problem.x_t, problem.x_ref[:-1]])
    x_lin[:, 0:12] += noise * rng.normal(0.0, [0.01, 0.01, 0.005, 0.02, 0.02, 0.02,
                                               0.05, 0.05, 0.02, 0.1, 0.1, 0.1], (n, 12))
    feet = np.vstack([problem.x_t[12:15], problem.nominal_steps])
    x_lin[:, 12:15] = feet[foot_per_stage(problem.eta)]
    u_lin = (np.array([0.0, 0.0, mass * GRAVITY, 0.0, 0.0, 0.0])
             + noise * rng.normal(0.0, [5, 5, 10, 1, 1, 0.5], (n, 6)))
    return replace(problem, x_lin=x_lin, u_lin=u_lin)
