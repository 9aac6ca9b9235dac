"""The LMPC solver for the runtime: a thin ctypes binding to the generated C (no casadi here).

    solver = LmpcSolver()                 # builds generated/ with CMake if needed, loads the .so
    solution = solver.solve(params)       # LmpcParameters -> LmpcSolution, every control tick

Buffers are bound once: `solve` packs the parameters straight into the C workspace, makes one
foreign call to fill and solve, and copies the solution out of pre-bound arrays. Bad parameters
(wrong shape, NaN, eta not 0/1 or with more than two steps, ...) raise ValueError naming the
parameter before anything reaches C. The OSQP workspace inside the library is one static object:
all LmpcSolver instances on the same library share its warm start.

Units SI; world frame x forward, y left, z up. State x = [p_c (CoM, m), Theta (roll, pitch, yaw,
rad), p_c_dot (m/s), Theta_dot (rad/s), c (current stance foot sole point, m)]; input u = [F (N),
m (N m, about c)], both in the world frame (Ding et al. 2022, eq. (3)).
"""

from __future__ import annotations

import ctypes
import enum
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .lmpc_layout import N_INPUT, N_STATE, parameter_blocks, size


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
    u_t (6): current wrench, the linearisation point of eqs. (5)-(7) (N, N m; world).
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

    def pack(self, horizon: int, out: np.ndarray | None = None) -> np.ndarray:
        """The parameter vector of `lmpc_layout`, validated; written into `out` if given."""
        blocks = parameter_blocks(horizon)
        out = np.empty(size(blocks)) if out is None else out
        values = (self.x_t, self.u_t, self.x_ref, self.eta, self.ts, self.plane_normal, self.plane_offset,
                  self.nominal_steps, self.foot_yaw, (self.heel_length, self.toe_length))
        for block, value in zip(blocks.values(), values):
            shape = np.shape(value)
            if shape != block.shape and not (shape == () and block.shape == (1,)):
                raise ValueError(f"LMPC parameter {block.name}: shape {shape}, expected {block.shape}")
            out[block.slice] = np.ravel(value)
        if not np.isfinite(out).all():
            bad = [b.name for b in blocks.values() if not np.isfinite(out[b.slice]).all()]
            raise ValueError(f"LMPC parameter {', '.join(bad)}: not finite")
        _check_ranges(out, blocks)
        return out


def _check_ranges(p: np.ndarray, blocks) -> None:
    eta = p[blocks["eta"].slice]
    steps = int((eta == 1.0).sum())
    if steps + int((eta == 0.0).sum()) != eta.size or steps > 2:
        raise ValueError(f"LMPC parameter eta: must be 0/1 with at most two steps (got {eta.tolist()})")
    if not p[blocks["ts"].offset] > 0.0:
        raise ValueError(f"LMPC parameter ts: must be > 0 s (got {p[blocks['ts'].offset]})")
    normal = p[blocks["plane_normal"].slice]
    if not normal[2] * normal[2] > 0.25 * float(normal @ normal):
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


_DOUBLE_P = ctypes.POINTER(ctypes.c_double)


class LmpcSolver:
    """The generated LMPC, loaded from its shared library (built first if missing or stale)."""

    def __init__(self, generated: Path | None = None, build_root: Path | None = None):
        from stepmpc.codegen.build import shared_library

        self.library_path = shared_library("native", generated, build_root)
        lib = ctypes.CDLL(str(self.library_path))
        lib.stepmpc_lmpc_dimension.restype = ctypes.c_int
        lib.stepmpc_lmpc_workspace_size.restype = ctypes.c_ulong
        lib.stepmpc_lmpc_offset.restype = ctypes.c_long
        lib.stepmpc_lmpc_offset.argtypes = [ctypes.c_int]
        dims = [lib.stepmpc_lmpc_dimension(i) for i in range(6)]
        self.horizon, self.n_parameters, self.n_variables, self.n_constraints, self.nnz_p, self.nnz_a = dims
        if self.n_parameters != size(parameter_blocks(self.horizon)):
            raise RuntimeError(f"{self.library_path} does not match lmpc_layout: regenerate")
        self._lib = lib
        self._blocks = parameter_blocks(self.horizon)
        self._ws = ctypes.create_string_buffer(lib.stepmpc_lmpc_workspace_size())
        base = ctypes.addressof(self._ws)
        ws = ctypes.c_void_p(base)

        def view(which: int, count: int) -> np.ndarray:
            ptr = ctypes.cast(base + lib.stepmpc_lmpc_offset(which), _DOUBLE_P)
            return np.ctypeslib.as_array(ptr, shape=(count,))

        n, nz, nc = self.horizon, self.n_variables, self.n_constraints
        self._p = view(0, self.n_parameters)
        self._qp = {"P_x": view(1, self.nnz_p), "q": view(2, nz), "A_x": view(3, self.nnz_a),
                    "l": view(4, nc), "u": view(5, nc)}
        self._z = view(6, nz)
        self._info = np.zeros(7)
        self._x = np.zeros((n + 1, N_STATE))
        self._u = np.zeros((n, N_INPUT))
        self._steps = np.zeros((4, 3))
        ptr = lambda a: a.ctypes.data_as(_DOUBLE_P)  # noqa: E731
        lib.stepmpc_lmpc_init(ws)
        self._solve = lambda: lib.stepmpc_lmpc_solve(ws)
        self._fill = lambda: lib.stepmpc_lmpc_fill(ws)
        info_ptr, x_ptr, u_ptr = ptr(self._info), ptr(self._x), ptr(self._u)
        step_ptrs = [ctypes.cast(self._steps.ctypes.data + 24 * i, _DOUBLE_P) for i in range(4)]
        self._get_info = lambda: lib.stepmpc_lmpc_get_info(ws, info_ptr)
        self._get_solution = lambda: lib.stepmpc_lmpc_get_solution(ws, x_ptr, u_ptr, *step_ptrs)
        self._ws_ptr = ws

    def reset(self) -> None:
        """Forget the warm start (cold-start the next solve)."""
        self._lib.stepmpc_lmpc_init(self._ws_ptr)

    def solve(self, params: LmpcParameters, cold_start: bool = False) -> LmpcSolution:
        """Fill and solve the QP for `params` (after forgetting the warm start if `cold_start`);
        ValueError naming the parameter if it is bad."""
        params.pack(self.horizon, out=self._p)
        if cold_start:
            self.reset()
        return self._run()

    def solve_vector(self, p: np.ndarray) -> LmpcSolution:
        """As `solve`, from a packed parameter vector (lmpc_layout order)."""
        self._load_vector(p)
        return self._run()

    def qp_data(self, p: np.ndarray) -> dict[str, np.ndarray]:
        """The QP data (P_x upper-triangular nonzeros, q, A_x nonzeros, l, u; OSQP's CSC order)
        the C code computes from packed parameters p, without solving."""
        self._load_vector(p)
        if self._fill() != 0:
            raise ValueError("LMPC parameters refused by the C checks")
        return {k: v.copy() for k, v in self._qp.items()}

    def qp_solution(self) -> np.ndarray:
        """The last QP solution in the QP's own (scaled) variables, for parity checks; the
        physical plan is `z_scale * qp_solution()` (see lmpc_layout)."""
        return self._z.copy()

    def srb_dynamics(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """xdot = f(x, u) of eq. (3), from the generated C."""
        xdot = np.zeros(N_STATE)
        x, u = self._vector("x", x, N_STATE), self._vector("u", u, N_INPUT)
        self._lib.stepmpc_lmpc_srb_dynamics(self._ws_ptr, x.ctypes.data_as(_DOUBLE_P), u.ctypes.data_as(_DOUBLE_P),
                                            xdot.ctypes.data_as(_DOUBLE_P))
        return xdot

    def srb_discrete(self, x: np.ndarray, u: np.ndarray, ts: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, d) of eqs. (4)-(7) at (x, u) with step ts (s), from the generated C."""
        a, b, d = np.zeros((N_STATE, N_STATE), order="F"), np.zeros((N_STATE, N_INPUT), order="F"), np.zeros(N_STATE)
        x, u = self._vector("x", x, N_STATE), self._vector("u", u, N_INPUT)
        self._lib.stepmpc_lmpc_srb_discrete(self._ws_ptr, x.ctypes.data_as(_DOUBLE_P), u.ctypes.data_as(_DOUBLE_P),
                                            ctypes.c_double(ts), *(m.ctypes.data_as(_DOUBLE_P) for m in (a, b, d)))
        return np.ascontiguousarray(a), np.ascontiguousarray(b), d

    @staticmethod
    def _vector(name: str, value, length: int) -> np.ndarray:
        value = np.ascontiguousarray(value, dtype=float)
        if value.shape != (length,) or not np.all(np.isfinite(value)):
            raise ValueError(f"{name}: expected {length} finite values, got shape {value.shape}")
        return value

    def _load_vector(self, p: np.ndarray) -> None:
        p = np.asarray(p, dtype=float)
        if p.shape != (self.n_parameters,):
            raise ValueError(f"LMPC parameter vector: shape {p.shape}, expected ({self.n_parameters},)")
        blocks = self._blocks
        if not np.isfinite(p).all():
            names = [b.name for b in blocks.values() if not np.isfinite(p[b.slice]).all()]
            raise ValueError(f"LMPC parameter {', '.join(names)}: not finite")
        _check_ranges(p, blocks)
        self._p[:] = p

    def _run(self) -> LmpcSolution:
        self._solve()
        self._get_info()
        self._get_solution()
        info = self._info
        return LmpcSolution(
            status=LmpcStatus(int(info[0])), iterations=int(info[1]), solve_time_s=float(info[5] + info[6]),
            objective=float(info[2]), x=self._x.copy(), u=self._u.copy(), step1=self._steps[0].copy(),
            step2=self._steps[1].copy(), delta_c_1=self._steps[2].copy(), delta_c_2=self._steps[3].copy())
