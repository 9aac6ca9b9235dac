"""The embedded solver vs osqp-python (same algorithm) and vs proxsuite (independent), and the
constraints every solution must satisfy (Ding et al. 2022, eqs. (8)-(12))."""

import numpy as np
import pytest

from stepmpc.codegen.formulation import foot_rotation
from stepmpc.codegen.reference import ProxsuiteSolver, PythonLmpc
from stepmpc.lmpc_abi import LmpcStatus


@pytest.fixture(scope="module")
def solved(config, functions, solver, vectors, staged_vectors):
    """(p, C solution, C z, osqp-python z, proxsuite z, QP) for each problem: the gait linearised
    about (x_t, u_t), then its every fourth problem linearised per stage."""
    reference = PythonLmpc(config, functions)
    peer = ProxsuiteSolver(functions.n_variables, eps_abs=1e-9)
    solver.reset()
    out = []
    for p in np.vstack([vectors, staged_vectors]):
        sol = solver.solve_vector(p)
        qp = reference.qp_data(p)
        out.append((p, sol, solver.qp_solution(), reference.solve_qp(qp).x, peer.solve(qp), qp))
    return out


def test_all_solved(solved):
    assert all(s.status == LmpcStatus.SOLVED for _, s, *_ in solved)


def test_embedded_equals_osqp_python(solved):
    for _, _, z, z_py, _, _ in solved:
        assert np.max(np.abs(z - z_py)) <= 1e-6


# Accuracy OSQP reaches against the exact optimum at the configured eps_abs = eps_rel = 1e-5 (on
# the equilibrated QP; config/lmpc.toml: the loosest eps the closed loop loses nothing at) over
# these 200 problems, measured 2026-12-16: CoM positions <= 3.0e-4 m, steps <= 7.2e-4 m (median
# 2.8e-5), angular rates <= 9.3e-3 rad/s, forces <= 1.8 N, objective <= 2.9e-5 relative; at the
# earlier eps 1e-6 these were 3.3e-5 m, 1.4e-5 m (2.4e-6), 8.6e-4 rad/s, 0.2 N, 1.8e-6. The bounds
# below sit about 3 times above them and fail if the solver gets worse.
OBJECTIVE_REL_MAX = 1e-4
COM_POSITION_M_MAX = 1e-3
STATE_MAX = 3e-2
STEP_M_MAX, STEP_M_MEDIAN = 2e-3, 1e-4
FORCE_N_MAX = 5.0
# OSQP's primal residual in the constraints' own units (m, m/s, rad/s, N): at most 5.0e-4 in the
# dynamics and step jumps at eps 1e-5 (2-3e-5 at 1e-6).
CONSTRAINT_TOL = 2e-3


def test_embedded_vs_proxsuite(solved, functions, config):
    """In physical units (the QP's variables are scaled)."""
    n = config.lmpc.horizon
    steps = []
    for _, sol, z, _, z_px, qp in solved:
        p_full = qp.full_p()
        obj = lambda v: 0.5 * v @ (p_full @ v) + qp.q @ v  # noqa: E731
        assert abs(obj(z) - obj(z_px)) <= OBJECTIVE_REL_MAX * abs(obj(z_px))
        exact = functions.z_scale * z_px  # physical units
        dz = np.abs(functions.z_scale * z - exact)
        states = dz[:15 * n].reshape(n, 15)
        assert states[:, 0:3].max() <= COM_POSITION_M_MAX
        assert states.max() <= STATE_MAX
        np.testing.assert_allclose(sol.x[1:], exact[:15 * n].reshape(n, 15), atol=STATE_MAX)
        forces = np.abs(sol.u - exact[15 * n:21 * n].reshape(n, 6))[:, 0:3]
        assert forces.max() <= FORCE_N_MAX
        steps.append(dz[21 * n:].max())
    assert max(steps) <= STEP_M_MAX and np.median(steps) <= STEP_M_MEDIAN


def _plan(p, sol, horizon):
    from stepmpc.lmpc_abi import parameter_blocks

    b = parameter_blocks(horizon)
    return {name: p[block.slice].reshape(block.shape) for name, block in b.items()}


def test_constraints_hold(solved, solver, config):
    cfg = config.lmpc
    n = cfg.horizon
    tol = CONSTRAINT_TOL
    for p, sol, *_ in solved:
        par = _plan(p, sol, n)
        ts = float(par["ts"][0])
        eta = par["eta"]
        steps = np.flatnonzero(eta)
        normal = par["plane_normal"] / np.linalg.norm(par["plane_normal"])
        offset = par["plane_offset"][0] / np.linalg.norm(par["plane_normal"])
        c_t = par["x_t"][12:15]
        # Eq. (8): the stance foot jumps to step 1, then to step 2 (delta_c_2 from c_t).
        jumps = {k: target for k, target in zip(steps, (sol.delta_c_1, sol.delta_c_2))}
        c_now = np.zeros(3)
        for k in range(n):
            jump = np.zeros(3)
            if k in jumps:
                jump, c_now = jumps[k] - c_now, jumps[k]
            a, b, d = solver.srb_discrete(par["x_lin"][k], par["u_lin"][k], ts)  # stage k's point
            predicted = a @ sol.x[k] + b @ sol.u[k] + d + a[:, 12:15] @ jump
            assert np.max(np.abs(sol.x[k + 1] - predicted)) <= tol
            assert np.max(np.abs(sol.x[k + 1][12:15] - (c_t + c_now))) <= tol
        # Eq. (9), (10).
        for i, dc in enumerate((sol.delta_c_1, sol.delta_c_2), start=1):
            assert np.all(np.abs(dc) <= i * np.asarray(cfg.delta_c_max) + tol)
            assert abs(normal @ (c_t + dc) - offset) <= tol
        # Eq. (12) in the stance foot's frame.
        lh, lt = par["foot_lengths"]
        yaw_index = np.cumsum(eta).astype(int)
        for k in range(n):
            rot = np.asarray(foot_rotation(normal, par["foot_yaw"][yaw_index[k]]))
            f, m = rot.T @ sol.u[k][:3], rot.T @ sol.u[k][3:]
            scale = tol * max(1.0, abs(f[2]))
            assert -scale <= f[2] <= cfg.fz_max + scale
            assert abs(f[0]) <= cfg.friction * f[2] + scale and abs(f[1]) <= cfg.friction * f[2] + scale
            assert abs(m[0]) <= scale
            assert -f[2] * lt - scale <= m[1] <= f[2] * lh + scale
            assert abs(lt * f[1] - m[2]) <= cfg.friction * (m[1] + lt * f[2]) + scale
            assert abs(m[2] + lh * f[1]) <= cfg.friction * (lh * f[2] - m[1]) + scale
        # Eq. (11) for k = 1..N_le at a scheduled step.
        for k in range(1, cfg.n_leg_extension + 1):
            if eta[k]:
                target = sol.step1 if k == steps[0] else sol.step2
                assert np.all(np.abs((target - sol.x[k][0:3])[:2]) <= np.asarray(cfg.r_max) + tol)


def test_point_foot_has_no_moment(solver, problems, config):
    """Heel and toe lengths zero: the cone of eq. (12)-(13) leaves no moment (point foot)."""
    problem = problems[5]
    point = type(problem)(**{**problem.__dict__, "heel_length": 0.0, "toe_length": 0.0})
    solver.reset()
    sol = solver.solve(point)
    assert sol.status == LmpcStatus.SOLVED
    assert np.max(np.abs(sol.u[:, 3:])) <= 1e-2
    line = solver.solve(problem)
    assert np.max(np.abs(line.u[:, 4])) > 0.1  # the line foot uses its pitch moment


def test_two_steps_in_horizon(problems, solver):
    """A problem with two scheduled steps: step 2 is c_t + delta_c_2, and the state's c takes
    each step's value from its stage on."""
    two = [p for p in problems if p.eta.sum() == 2]
    assert two, "the synthetic gait must contain two-step problems"
    sol = solver.solve(two[0])
    k1, k2 = np.flatnonzero(two[0].eta)
    np.testing.assert_allclose(sol.step2, two[0].x_t[12:15] + sol.delta_c_2)
    np.testing.assert_allclose(sol.x[k1 + 1][12:15], sol.step1, atol=CONSTRAINT_TOL)
    np.testing.assert_allclose(sol.x[k2 + 1][12:15], sol.step2, atol=CONSTRAINT_TOL)
