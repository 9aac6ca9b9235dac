"""Bad parameters get a ValueError naming the parameter from the binding, not a crash."""

import dataclasses

import numpy as np
import pytest


@pytest.mark.parametrize("change, name", [
    (lambda p: {"x_t": np.r_[p.x_t[:3], np.nan, p.x_t[4:]]}, "x_t"),
    (lambda p: {"x_ref": p.x_ref[:-1]}, "x_ref"),
    (lambda p: {"u_t": np.zeros(5)}, "u_t"),
    (lambda p: {"eta": np.ones_like(p.eta)}, "eta"),
    (lambda p: {"eta": np.full_like(p.eta, 0.5)}, "eta"),
    (lambda p: {"ts": 0.0}, "ts"),
    (lambda p: {"plane_normal": np.array([1.0, 0.0, 0.0])}, "plane_normal"),
    (lambda p: {"heel_length": -0.01}, "heel_length"),
    (lambda p: {"nominal_steps": np.full((2, 3), np.inf)}, "nominal_steps"),
])
def test_bad_parameter_named(solver, problems, change, name):
    bad = dataclasses.replace(problems[0], **change(problems[0]))
    with pytest.raises(ValueError, match=name):
        solver.solve(bad)
    assert solver.solve(problems[0]).status.usable  # the solver still works afterwards


def test_bad_vector(solver, vectors):
    with pytest.raises(ValueError, match="shape"):
        solver.solve_vector(vectors[0][:-1])
    from stepmpc.lmpc_abi import parameter_blocks

    p = vectors[0].copy()
    p[parameter_blocks(solver.horizon)["u_lin"].offset + 5] = np.nan
    with pytest.raises(ValueError, match="u_lin"):
        solver.solve_vector(p)


def test_a_library_that_does_not_load_is_named(tmp_path):
    from stepmpc.lmpc_library import LibraryNotBuilt
    from stepmpc.runtime.lmpc import LmpcSolver

    with pytest.raises(LibraryNotBuilt, match="cannot load the LMPC library .*missing.so"):
        LmpcSolver(tmp_path / "missing.so")
