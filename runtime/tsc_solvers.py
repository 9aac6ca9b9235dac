"""The solvers of the TSC's QP behind one interface: OSQP (ADMM, sparse) and DAQP (dual active set,
dense), chosen by `[solver] backend` in config/tsc.toml (`make_solver`).

Each takes the QP that `TaskSpaceController` fills every tick in dense buffers (runtime/tsc.py),

    minimise  1/2 z^T P z + q^T z   subject to  l <= A z <= u,

P symmetric with both triangles filled, a row with l = u an equality, a row with l = -inf and
u = +inf free. A solver keeps its workspace from one tick to the next and starts each solve from
where the previous one ended: OSQP from the previous primal and dual iterates, DAQP from the
previous active set. `solve` returns z and leaves how the solve ended in `status`.
"""

from __future__ import annotations

from dataclasses import dataclass

import daqp
import numpy as np
import osqp
import scipy.sparse as sp

from stepmpc.config.tsc import DaqpSettings, OsqpSettings, SolverSettings


@dataclass(frozen=True)
class QpStatus:
    """How a solve ended, in its solver's terms. `code`: OSQP's `osqp.SolverStatus` value (1 solved,
    2 solved inaccurately, 3 primal infeasible, 7 iteration limit, ...) or DAQP's exit flag (1
    optimal, -1 infeasible, -2 cycling, -4 iteration limit, ...), 0 before the first solve; `text`
    its meaning; `ok`: the solution may be used (OSQP solved, DAQP optimal); `iterations`: ADMM
    iterations (OSQP) or active-set changes (DAQP)."""

    backend: str
    code: int
    text: str
    ok: bool
    iterations: int

    @classmethod
    def unsolved(cls, backend: str) -> QpStatus:
        return cls(backend, 0, "not solved yet", False, 0)


class OsqpSolver:
    """OSQP on the QP's fixed pattern (`a_pattern`, m x n, and `p_pattern`, P's upper triangle,
    n x n: the entries that can be non-zero), set up on the first solve and then only updated
    with the values on that pattern."""

    backend = "osqp"
    matrix_order = "F"  # A column-major: its ravel in OSQP's CSC order is a view

    def __init__(self, settings: OsqpSettings, a_pattern: np.ndarray, p_pattern: np.ndarray):
        m, n = a_pattern.shape
        self.settings = settings
        self._a_take = np.flatnonzero(a_pattern.ravel(order="F"))  # into A's column-major ravel
        self._a_indices = self._a_take % m
        self._a_indptr = np.concatenate([[0], np.cumsum(a_pattern.sum(axis=0))])
        p_entries = np.flatnonzero(p_pattern.ravel(order="F"))
        self._p_rows, p_cols = p_entries % n, p_entries // n
        self._p_indptr = np.concatenate([[0], np.cumsum(p_pattern.sum(axis=0))])
        self._p_flat = self._p_rows * n + p_cols  # the same entries in P's C-order ravel
        self._shape = (m, n)
        self._osqp = None
        self.status = QpStatus.unsolved(self.backend)

    def solve(self, p: np.ndarray, lin: np.ndarray, a: np.ndarray, lower: np.ndarray,
              upper: np.ndarray) -> np.ndarray:
        a_values = a.ravel(order="F").take(self._a_take)
        p_values = p.take(self._p_flat)
        m, n = self._shape
        if self._osqp is None:
            self._osqp = osqp.OSQP()
            s = self.settings
            self._osqp.setup(
                P=sp.csc_matrix((p_values, self._p_rows, self._p_indptr), shape=(n, n)), q=lin,
                A=sp.csc_matrix((a_values, self._a_indices, self._a_indptr), shape=(m, n)), l=lower, u=upper,
                verbose=False, warm_starting=True, polishing=False, max_iter=s.max_iter, eps_abs=s.eps_abs,
                eps_rel=s.eps_rel, check_termination=10)
            self._infinity = osqp.constant("OSQP_INFTY")
            self._solved = osqp.SolverStatus.OSQP_SOLVED
        else:
            # What osqp.OSQP.update does (bounds clipped at OSQP's infinity, then the vectors and
            # matrices replaced), called on its extension solver directly: the wrapper's per-call
            # Python work (constant look-ups, the derivative cache, which this TSC never uses,
            # and in `solve` an info namespace) cost about a tenth of the whole tick (osqp 1.1.3:
            # the public update + solve took 15-19 us more per call than these ~135 us ones, with
            # bitwise equal results). pyproject.toml pins that osqp; tests/runtime/test_tsc_osqp.py
            # fails when these internals change.
            self._osqp._solver.update_data_vec(q=lin, l=np.maximum(lower, -self._infinity),
                                               u=np.minimum(upper, self._infinity))
            self._osqp._solver.update_data_mat(P_x=p_values, P_i=None, A_x=a_values, A_i=None)
        solver = self._osqp._solver
        solver.solve()
        info = solver.info
        self.status = QpStatus(self.backend, int(info.status_val), info.status, info.status_val == self._solved,
                               int(info.iter))
        return solver.solution.x


# DAQP's exit flags (its include/constants.h) and the sense flag of an equality row: active (1)
# and immutable (4), never leaving the active set.
DAQP_EXIT_FLAGS = {2: "soft optimal", 1: "optimal", -1: "infeasible", -2: "cycling", -3: "unbounded",
                   -4: "iteration limit", -5: "nonconvex", -6: "initial active set overdetermined",
                   -7: "time limit", -8: "unsupported"}
DAQP_EQUALITY = 5


class DaqpSolver:
    """DAQP on the dense QP. Its workspace holds the previous solve's active set, from which the
    next solve starts; the equality rows (l = u) are DAQP equalities, given again, with a fresh
    active set, whenever they change (a foot's contact rows with its contact) and after a failed
    solve. Free rows never enter the active set."""

    backend = "daqp"
    matrix_order = "C"  # DAQP reads A row-major: the TSC's buffers are handed over without a copy

    def __init__(self, settings: DaqpSettings, m: int):
        self.settings = settings
        self._model = None
        self._sense = np.zeros(m, dtype=np.intc)
        self._equality = np.zeros(m, dtype=bool)
        self._is_equality = np.zeros(m, dtype=bool)
        self._restart = True
        self.status = QpStatus.unsolved(self.backend)

    def solve(self, p: np.ndarray, lin: np.ndarray, a: np.ndarray, lower: np.ndarray,
              upper: np.ndarray) -> np.ndarray:
        np.equal(lower, upper, out=self._is_equality)
        restart = self._restart or not np.array_equal(self._is_equality, self._equality)
        if restart:
            self._equality[:] = self._is_equality
            self._sense[:] = 0
            self._sense[self._equality] = DAQP_EQUALITY
        if self._model is None:
            model = daqp.Model()
            model.settings = {"iter_limit": self.settings.max_iter, "primal_tol": self.settings.primal_tol}
            flag, _ = model.setup(p, lin, a, upper, lower, self._sense)
            if flag >= 0:
                self._model = model
        else:
            flag = self._model.update(H=p, f=lin, A=a, bupper=upper, blower=lower,
                                      sense=self._sense if restart else None)
        if flag < 0:  # the data were refused (P not positive definite, l > u): nothing to solve
            self._restart = True
            self.status = QpStatus(self.backend, int(flag), DAQP_EXIT_FLAGS.get(flag, "unknown"), False, 0)
            return np.zeros(p.shape[0])
        z, _, exitflag, info = self._model.solve()
        ok = exitflag > 0
        self._restart = not ok
        self.status = QpStatus(self.backend, int(exitflag), DAQP_EXIT_FLAGS.get(exitflag, "unknown"), ok,
                               int(info["iterations"]))
        return z


def make_solver(settings: SolverSettings, a_pattern: np.ndarray, p_pattern: np.ndarray) -> OsqpSolver | DaqpSolver:
    """The solver `settings.backend` names, for a QP whose A and P's upper triangle can be non-zero
    on `a_pattern` (m x n) and `p_pattern` (n x n)."""
    if settings.backend == "osqp":
        return OsqpSolver(settings.osqp, a_pattern, p_pattern)
    if settings.backend == "daqp":
        return DaqpSolver(settings.daqp, a_pattern.shape[0])
    raise ValueError(f"unknown TSC solver backend {settings.backend!r} (known: osqp, daqp)")
