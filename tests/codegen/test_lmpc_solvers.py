"""The generated LMPC's two solvers (`lmpc.solver`: "osqp", ADMM on the sparse QP; "condensed_daqp",
the states condensed out and the dense QP solved by DAQP) against the sparse QP's exact solution
(proxsuite at eps_abs 1e-9), each at its own documented tolerance (parametrised over the solvers,
as qpsolvers' tests are); and the contract the condensed path shares with the OSQP one: the same
solution layout, failures that keep the last plan, cold starts, one DAQP in the process."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from dataclasses import dataclass

import numpy as np
import pytest

from stepmpc.codegen.reference import ProxsuiteSolver, PythonLmpc
from stepmpc.lmpc_abi import LmpcStatus


@dataclass(frozen=True)
class Tolerance:
    """Largest errors against the exact plan, physical units; residual: the largest violation of
    l <= Az <= u in the QP's (equilibrated) rows."""

    objective_rel: float
    com_m: float
    state: float      # any state component (m, rad, m/s, rad/s)
    force_n: float
    step_m: float
    residual: float


TOLERANCES = {
    # OSQP at the configured eps 1e-5 (test_solver_parity.py documents the measured figures).
    "osqp": Tolerance(objective_rel=1e-4, com_m=1e-3, state=3e-2, force_n=5.0, step_m=2e-3, residual=2e-3),
    # DAQP solves the condensed QP exactly; over these 250 problems, measured 2026-12-17: CoM
    # <= 6.2e-9 m, states <= 6.2e-8, forces <= 5e-5 N, steps <= 4.3e-9 m, objective <= 1.2e-10
    # relative, residual <= 7.4e-14 (most of it proxsuite's own eps 1e-9, and rounding in the
    # condensing). The bounds sit 25-100 times above them.
    "condensed_daqp": Tolerance(objective_rel=3e-9, com_m=2e-7, state=2e-6, force_n=2e-3, step_m=2e-7,
                                residual=1e-11),
}


@pytest.fixture(scope="module")
def solvers(solver):
    from stepmpc.runtime.lmpc import LmpcSolver

    return {"osqp": solver, "condensed_daqp": LmpcSolver(solver.library_path, solver="condensed_daqp")}


@pytest.fixture(scope="module")
def exact(config, functions, vectors, staged_vectors):
    """(p, QP, exact z) per problem: the gait, then every fourth problem linearised per stage."""
    reference = PythonLmpc(config, functions)
    peer = ProxsuiteSolver(functions.n_variables, eps_abs=1e-9)
    out = []
    for p in np.vstack([vectors, staged_vectors]):
        qp = reference.qp_data(p)
        out.append((p, qp, peer.solve(qp)))
    return out


@pytest.mark.parametrize("name", list(TOLERANCES))
def test_plans_match_the_exact_solution(name, solvers, exact, functions, config):
    tol, lmpc, n = TOLERANCES[name], solvers[name], config.lmpc.horizon
    lmpc.reset()
    for p, qp, z_exact in exact:
        sol = lmpc.solve_vector(p)
        assert sol.status == LmpcStatus.SOLVED, sol.status
        z = lmpc.qp_solution()
        p_full = qp.full_p()
        objective = lambda v: 0.5 * v @ (p_full @ v) + qp.q @ v  # noqa: E731
        assert abs(objective(z) - objective(z_exact)) <= tol.objective_rel * abs(objective(z_exact))
        az = qp.A @ z
        assert max(np.max(az - qp.u), np.max(qp.l - az)) <= tol.residual
        plan = functions.z_scale * z_exact  # physical
        states = plan[:15 * n].reshape(n, 15)
        # The binding's solution (x_0 = x_t, then x_1..x_N; u; the steps) in the OSQP path's layout.
        np.testing.assert_array_equal(sol.x[0], p[:15])
        assert np.max(np.abs(sol.x[1:, 0:3] - states[:, 0:3])) <= tol.com_m
        assert np.max(np.abs(sol.x[1:] - states)) <= tol.state
        assert np.max(np.abs(sol.u - plan[15 * n:21 * n].reshape(n, 6))[:, 0:3]) <= tol.force_n
        assert np.max(np.abs(np.r_[sol.delta_c_1, sol.delta_c_2] - plan[21 * n:])) <= tol.step_m
        np.testing.assert_allclose(sol.step1, p[12:15] + sol.delta_c_1)


def test_condensed_warm_start_takes_few_active_set_changes(solvers, vectors):
    """From the previous active set, DAQP changes it at most a few times a solve on the gait
    (it adds the equality rows; an ADMM solve takes about 25 iterations)."""
    lmpc = solvers["condensed_daqp"]
    lmpc.reset()
    iterations = [lmpc.solve_vector(p).iterations for p in vectors]
    assert np.median(iterations) <= 2 and max(iterations) <= 20


@pytest.mark.parametrize("name", list(TOLERANCES))
def test_failed_solve_keeps_the_last_plan(name, solvers, problems):
    """After a solve that is not usable, the solution is the last usable solve's plan in full."""
    lmpc = solvers[name]
    good = lmpc.solve(problems[0], cold_start=True)
    assert good.status.usable, good.status
    # A stance foot moved by 5 cm (a different c_t, so steps anchored at the new parameters would
    # show) and a terrain plane 1 m above it, which no step within delta_c_max reaches.
    x_t = problems[1].x_t.copy()
    x_t[12:14] += 0.05
    unreachable = dataclasses.replace(problems[1], x_t=x_t, plane_offset=problems[1].plane_offset + 1.0)
    failed = lmpc.solve(unreachable)
    assert failed.status == LmpcStatus.INFEASIBLE, failed.status
    for field in ("x", "u", "step1", "step2", "delta_c_1", "delta_c_2"):
        np.testing.assert_array_equal(getattr(failed, field), getattr(good, field), err_msg=field)
    assert lmpc.solve(problems[1]).status.usable  # and the next feasible problem solves


@pytest.mark.parametrize("name", list(TOLERANCES))
def test_a_cold_start_solves_the_given_problem(name, solvers, problems):
    """`solve(params, cold_start=True)` forgets the warm start, not the parameters: it gives the
    plan of a solve right after a reset."""
    lmpc = solvers[name]
    lmpc.solve(problems[5])  # a warm start to forget
    cold = lmpc.solve(problems[9], cold_start=True)
    lmpc.reset()
    fresh = lmpc.solve(problems[9])
    assert cold.status.usable, cold.status
    assert cold.iterations == fresh.iterations
    for field in ("x", "u", "step1", "step2"):
        np.testing.assert_array_equal(getattr(cold, field), getattr(fresh, field), err_msg=field)


def test_an_unknown_solver_is_named(solver):
    from stepmpc.runtime.lmpc import LmpcSolver

    with pytest.raises(ValueError, match="qpoases"):
        LmpcSolver(solver.library_path, solver="qpoases")


def test_one_daqp_in_a_process_with_both_solvers(solver):
    """The LMPC's and the TSC's libraries both use DAQP from libstepmpc_daqp.so (neither carries a
    copy): a process that loads both maps it once."""
    build = solver.library_path.parent
    for library in ("libstepmpc_lmpc.so", "libstepmpc_tsc.so", "libstepmpc_daqp.so"):
        symbols = subprocess.run(["nm", "-D", "--defined-only", str(build / library)], capture_output=True,
                                 text=True, check=True).stdout
        assert ("daqp_solve" in symbols) == (library == "libstepmpc_daqp.so"), library
    script = ("import sys; from stepmpc.config import load_config; from stepmpc.model import RobotModel; "
              "from stepmpc.runtime.lmpc import LmpcSolver; from stepmpc.runtime.tsc_generated import GeneratedTsc; "
              "c = load_config(); s = LmpcSolver(solver='condensed_daqp'); t = GeneratedTsc(RobotModel(c.robot), c.tsc); "
              "maps = open('/proc/self/maps').read().split(chr(10)); "
              "print(len({line.split()[-1] for line in maps if 'libstepmpc_daqp' in line}))")
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "1"
