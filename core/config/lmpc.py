"""LMPC settings (`config/lmpc.toml`): horizon, weights, contact and reachability limits, and the
OSQP settings baked into the generated solver (Ding et al. 2022, sec. II).

Everything here is codegen-time (changing a value makes `stepmpc codegen --check` fail until the
C is regenerated) except the fields of RUNTIME_FIELDS, which the runtime reads. Runtime quantities (state, reference, gait schedule, Ts, terrain plane, nominal
steps, foot yaw and lengths) are parameters of the generated solver, not config.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from .loader import check

N_STATE = 15  # x = [p_c, Theta, p_c_dot, Theta_dot, c], Ding et al. 2022, eq. (3)
N_INPUT = 6   # u = [F, m]
RUNTIME_FIELDS = ("linearisation", "solver")  # read by the runtime, not by codegen (not in the codegen input hash)


@dataclass(frozen=True)
class LmpcWeights:
    """Diagonal cost weights (Ding et al. 2022, eq. (1) stage and terminal costs)."""

    state: tuple[float, ...] = field(metadata=check(ge=0.0, length=N_STATE,
                                                    doc="per state component, on (x_k - x_ref_k)^2, k=1..N-1"))
    terminal: tuple[float, ...] = field(metadata=check(ge=0.0, length=N_STATE, doc="on (x_N - x_ref_N)^2"))
    input: tuple[float, ...] = field(metadata=check(gt=0.0, length=N_INPUT,
                                                    doc="on (u_k - u_gravity)^2, u in N and N m"))
    footstep: tuple[float, float, float] = field(metadata=check(gt=0.0, unit="1/m^2",
                                                                doc="e_c: new step minus nominal step, world x/y/z"))


@dataclass(frozen=True)
class OsqpSettings:
    """Settings of the generated OSQP solver (fixed at codegen: OSQP's embedded mode stores them)."""

    rho: float = field(metadata=check(gt=0.0))
    sigma: float = field(metadata=check(gt=0.0))
    alpha: float = field(metadata=check(gt=0.0, lt=2.0))
    eps_abs: float = field(metadata=check(gt=0.0))
    eps_rel: float = field(metadata=check(ge=0.0))
    eps_prim_inf: float = field(metadata=check(gt=0.0))
    eps_dual_inf: float = field(metadata=check(gt=0.0))
    max_iter: int = field(metadata=check(ge=1))
    check_termination: int = field(metadata=check(ge=1, doc="check convergence every this many iterations"))
    scaling: int = field(metadata=check(ge=0, doc="Ruiz iterations, applied once at codegen (OSQP's own off)"))
    adaptive_rho: bool
    adaptive_rho_interval: int = field(metadata=check(ge=1))
    warm_starting: bool


@dataclass(frozen=True)
class LmpcConfig:
    horizon: int = field(metadata=check(ge=1, doc="N, prediction steps"))
    nominal_ts: float = field(metadata=check(gt=0.0, le=0.5, unit="s", doc="nominal prediction step Ts"))
    n_leg_extension: int = field(metadata=check(ge=0, doc="N_le, stages with eq. (11)"))
    friction: float = field(metadata=check(gt=0.0, unit="-", doc="mu of eq. (12)"))
    fz_max: float = field(metadata=check(gt=0.0, unit="N", doc="F_z^max of eq. (12)"))
    delta_c_max: tuple[float, float, float] = field(metadata=check(gt=0.0, unit="m",
                                                                   doc="eq. (10) per world axis"))
    r_max: tuple[float, float] = field(metadata=check(gt=0.0, unit="m", doc="eq. (11) r_max^x, r_max^y"))
    big_m: float = field(metadata=check(gt=0.0, unit="m", doc="M_b of eq. (11)"))
    weights: LmpcWeights
    osqp: OsqpSettings
    linearisation: Literal["current", "plan"] = field(metadata=check(
        doc="stage linearisation point of eqs. (5)-(7): the current state and wrench at every stage "
            "(the paper), or the previous plan at each stage's time with its stance foot (runtime/planner.py)"))

    solver: Literal["osqp", "condensed_daqp"] = field(metadata=check(
        doc="the generated LMPC's QP solver: OSQP on the sparse QP (ADMM, to eps_abs/eps_rel), or the "
            "states condensed out and the dense QP solved exactly by DAQP (generated/src/lmpc_condense.h)"))

    def validate(self) -> None:
        if self.n_leg_extension >= self.horizon:
            raise ValueError(f"n_leg_extension {self.n_leg_extension} must be below horizon {self.horizon} "
                             "(eq. (11) holds for k = 1..N_le < N)")
        if self.big_m <= max(self.r_max):
            raise ValueError(f"big_m {self.big_m} m must exceed r_max {max(self.r_max)} m, or eq. (11) "
                             "would bind when no step is scheduled")
