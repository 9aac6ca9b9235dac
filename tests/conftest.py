"""Shared fixtures: the repository's configuration and robot model, loaded once per session."""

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
