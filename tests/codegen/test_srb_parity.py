"""SRB f, A, B, d (Ding et al. 2022, eqs. (3)-(7)): CasADi vs generated C vs numpy finite differences."""

import numpy as np
import pytest

from stepmpc.codegen.reference import numpy_srb, numpy_srb_discrete

TS = 0.04


@pytest.fixture
def points():
    rng = np.random.default_rng(3)
    out = []
    for _ in range(5):
        x = rng.normal(0, 0.3, 15)
        x[2] += 0.6
        u = np.r_[rng.normal(0, 30, 2), 240 + rng.normal(0, 30), rng.normal(0, 3, 3)]
        out.append((x, u))
    return out


def test_c_matches_casadi(functions, solver, points):
    for x, u in points:
        assert np.max(np.abs(solver.srb_dynamics(x, u) - np.asarray(functions.dynamics(x, u)).ravel())) <= 1e-12
        a_c, b_c, d_c = solver.srb_discrete(x, u, TS)
        a, b, d = (np.asarray(m) for m in functions.discrete(x, u, TS))
        assert np.max(np.abs(a_c - a)) <= 1e-12
        assert np.max(np.abs(b_c - b)) <= 1e-12
        assert np.max(np.abs(d_c - d.ravel())) <= 1e-12


def test_against_finite_differences(functions, body, points):
    for x, u in points:
        f = numpy_srb(x, u, body.mass, body.inertia)
        assert np.max(np.abs(np.asarray(functions.dynamics(x, u)).ravel() - f)) <= 1e-9
        a_fd, b_fd, _ = numpy_srb_discrete(x, u, TS, body.mass, body.inertia)
        a, b, d = (np.asarray(m) for m in functions.discrete(x, u, TS))
        assert np.max(np.abs(a - a_fd)) <= 1e-6
        assert np.max(np.abs(b - b_fd)) <= 1e-6
        # Eq. (4) at the linearisation point is one forward-Euler step (eq. (7) with its + x_t).
        assert np.max(np.abs(a @ x + b @ u + d.ravel() - (x + TS * f))) <= 1e-9
