"""SRB f, A, B, d (Ding et al. 2022, eqs. (3)-(7)): CasADi vs generated C vs numpy finite differences."""

import numpy as np
import pytest

from stepmpc.model import GRAVITY

TS = 0.04


def _rpy(theta):
    r, p, y = theta
    rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    return rz @ ry @ rx


def numpy_srb(x, u, mass, inertia):
    """Eq. (3) written independently: body inertia rotated into the world frame."""
    rot = _rpy(x[3:6])
    torque = np.cross(x[12:15] - x[0:3], u[0:3]) + u[3:6]
    return np.concatenate([x[6:9], x[9:12], u[0:3] / mass + [0, 0, -GRAVITY],
                           rot @ np.linalg.solve(inertia, rot.T @ torque), np.zeros(3)])


def _jacobian(fun, at, eps=1e-6):
    cols = []
    for i in range(at.size):
        step = np.zeros(at.size)
        step[i] = eps
        cols.append((fun(at + step) - fun(at - step)) / (2 * eps))
    return np.array(cols).T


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
        a_fd = np.eye(15) + TS * _jacobian(lambda v: numpy_srb(v, u, body.mass, body.inertia), x)
        b_fd = TS * _jacobian(lambda v: numpy_srb(x, v, body.mass, body.inertia), u)
        a, b, d = (np.asarray(m) for m in functions.discrete(x, u, TS))
        assert np.max(np.abs(a - a_fd)) <= 1e-6
        assert np.max(np.abs(b - b_fd)) <= 1e-6
        # Eq. (4) at the linearisation point is one forward-Euler step (eq. (7) with its + x_t).
        assert np.max(np.abs(a @ x + b @ u + d.ravel() - (x + TS * f))) <= 1e-9
