"""Fixtures of the codegen tests: the QP functions, the generated solver and walking problems."""

import numpy as np
import pytest

from stepmpc.codegen import pipeline
from stepmpc.codegen.scenarios import along_the_reference, walking_sequence


@pytest.fixture(scope="session")
def body(config):
    return pipeline.check_consistency(config)


@pytest.fixture(scope="session")
def functions(config, body):
    return pipeline.build_functions(config, body)


@pytest.fixture(scope="session")
def solver():
    from stepmpc.runtime.lmpc import LmpcSolver

    return LmpcSolver()


@pytest.fixture(scope="session")
def problems(config, body):
    """200 consecutive problems of the synthetic gait (seeded)."""
    foot = config.robot.foot
    return walking_sequence(200, config.lmpc.horizon, config.lmpc.nominal_ts, body.mass, body.com_height,
                            (foot.heel_length, foot.toe_length), seed=7)


@pytest.fixture(scope="session")
def staged_problems(problems, body):
    """Every fourth problem linearised per stage about a plan-like trajectory, the step's foot in c
    from its stage on (the runtime's "plan" setting; seeded)."""
    rng = np.random.default_rng(11)
    return [along_the_reference(p, body.mass, rng) for p in problems[::4]]


@pytest.fixture(scope="session")
def vectors(problems, config):
    """Packed `problems`: every stage linearised about (x_t, u_t), the paper's setting."""
    return np.array([p.pack(config.lmpc.horizon) for p in problems])


@pytest.fixture(scope="session")
def staged_vectors(staged_problems, config):
    return np.array([p.pack(config.lmpc.horizon) for p in staged_problems])
