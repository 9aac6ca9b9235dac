"""The osqp-python internals the TSC calls (runtime/tsc_solvers.py, `OsqpSolver.solve`) still
exist and still do what the public `OSQP.update` / `OSQP.solve` do, bit for bit. The TSC skips the
public wrapper for its per-call Python overhead (about 15-20 us of a ~135 us update + solve) and
pyproject.toml pins the osqp it was tested with; a failure here means a new osqp changed them."""

import numpy as np
import osqp
import scipy.sparse as sp

TESTED = "1.1.3"
WHAT = f"runtime/tsc_solvers.py calls osqp-python's private OSQP._solver (tested with osqp {TESTED}, installed {osqp.__version__})"


def small_qp(k: int):
    """A 3-variable QP whose values (not pattern) change with k, as the TSC's do."""
    p = sp.csc_matrix(np.array([[4.0 + k, 1.0, 0.0], [0.0, 2.0, 0.5], [0.0, 0.0, 3.0]]))
    a = sp.csc_matrix(np.array([[1.0, 1.0, 1.0], [1.0, 0.0, -1.0 - 0.1 * k], [0.0, 1.0, 0.0]]))
    q = np.array([1.0, -2.0 + 0.3 * k, 0.5])
    lower = np.array([1.0, -np.inf, -1e40])  # beyond OSQP's infinity: the TSC clips it itself
    upper = np.array([1.0, 0.7, 2.0])
    return sp.triu(p, format="csc"), q, a, lower, upper


def setup(k: int = 0) -> osqp.OSQP:
    solver = osqp.OSQP()
    p, q, a, lower, upper = small_qp(k)
    solver.setup(P=p, q=q, A=a, l=lower, u=upper, verbose=False, warm_starting=True, polishing=False,
                 eps_abs=1e-6, eps_rel=1e-6, check_termination=10)
    return solver


def test_private_solver_has_what_the_tsc_calls():
    ext = getattr(setup(), "_solver", None)
    assert ext is not None, f"{WHAT}: OSQP() has no _solver after setup"
    for name in ("update_data_vec", "update_data_mat", "solve", "info", "solution"):
        assert hasattr(ext, name), f"{WHAT}: _solver has no {name}"
    ext.solve()
    for name in ("status_val", "status", "iter"):
        assert hasattr(ext.info, name), f"{WHAT}: _solver.info has no {name}"
    assert hasattr(ext.solution, "x"), f"{WHAT}: _solver.solution has no x"
    assert ext.info.status_val == osqp.SolverStatus.OSQP_SOLVED, f"{WHAT}: status {ext.info.status}"
    assert np.isfinite(osqp.constant("OSQP_INFTY")), f"{WHAT}: no OSQP_INFTY constant"


def test_private_path_gives_the_public_path_s_results_bit_for_bit():
    """The TSC's calls against OSQP.update + OSQP.solve, over a warm-started sequence."""
    infinity = osqp.constant("OSQP_INFTY")
    private, public = setup(), setup()
    for k in range(1, 6):
        p, q, a, lower, upper = small_qp(k)
        ext = private._solver
        ext.update_data_vec(q=q, l=np.maximum(lower, -infinity), u=np.minimum(upper, infinity))
        ext.update_data_mat(P_x=p.data, P_i=None, A_x=a.data, A_i=None)
        ext.solve()
        public.update(q=q, l=lower, u=upper, Px=p.data, Ax=a.data)
        result = public.solve(raise_error=False)
        assert ext.info.status_val == result.info.status_val == osqp.SolverStatus.OSQP_SOLVED, k
        assert ext.info.iter == result.info.iter, f"{WHAT}: iterations differ from the public path at QP {k}"
        assert ext.solution.x.tobytes() == result.x.tobytes(), f"{WHAT}: solution differs from the public path at QP {k}"
