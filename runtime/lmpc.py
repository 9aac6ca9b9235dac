"""The LMPC solver for the runtime: a thin ctypes binding to the generated C (no casadi here).

    solver = LmpcSolver(library_path)     # loads the .so that `stepmpc build` built
    solution = solver.solve(params)       # LmpcParameters -> LmpcSolution, every control tick

Buffers are bound once: `solve` packs the parameters straight into the C workspace (`load`), makes
one foreign call to fill and solve (`run`: ctypes releases the interpreter lock for it), and copies
the solution out of pre-bound arrays (`solution`); the LMPC worker thread runs only the foreign
call and leaves the two others to the controller's thread (`lmpc_worker`). Bad parameters
(wrong shape, NaN, eta not 0/1 or with more than two steps, ...) raise ValueError naming the
parameter before anything reaches C. The library has two solvers of the same QP (`solver`: "osqp",
ADMM on the sparse QP; "condensed_daqp", the states condensed out and the dense QP solved exactly
by DAQP; stepmpc_lmpc.h); each is one static object in the library: all LmpcSolver instances on the
same library and solver share its warm start.

Units SI; world frame x forward, y left, z up. State x = [p_c (CoM, m), Theta (roll, pitch, yaw,
rad), p_c_dot (m/s), Theta_dot (rad/s), c (current stance foot sole point, m)]; input u = [F (N),
m (N m, about c)], both in the world frame (Ding et al. 2022, eq. (3)).
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from stepmpc.lmpc_abi import (N_INPUT, N_STATE, LmpcParameters, LmpcSolution, LmpcStatus, check_parameter_ranges,
                              parameter_blocks, size)
from stepmpc.lmpc_library import SolverLibrary, current_library


_DOUBLE_P = ctypes.POINTER(ctypes.c_double)
SOLVERS = {"osqp": 0, "condensed_daqp": 1}  # stepmpc_lmpc_solver of stepmpc_lmpc.h


class LmpcSolver:
    """The generated LMPC, loaded from its shared library: `library_path`, or the one built from
    the current generated tree (`stepmpc.lmpc_library.current_library`: `stepmpc build` builds
    it; LibraryNotBuilt says so when it is missing or stale)."""

    def __init__(self, library_path: Path | None = None, solver: str = "osqp"):
        if solver not in SOLVERS:
            raise ValueError(f"LMPC solver {solver!r}: expected one of {', '.join(SOLVERS)}")
        self.solver = solver
        self.library_path = Path(library_path) if library_path is not None else current_library()
        solver = SolverLibrary(self.library_path, "stepmpc_lmpc", "LMPC")
        lib = solver.lib
        self.horizon, self.n_parameters, self.n_variables, self.n_constraints, self.nnz_p, self.nnz_a = (
            solver.dimensions(6))
        if self.n_parameters != size(parameter_blocks(self.horizon)):
            raise RuntimeError(f"{self.library_path} does not match stepmpc.lmpc_abi: regenerate")
        self._lib = lib
        self._blocks = parameter_blocks(self.horizon)
        self._ws = solver.new_workspace()
        ws = ctypes.c_void_p(ctypes.addressof(self._ws))

        def view(which: int, count: int) -> np.ndarray:
            return solver.view(self._ws, which, count)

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
        which = SOLVERS[self.solver]
        self._init = lambda: lib.stepmpc_lmpc_init_solver(ws, which)
        if self._init() != 0:
            raise RuntimeError(f"{self.library_path}: the {self.solver} solver could not be set up (out of memory)")
        self._solve = lambda: lib.stepmpc_lmpc_solve(ws)
        self._fill = lambda: lib.stepmpc_lmpc_fill(ws)
        info_ptr, x_ptr, u_ptr = ptr(self._info), ptr(self._x), ptr(self._u)
        step_ptrs = [ctypes.cast(self._steps.ctypes.data + 24 * i, _DOUBLE_P) for i in range(4)]
        self._get_info = lambda: lib.stepmpc_lmpc_get_info(ws, info_ptr)
        self._get_solution = lambda: lib.stepmpc_lmpc_get_solution(ws, x_ptr, u_ptr, *step_ptrs)
        self._ws_ptr = ws

    def reset(self) -> None:
        """Forget the warm start (cold-start the next solve)."""
        self._init()

    def solve(self, params: LmpcParameters, cold_start: bool = False) -> LmpcSolution:
        """Fill and solve the QP for `params` (after forgetting the warm start if `cold_start`);
        ValueError naming the parameter if it is bad."""
        self.load(params, cold_start)
        self.run()
        return self.solution()

    def load(self, params: LmpcParameters, cold_start: bool = False) -> None:
        """Pack `params` into the C workspace for `run` (after forgetting the warm start if
        `cold_start`); ValueError naming the parameter if it is bad."""
        if cold_start:  # before packing: the C init clears the whole workspace, parameters included
            self.reset()
        params.pack(self.horizon, out=self._p)

    def run(self) -> None:
        """Fill and solve the QP of the loaded parameters: one foreign call, the interpreter lock
        released throughout (ctypes); `solution()` has the outcome."""
        self._solve()

    def solution(self) -> LmpcSolution:
        """The last `run`'s outcome, copied out of the workspace."""
        self._get_info()
        self._get_solution()
        info = self._info
        return LmpcSolution(
            status=LmpcStatus(int(info[0])), iterations=int(info[1]), solve_time_s=float(info[5] + info[6]),
            objective=float(info[2]), x=self._x.copy(), u=self._u.copy(), step1=self._steps[0].copy(),
            step2=self._steps[1].copy(), delta_c_1=self._steps[2].copy(), delta_c_2=self._steps[3].copy())

    def solve_vector(self, p: np.ndarray) -> LmpcSolution:
        """As `solve`, from a packed parameter vector (stepmpc.lmpc_abi order)."""
        self._load_vector(p)
        self.run()
        return self.solution()

    def qp_data(self, p: np.ndarray) -> dict[str, np.ndarray]:
        """The QP data (P_x upper-triangular nonzeros, q, A_x nonzeros, l, u; OSQP's CSC order)
        the C code computes from packed parameters p, without solving."""
        self._load_vector(p)
        if self._fill() != 0:
            raise ValueError("LMPC parameters refused by the C checks")
        return {k: v.copy() for k, v in self._qp.items()}

    def qp_solution(self) -> np.ndarray:
        """The last QP solution in the QP's own (scaled) variables, for parity checks; the
        physical plan is `z_scale * qp_solution()` (see stepmpc.lmpc_abi)."""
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
        check_parameter_ranges(p, blocks)
        self._p[:] = p
