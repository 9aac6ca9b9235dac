"""Fixtures of the codegen tests: the QP functions, the generated solver and walking problems."""

import numpy as np
import pytest

from stepmpc.codegen import pipeline
from stepmpc.codegen.scenarios import walking_sequence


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
def vectors(problems, config):
    return np.array([p.pack(config.lmpc.horizon) for p in problems])
