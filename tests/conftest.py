"""Shared fixtures: the repository's configuration and robot model, loaded once per session, and
the LMPC library built from generated/ (the runtime loads it and never builds it)."""

import pytest

from stepmpc.config import load_config


@pytest.fixture(scope="session")
def config():
    return load_config()


@pytest.fixture(scope="session")
def robot(config):
    return config.robot


@pytest.fixture(scope="session")
def robot_model(robot):
    from stepmpc.model import RobotModel

    return RobotModel(robot)


@pytest.fixture(scope="session", autouse=True)
def lmpc_library():
    """The native LMPC library of the current generated tree, built first if missing or stale."""
    from stepmpc.codegen.build import shared_library

    return shared_library("native")
