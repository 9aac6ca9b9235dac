"""The same LMPC in Python: the QP built by CasADi's virtual machine and solved by osqp-python
(the "Python path" of `stepmpc bench lmpc` and the reference of the parity tests), and a second,
independent solver (proxsuite) on the same QP data.

QP form as in `formulation`: min 1/2 z'Pz + q'z  s.t.  l <= Az <= u.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from stepmpc.config import Config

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
        values = self.functions.qp_data(p=p)

        def csc(name):
            s = self.functions.qp_data.sparsity_out(name)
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
