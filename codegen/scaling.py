"""Fixed Ruiz equilibration of the LMPC's QP, computed once at codegen and baked into the
generated QP data (OSQP's own scaling is then switched off).

OSQP with scaling on recomputes its Ruiz scaling at every matrix update, about 4 us per
iteration of it on this QP, on every control tick. The QP's matrices change little from tick
to tick, so the scaling of one representative problem (`pipeline.setup_parameters`) serves all:

    P~ = c D P D,   q~ = c D q,   A~ = E A D,   l~ = E l,   u~ = E u,   z = D z~

with D (n), E (m) diagonal and c > 0 the cost scale; infinite bounds stay infinite. The algorithm
is OSQP's (Stellato et al. 2020, sec. 5.1): alternate 1/sqrt of the KKT matrix's column inf-norms,
then scale the cost by the inverse of max(mean column inf-norm of P, |q|_inf).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.sparse as sp

MIN_SCALING, MAX_SCALING = 1e-4, 1e4  # OSQP's limits


@dataclass(frozen=True)
class Scaling:
    d: np.ndarray  # (n) variable scaling: z = d * z~
    e: np.ndarray  # (m) constraint scaling
    c: float       # cost scaling


def _inv_sqrt_norm(norms: np.ndarray) -> np.ndarray:
    norms = np.where(norms < MIN_SCALING, 1.0, np.minimum(norms, MAX_SCALING))
    return 1.0 / np.sqrt(norms)


def _col_inf_norms(m: sp.csc_matrix) -> np.ndarray:
    return np.asarray(abs(m).max(axis=0).todense()).ravel()


def ruiz(p_upper: sp.csc_matrix, q: np.ndarray, a: sp.csc_matrix, iterations: int) -> Scaling:
    """Ruiz scaling of min 1/2 z'Pz + q'z s.t. l <= Az <= u (P given as its upper triangle)."""
    n, m = a.shape[1], a.shape[0]
    p = (p_upper + sp.triu(p_upper, 1).T).tocsc()
    a = a.tocsc()
    q = q.copy()
    d, e, c = np.ones(n), np.ones(m), 1.0
    for _ in range(iterations):
        d_step = _inv_sqrt_norm(np.maximum(_col_inf_norms(p), _col_inf_norms(a)))
        e_step = _inv_sqrt_norm(_col_inf_norms(a.T.tocsc()))
        p = (sp.diags(d_step) @ p @ sp.diags(d_step)).tocsc()
        a = (sp.diags(e_step) @ a @ sp.diags(d_step)).tocsc()
        q = d_step * q
        d, e = d * d_step, e * e_step
        cost_norm = max(float(np.mean(_col_inf_norms(p))), float(np.max(np.abs(q))))
        c_step = 1.0 / min(max(cost_norm, MIN_SCALING), MAX_SCALING)
        p, q, c = p * c_step, q * c_step, c * c_step
    return Scaling(d, e, c)


def apply(qp_data: ca.Function, scaling: Scaling, infinity: float) -> ca.Function:
    """qp_data with its outputs scaled as in the module docstring (same name, same patterns)."""
    p = ca.SX.sym("p", qp_data.size1_in(0))
    big_p, q, big_a, lower, upper = qp_data(p)
    d, e = ca.DM(scaling.d), ca.DM(scaling.e)
    p_scaled = scaling.c * (ca.diag(d) @ big_p @ ca.diag(d))
    a_scaled = ca.diag(e) @ big_a @ ca.diag(d)
    # Exact copies of the patterns, not whatever the products simplify to.
    p_scaled = ca.project(p_scaled, big_p.sparsity())
    a_scaled = ca.project(a_scaled, big_a.sparsity())

    def bound(b):  # an infinite bound (a constant +-infinity) stays infinite
        return ca.vertcat(*[b[i] if _is_constant_infinite(b[i], infinity) else e[i] * b[i]
                            for i in range(b.numel())])

    return ca.Function(qp_data.name(), [p], [p_scaled, scaling.c * d * q, a_scaled, bound(lower), bound(upper)],
                       qp_data.name_in(), qp_data.name_out())


def _is_constant_infinite(x: ca.SX, infinity: float) -> bool:
    return bool(x.is_constant() and abs(float(ca.DM(x))) >= infinity)
