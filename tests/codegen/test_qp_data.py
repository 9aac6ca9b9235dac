"""QP data from the generated C equals the QP CasADi builds in Python, in OSQP's CSC order; the
dynamics rows are eq. (8) with each stage linearised about its own point (numpy model)."""

from dataclasses import replace

import numpy as np
import pytest

from stepmpc.codegen.reference import PythonLmpc, numpy_rollout


@pytest.mark.parametrize("which", ["vectors", "staged_vectors"])
def test_c_qp_data_equals_casadi(functions, solver, request, which):
    for p in request.getfixturevalue(which)[::10]:
        c = solver.qp_data(p)
        py = functions.qp_data(p=p)
        for name, key in (("P", "P_x"), ("A", "A_x")):
            expected = np.asarray(py[name].nonzeros())
            assert c[key].shape == expected.shape
            np.testing.assert_array_max_ulp(c[key], expected, maxulp=4)
        for name in ("q", "l", "u"):
            np.testing.assert_array_max_ulp(c[name], np.asarray(py[name]).ravel(), maxulp=4)


def test_every_stage_at_x_t_is_the_papers_qp(functions, problems, config):
    """x_lin_k = x_t, u_lin_k = u_t given explicitly packs to the paper's vector (x_lin None)."""
    n = config.lmpc.horizon
    for problem in problems[::25]:
        explicit = replace(problem, x_lin=np.tile(problem.x_t, (n, 1)), u_lin=np.tile(problem.u_t, (n, 1)))
        np.testing.assert_array_equal(explicit.pack(n), problem.pack(n))


def _dynamics_residual(config, functions, body, params, rollout_params, rng):
    """Eq. (8)'s rows of the QP of `params` at a z rolled out in numpy under the linearisation of
    `rollout_params`, relative to the rows' size."""
    n = config.lmpc.horizon
    u = np.array([0.0, 0.0, body.mass * 9.81, 0.0, 0.0, 0.0]) + rng.normal(0.0, [20, 20, 30, 2, 2, 1], (n, 6))
    dc1, dc2 = rng.normal(0.0, 0.1, 3), rng.normal(0.0, 0.2, 3)
    xs = numpy_rollout(rollout_params, u, dc1, dc2, body.mass, body.inertia)
    z = np.concatenate([xs[1:].ravel(), u.ravel(), dc1, dc2]) / functions.z_scale
    qp = PythonLmpc.qp_data_of(functions, params.pack(n))
    first, count = functions.row_blocks["dynamics"]
    rows = slice(first, first + count)
    a = qp.A.tocsr()[rows]
    scale = abs(a) @ np.abs(z) + np.abs(qp.l[rows])
    return np.max(np.abs(a @ z - qp.l[rows]) / np.maximum(scale, 1e-12))  # 0/0 in rows of zeros


def test_dynamics_rows_follow_each_stages_linearisation(config, functions, body, problems, staged_problems):
    rng = np.random.default_rng(5)
    for problem in problems[::50]:  # the paper's: every stage about (x_t, u_t)
        assert _dynamics_residual(config, functions, body, problem, problem, rng) <= 1e-7
    for staged in staged_problems[::10]:
        assert _dynamics_residual(config, functions, body, staged, staged, rng) <= 1e-7
        # The rollout about (x_t, u_t) does not satisfy it: the check sees the stage points.
        paper = replace(staged, x_lin=None, u_lin=None)
        assert _dynamics_residual(config, functions, body, staged, paper, rng) > 1e-2
