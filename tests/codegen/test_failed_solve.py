"""After a solve that is not usable, get_solution returns the last usable solve's plan in full."""

import dataclasses

import numpy as np

from stepmpc.lmpc_abi import LmpcStatus


def test_failed_solve_returns_the_previous_plan_unchanged(solver, problems):
    good = solver.solve(problems[0])
    assert good.status.usable, good.status
    # A stance foot moved by 5 cm (a different c_t, so steps anchored at the new parameters would
    # show) and a terrain plane 1 m above it, which no step within delta_c_max reaches.
    x_t = problems[1].x_t.copy()
    x_t[12:14] += 0.05
    unreachable = dataclasses.replace(problems[1], x_t=x_t, plane_offset=problems[1].plane_offset + 1.0)
    failed = solver.solve(unreachable)
    assert failed.status == LmpcStatus.INFEASIBLE, failed.status
    for name in ("x", "u", "step1", "step2", "delta_c_1", "delta_c_2"):
        np.testing.assert_array_equal(getattr(failed, name), getattr(good, name), err_msg=name)
    assert solver.solve(problems[1]).status.usable  # and the next feasible problem solves


def test_a_cold_start_solves_the_given_problem(solver, problems):
    """`solve(params, cold_start=True)` forgets the warm start, not the parameters: it gives the
    plan of a solve right after init (it cleared the freshly packed parameters and failed)."""
    solver.solve(problems[5])  # a warm start to forget
    cold = solver.solve(problems[9], cold_start=True)
    solver.reset()
    fresh = solver.solve(problems[9])
    assert cold.status.usable, cold.status
    assert cold.iterations == fresh.iterations
    for name in ("x", "u", "step1", "step2"):
        np.testing.assert_array_equal(getattr(cold, name), getattr(fresh, name), err_msg=name)
