"""The LMPC solver's C ABI: the layout of its parameter and solution vectors, and the types that
cross it (`LmpcParameters` in, `LmpcStatus` and `LmpcSolution` out).

Shared by the code generator (which builds the CasADi functions on this layout) and the runtime
binding (which packs `LmpcParameters` into it); importable without casadi. Dimensions depend only
on the horizon N. Units SI, world frame x forward / y left / z up.

Parameter vector p, in this order (name: shape):
  x_t (15)        current state [p_c, Theta, p_c_dot, Theta_dot, c] (m, rad, m/s, rad/s, m)
  x_lin (N, 15)   linearisation state of stage k = 0..N-1, row-major (as x_t; c the foot standing at k)
  u_lin (N, 6)    linearisation wrench of stage k = 0..N-1 [F (N, world), m (N m, world, about c)]
                  (eqs. (5)-(7) per stage; every row x_t and u_t: the paper's linearisation)
  x_ref (N, 15)   reference states for k = 1..N, row-major
  eta (N)         gait schedule, 1 where a step is taken at stage k = 0..N-1 (at most two ones)
  ts (1)          prediction step Ts, s
  plane_normal (3), plane_offset (1)   terrain plane A_P c = b_P (A_P = normal^T), eq. (9)
  nominal_steps (2, 3)   nominal world positions of the first and second new step, m
  foot_yaw (3)    yaw (rad, world) of the stance foot: now, after step 1, after step 2
  foot_lengths (2)  heel length l_h, toe length l_t (m) of the line foot, eq. (12)

Decision vector z = [x_1 .. x_N (N, 15), u_0 .. u_{N-1} (N, 6), delta_c_1 (3), delta_c_2 (3)] in
physical units; the QP's own variables are this z divided elementwise by STEPMPC_LMPC_Z_SCALE of the
generated dims header (input scaling and Ruiz equilibration, codegen/scaling.py). The C API's
solution getters return physical units.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

N_STATE = 15
N_INPUT = 6
N_STEP = 3


@dataclass(frozen=True)
class Block:
    name: str
    offset: int
    shape: tuple[int, ...]

    @property
    def size(self) -> int:
        size = 1
        for n in self.shape:
            size *= n
        return size

    @property
    def slice(self) -> slice:
        return slice(self.offset, self.offset + self.size)


def _blocks(entries: list[tuple[str, tuple[int, ...]]]) -> dict[str, Block]:
    blocks, offset = {}, 0
    for name, shape in entries:
        blocks[name] = Block(name, offset, shape)
        offset += blocks[name].size
    return blocks


@lru_cache(maxsize=8)
def parameter_blocks(horizon: int) -> dict[str, Block]:
    """The parameter vector's blocks, in order, for horizon N (cached: do not mutate)."""
    return _blocks([
        ("x_t", (N_STATE,)), ("x_lin", (horizon, N_STATE)), ("u_lin", (horizon, N_INPUT)),
        ("x_ref", (horizon, N_STATE)), ("eta", (horizon,)), ("ts", (1,)), ("plane_normal", (3,)),
        ("plane_offset", (1,)), ("nominal_steps", (2, N_STEP)), ("foot_yaw", (3,)), ("foot_lengths", (2,)),
    ])


@lru_cache(maxsize=8)
def decision_blocks(horizon: int) -> dict[str, Block]:
    """The QP decision vector's blocks, in order, for horizon N (cached: do not mutate)."""
    return _blocks([("x", (horizon, N_STATE)), ("u", (horizon, N_INPUT)),
                    ("delta_c_1", (N_STEP,)), ("delta_c_2", (N_STEP,))])


def size(blocks: dict[str, Block]) -> int:
    last = list(blocks.values())[-1]
    return last.offset + last.size


class LmpcStatus(enum.IntEnum):
    """Outcome of a solve (same values as stepmpc_lmpc_status in the C header)."""

    UNSOLVED = 0            # nothing solved yet
    SOLVED = 1              # converged: use the plan
    SOLVED_INACCURATE = 2   # loosely converged: usable, log it
    MAX_ITER = 3            # iteration cap hit: not a solution, keep the previous plan
    INFEASIBLE = 4          # primal infeasible: keep the previous plan
    DUAL_INFEASIBLE = 5     # unbounded (cannot happen with positive weights)
    INVALID_PARAMETERS = 6  # refused by the C side's own checks
    SOLVER_ERROR = 7        # OSQP refused the data

    @property
    def usable(self) -> bool:
        return self in (LmpcStatus.SOLVED, LmpcStatus.SOLVED_INACCURATE)


@dataclass
class LmpcParameters:
    """One LMPC problem (Ding et al. 2022, sec. II); N is the generated horizon.

    x_t (15): current state, as in the module docstring.
    u_t (6): current wrench (N, N m; world, about c): the linearisation input of eqs. (5)-(7) at
        every stage when u_lin is None (the paper's setting).
    x_ref (N, 15): reference states for k = 1..N.
    eta (N): gait schedule, eta[k] = 1 if a step is taken at stage k = 0..N-1 (eq. (8)); at most
        two ones. The first one places step 1 (c_t + delta_c_1), the second step 2 (c_t + delta_c_2).
    ts: prediction step Ts, s (the adaptive gait frequency scales it, eq. (15)).
    plane_normal (3), plane_offset: terrain plane A_P c = b_P with A_P = plane_normal^T (any
        scale; normalised inside), eq. (9); also the contact normal of the cone, eq. (12). Must not
        be steeper than 60 degrees (normal_z^2 > normal^2 / 4).
    nominal_steps (2, 3): nominal world positions of step 1 and step 2 (footstep regulariser), m.
    foot_yaw (3): world yaw of the stance foot (rad): the current foot, the foot placed at step 1,
        the foot placed at step 2 (per step; the cone of stage k uses the foot standing at k).
    heel_length, toe_length: l_h, l_t of the line foot, m (0 and 0: point foot), eq. (12).
    x_lin (N, 15), u_lin (N, 6): the linearisation point (x_lin_k, u_lin_k) of stage k = 0..N-1
        (units and frames of x_t and u_t; x_lin_k's c the stance foot at stage k, the new one from a
        step's stage on; u_lin_k's moment about it). None: x_t (u_t) at every stage, the paper's
        linearisation about the current state and wrench.
    """

    x_t: np.ndarray
    u_t: np.ndarray
    x_ref: np.ndarray
    eta: np.ndarray
    ts: float
    plane_normal: np.ndarray
    plane_offset: float
    nominal_steps: np.ndarray
    foot_yaw: np.ndarray
    heel_length: float
    toe_length: float
    x_lin: np.ndarray | None = None
    u_lin: np.ndarray | None = None

    def pack(self, horizon: int, out: np.ndarray | None = None) -> np.ndarray:
        """The parameter vector of this layout, validated; written into `out` if given."""
        blocks = parameter_blocks(horizon)
        out = np.empty(size(blocks)) if out is None else out
        x_lin = _every_stage(self.x_t, "x_t", N_STATE, horizon) if self.x_lin is None else self.x_lin
        u_lin = _every_stage(self.u_t, "u_t", N_INPUT, horizon) if self.u_lin is None else self.u_lin
        values = (self.x_t, x_lin, u_lin, self.x_ref, self.eta, self.ts, self.plane_normal, self.plane_offset,
                  self.nominal_steps, self.foot_yaw, (self.heel_length, self.toe_length))
        for block, value in zip(blocks.values(), values):
            # An array's own shape and ravel (a view): np.shape's and np.ravel's wrappers cost more
            # than the copy, on each re-plan.
            array = isinstance(value, np.ndarray)
            shape = value.shape if array else np.shape(value)
            if shape != block.shape and not (shape == () and block.shape == (1,)):
                raise ValueError(f"LMPC parameter {block.name}: shape {shape}, expected {block.shape}")
            out[block.slice] = value.ravel() if array else np.ravel(value)
        if not np.isfinite(out).all():
            bad = [b.name for b in blocks.values() if not np.isfinite(out[b.slice]).all()]
            raise ValueError(f"LMPC parameter {', '.join(bad)}: not finite")
        check_parameter_ranges(out, blocks)
        return out


def foot_per_stage(eta) -> np.ndarray:
    """Which foot stands at each stage k = 0..N-1 of the gait schedule `eta` (eq. (8)): 0 the
    current stance, 1 the first new step, 2 the second; a step's own stage already stands on the
    new foot (its wrench acts there)."""
    return np.minimum(np.cumsum(eta), 2).astype(int)


def _every_stage(value, name: str, width: int, horizon: int) -> np.ndarray:
    """`value` (a state or a wrench of `width`) repeated for the N stages (a read-only view)."""
    value = np.asarray(value, float)
    if value.shape != (width,):
        raise ValueError(f"LMPC parameter {name}: shape {value.shape}, expected ({width},)")
    return np.broadcast_to(value, (horizon, width))


def check_parameter_ranges(p: np.ndarray, blocks) -> None:
    """ValueError naming the parameter when a packed vector `p` is outside what the QP accepts."""
    eta = p[blocks["eta"].slice].tolist()
    steps = eta.count(1.0)
    if steps + eta.count(0.0) != len(eta) or steps > 2:
        raise ValueError(f"LMPC parameter eta: must be 0/1 with at most two steps (got {eta})")
    if not p[blocks["ts"].offset] > 0.0:
        raise ValueError(f"LMPC parameter ts: must be > 0 s (got {p[blocks['ts'].offset]})")
    normal = p[blocks["plane_normal"].slice]
    if not normal[2] * normal[2] > 0.25 * float(normal.dot(normal)):
        raise ValueError(f"LMPC parameter plane_normal: zero or steeper than 60 degrees ({normal.tolist()})")
    lengths = p[blocks["foot_lengths"].slice]
    if lengths[0] < 0.0 or lengths[1] < 0.0:
        raise ValueError(f"LMPC parameter heel_length/toe_length: must be >= 0 m (got {lengths.tolist()})")


@dataclass(frozen=True)
class LmpcSolution:
    """The solved plan. x (N+1, 15): x_0 = x_t, then the predicted states; u (N, 6): u_0..u_{N-1};
    step1, step2 (3): c_t + delta_c_1, c_t + delta_c_2, world, m; delta_c_1, delta_c_2 (3), m.
    Arrays are the last successful solve's when status is not usable."""

    status: LmpcStatus
    iterations: int
    solve_time_s: float     # fill + solve inside C, s
    objective: float
    x: np.ndarray
    u: np.ndarray
    step1: np.ndarray
    step2: np.ndarray
    delta_c_1: np.ndarray
    delta_c_2: np.ndarray
