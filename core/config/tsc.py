"""Task-space controller settings (`config/tsc.toml`): task weights and gains, contact model,
the QP solver and its tolerances. Ding et al. 2022, sec. III-A, eq. (14); Wensing and Orin 2013.

Units SI. A task's `kp` is in 1/s^2 and `kd` in 1/s (accelerations per unit of error); `weight`
is dimensionless relative to the other tasks of the weighted least squares.

`[solver] backend` picks the QP solver: "daqp" (dual active set on the dense QP: exact to its
primal tolerance, a few iterations per tick warm started) or "osqp" (ADMM on the sparse QP:
approximate to its eps, which on this ill-conditioned QP, P's condition number about 1e7, can
leave N m of torque error); `[solver.osqp]` and `[solver.daqp]` hold each one's settings.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from .loader import check


@dataclass(frozen=True)
class TaskGains:
    """One task of the weighted least squares: acceleration = reference + kp e + kd e_dot."""

    weight: float = field(metadata=check(ge=0.0, doc="relative weight of the task's residual"))
    kp: float = field(metadata=check(ge=0.0, unit="1/s^2"))
    kd: float = field(metadata=check(ge=0.0, unit="1/s"))


@dataclass(frozen=True)
class ContactModel:
    """Line-foot contact wrench cone (Ding et al. 2022, eq. (12), (13))."""

    friction: float = field(metadata=check(gt=0.0, le=2.0, doc="Coulomb coefficient mu used by the cone"))
    fz_min: float = field(metadata=check(ge=0.0, unit="N", doc="least normal force of a stance foot"))
    fz_max: float = field(metadata=check(gt=0.0, unit="N", doc="F_z^max of eq. (12)"))
    damping: float = field(metadata=check(ge=0.0, unit="1/s", doc="Jc qdd = -Jcdot qd - damping Jc qd"))


@dataclass(frozen=True)
class OsqpSettings:
    """OSQP (ADMM, sparse, warm started from the previous tick's solution): stops when the primal
    and dual residuals fall below eps_abs + eps_rel * scale, checked every 10 iterations."""

    max_iter: int = field(metadata=check(ge=10, le=100000, doc="ADMM iterations before giving up"))
    eps_abs: float = field(metadata=check(gt=0.0, lt=1.0))
    eps_rel: float = field(metadata=check(gt=0.0, lt=1.0))


@dataclass(frozen=True)
class DaqpSettings:
    """DAQP (dual active set, dense, warm started from the previous tick's active set): the
    solution is exact for its active set, feasible to primal_tol."""

    max_iter: int = field(metadata=check(ge=1, le=100000, doc="active-set changes before giving up"))
    primal_tol: float = field(metadata=check(gt=0.0, lt=1.0, doc="constraint violation accepted (units of each row)"))


@dataclass(frozen=True)
class SolverSettings:
    """Which QP solver the TSC uses (`backend`) and each one's settings; both solve the same QP
    (runtime/tsc.py)."""

    backend: Literal["osqp", "daqp"] = field(metadata=check(doc="the QP solver of the TSC"))
    osqp: OsqpSettings
    daqp: DaqpSettings


@dataclass(frozen=True)
class TscConfig:
    contact: ContactModel
    com: TaskGains  # CoM linear acceleration
    torso: TaskGains  # torso (base link) orientation
    swing_foot: TaskGains  # sole frame of the swing foot, position and orientation
    posture: TaskGains  # every joint toward the nominal stance
    force_weight: float = field(metadata=check(ge=0.0, doc="weight of (F - F_ref), per N^2"))
    moment_weight: float = field(metadata=check(ge=0.0, doc="weight of (m - m_ref) about the sole, per (N m)^2"))
    qdd_regularisation: float = field(metadata=check(gt=0.0, doc="weight of |qdd|^2"))
    joint_kd: float = field(metadata=check(ge=0.0, le=10.0, unit="N m s/rad",
                                           doc="joint damping sent with the torques (drivers' kd)"))
    solver: SolverSettings

    def validate(self) -> None:
        if self.contact.fz_min >= self.contact.fz_max:
            raise ValueError(f"contact.fz_min {self.contact.fz_min} N must be below contact.fz_max "
                             f"{self.contact.fz_max} N")
