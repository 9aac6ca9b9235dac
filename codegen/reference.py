"""The same LMPC in Python: the QP built by CasADi's virtual machine and solved by osqp-python
(the "Python path" of `stepmpc bench lmpc` and the reference of the parity tests), a second,
independent solver (proxsuite) on the same QP data, and the SRB model of eqs. (3)-(8) written
again in numpy (no CasADi), linearised per stage by finite differences.

QP form as in `formulation`: min 1/2 z'Pz + q'z  s.t.  l <= Az <= u.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from stepmpc.config import Config
from stepmpc.lmpc_abi import N_INPUT, N_STATE, LmpcParameters
from stepmpc.model import GRAVITY

from . import pipeline
from .formulation import QpFunctions


@dataclass(frozen=True)
class QpData:
    """One QP: P upper triangle and A as scipy CSC (structural pattern kept), q, l, u."""

    P: sp.csc_matrix
    q: np.ndarray
    A: sp.csc_matrix
    l: np.ndarray
    u: np.ndarray

    def full_p(self) -> sp.csc_matrix:
        """P with both triangles."""
        return (self.P + sp.triu(self.P, 1).T).tocsc()


class PythonLmpc:
    """QP data from CasADi in Python, solved by osqp-python with the config's OSQP settings
    (warm-started between calls, as the generated solver is)."""

    def __init__(self, config: Config, functions: QpFunctions | None = None):
        import osqp

        body = pipeline.check_consistency(config)
        self.functions = functions or pipeline.build_functions(config, body)
        self._osqp = osqp.OSQP()
        self._osqp.setup(*pipeline.osqp_setup_data(self.functions, pipeline.setup_parameters(config, body)),
                         **pipeline.osqp_settings(config.lmpc))

    def qp_data(self, p: np.ndarray) -> QpData:
        return self.qp_data_of(self.functions, p)

    @staticmethod
    def qp_data_of(functions: QpFunctions, p: np.ndarray) -> QpData:
        """The QP of `functions` at packed parameters p, from CasADi's virtual machine."""
        values = functions.qp_data(p=p)

        def csc(name):
            s = functions.qp_data.sparsity_out(name)
            return sp.csc_matrix((np.asarray(values[name].nonzeros(), float), np.asarray(s.row()),
                                  np.asarray(s.colind())), shape=s.shape)

        return QpData(csc("P"), np.asarray(values["q"]).ravel(), csc("A"),
                      np.asarray(values["l"]).ravel(), np.asarray(values["u"]).ravel())

    def solve(self, p: np.ndarray):
        """Build the QP from parameters p (CasADi) and solve it (osqp-python), passing the
        nonzeros straight through; returns osqp-python's result."""
        values = self.functions.qp_data(p)
        self._osqp.update(q=values[1].full().ravel(), l=values[3].full().ravel(), u=values[4].full().ravel(),
                          Px=np.asarray(values[0].nonzeros()), Ax=np.asarray(values[2].nonzeros()))
        return self._osqp.solve(raise_error=False)

    def solve_qp(self, qp: QpData):
        self._osqp.update(q=qp.q, l=qp.l, u=qp.u, Px=qp.P.data, Ax=qp.A.data)
        return self._osqp.solve(raise_error=False)


class ProxsuiteSolver:
    """proxsuite's sparse proximal QP solver on the same data (l == u rows as equalities), set up
    once and then updated in place and warm-started from its previous solution."""

    def __init__(self, n_variables: int, eps_abs: float = 1e-9):
        self._n = n_variables
        self._eps = eps_abs
        self._solver = None
        self._eq = None

    def _split(self, qp: QpData):
        eq = self._eq
        a = qp.A.tocsr()
        lower = np.maximum(qp.l[~eq], -1e20)
        upper = np.minimum(qp.u[~eq], 1e20)
        return qp.full_p(), qp.q, a[eq].tocsc(), qp.l[eq], a[~eq].tocsc(), lower, upper

    def solve(self, qp: QpData) -> np.ndarray:
        """The primal solution z of `qp`."""
        import proxsuite

        if self._solver is None:
            self._eq = qp.l == qp.u
            solver = proxsuite.proxqp.sparse.QP(self._n, int(self._eq.sum()), int((~self._eq).sum()))
            solver.settings.eps_abs = self._eps
            solver.settings.eps_rel = 0.0
            solver.settings.verbose = False
            solver.init(*self._split(qp))
            solver.solve()
            solver.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            self._solver = solver
        else:
            if not np.array_equal(qp.l == qp.u, self._eq):
                raise ValueError("the equality rows changed between problems")
            self._solver.update(*self._split(qp))
            self._solver.solve()
        return self._solver.results.x.copy()

    def solve_split(self, split) -> np.ndarray:
        """Update with pre-split data (from `split`) and solve: the solver's own time only."""
        self._solver.update(*split)
        self._solver.solve()
        return self._solver.results.x.copy()

    def split(self, qp: QpData):
        return self._split(qp)


def _rotation_rpy(theta) -> np.ndarray:
    r, p, y = theta
    rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    return rz @ ry @ rx


def numpy_srb(x: np.ndarray, u: np.ndarray, mass: float, inertia: np.ndarray) -> np.ndarray:
    """xdot of eq. (3) (SI, world; x (15), u (6) as in `stepmpc.lmpc_abi`), the body inertia
    (kg m^2, body axes) rotated into the world frame."""
    rot = _rotation_rpy(x[3:6])
    torque = np.cross(x[12:15] - x[0:3], u[0:3]) + u[3:6]
    return np.concatenate([x[6:9], x[9:12], u[0:3] / mass + [0, 0, -GRAVITY],
                           rot @ np.linalg.solve(inertia, rot.T @ torque), np.zeros(3)])


def _jacobian(fun, at: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """Central differences."""
    cols = []
    for i in range(at.size):
        step = np.zeros(at.size)
        step[i] = eps
        cols.append((fun(at + step) - fun(at - step)) / (2 * eps))
    return np.array(cols).T


def numpy_srb_discrete(x: np.ndarray, u: np.ndarray, ts: float, mass: float, inertia: np.ndarray):
    """(A, B, d) of eqs. (4)-(7) at the linearisation point (x, u), step ts (s), by central
    differences of `numpy_srb` (accurate to about 1e-8 relative)."""
    f = numpy_srb(x, u, mass, inertia)
    a = np.eye(N_STATE) + ts * _jacobian(lambda v: numpy_srb(v, u, mass, inertia), x)
    b = ts * _jacobian(lambda v: numpy_srb(x, v, mass, inertia), u)
    return a, b, x + ts * f - a @ x - b @ u


def numpy_rollout(params: LmpcParameters, u: np.ndarray, delta_c_1: np.ndarray, delta_c_2: np.ndarray,
                  mass: float, inertia: np.ndarray) -> np.ndarray:
    """States x_0..x_N (N+1, 15) of eq. (8) from x_0 = x_t under inputs u (N, 6) and the step
    displacements delta_c_i (m, from c_t), stage k linearised about (x_lin_k, u_lin_k) (x_t and
    u_t when those are None): x_{k+1} = A_k (x_k + jump_k) + B_k u_k + d_k."""
    n = params.eta.size
    x_lin = np.broadcast_to(params.x_t, (n, N_STATE)) if params.x_lin is None else params.x_lin
    u_lin = np.broadcast_to(params.u_t, (n, N_INPUT)) if params.u_lin is None else params.u_lin
    xs, placed, c_offset = [np.asarray(params.x_t, float)], 0, np.zeros(3)
    for k in range(n):
        x_k = xs[-1].copy()
        if params.eta[k]:
            target = (delta_c_1, delta_c_2)[placed]
            placed += 1
            x_k[12:15] += target - c_offset
            c_offset = target
        a, b, d = numpy_srb_discrete(x_lin[k], u_lin[k], params.ts, mass, inertia)
        xs.append(a @ x_k + b @ u[k] + d)
    return np.array(xs)
