"""Shared fixtures: the repository's configuration and robot model, loaded once per session;
private copies of config/ to edit; `shipped_scenario`, an argument that runs a test once per
scenario in config/scenarios/; the LMPC library built from generated/ (the runtime loads it and
never builds it)."""

from __future__ import annotations

import re
import shutil
import tomllib
from pathlib import Path
from typing import Any, Callable

import pytest
import tomli_w

from stepmpc.config import REPO_ROOT, load_config
from stepmpc.config.scenario import scenario_dir

_KEY_PART = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?$")


def _key_path(dotted: str) -> list[str | int]:
    """`link[0].inertia.ixx` -> ["link", 0, "inertia", "ixx"] (the syntax of `stepmpc --set`)."""
    path: list[str | int] = []
    for part in dotted.split("."):
        match = _KEY_PART.match(part)
        assert match, f"bad key {dotted!r}"
        path.append(match.group(1))
        if match.group(2) is not None:
            path.append(int(match.group(2)))
    return path


class ConfigCopy:
    """A private copy of the repository's config/ in `directory`. Its files are edited through
    their parsed TOML, never by matching a value's text, so that an edit lands whatever values
    the shipped files hold (a user who makes the torso 1 kg heavier breaks no test)."""

    def __init__(self, directory: Path):
        shutil.copytree(REPO_ROOT / "config", directory)
        self.directory = directory

    def read(self, file: str) -> dict[str, Any]:
        """The parsed TOML of `file` (relative to the config directory: `robot.toml`,
        `scenarios/walk.toml`)."""
        with (self.directory / file).open("rb") as stream:
            return tomllib.load(stream)

    def edit(self, file: str, changes: dict[str, Any]) -> None:
        """Give each dotted key of `file` (`foot.toe_length`, `link[0].mass`) its new value: a
        callable is applied to the key's current value, None removes the key (TOML has no null).
        The table that holds the key must exist; the key itself may be new. The rewritten file
        keeps no comments (it is a test's throwaway copy)."""
        data = self.read(file)
        for dotted, value in changes.items():
            *parents, last = _key_path(dotted)
            node: Any = data
            for key in parents:
                node = node[key]
            if value is None:
                del node[last]
            elif callable(value):
                node[last] = value(node[last])
            else:
                node[last] = value
        (self.directory / file).write_text(tomli_w.dumps(data))

    def link_index(self, name: str) -> int:
        """The index of the robot.toml [[link]] named `name`."""
        names = [link["name"] for link in self.read("robot.toml")["link"]]
        return names.index(name)


@pytest.fixture
def config_copy(tmp_path) -> Callable[..., ConfigCopy]:
    """`config_copy({"hardware.toml": {"latency_ticks": 2}})`: a ConfigCopy in tmp_path/config
    with those edits (or in tmp_path/NAME/config with `name=NAME`, for several in one test)."""

    def make(changes: dict[str, dict[str, Any]] | None = None, name: str | None = None) -> ConfigCopy:
        copy = ConfigCopy((tmp_path / name if name else tmp_path) / "config")
        for file, file_changes in (changes or {}).items():
            copy.edit(file, file_changes)
        return copy

    return make


def pytest_generate_tests(metafunc):
    # A glob, not a list: a scenario added to config/scenarios/ is tested without editing a test.
    if "shipped_scenario" in metafunc.fixturenames:
        names = sorted(path.stem for path in scenario_dir(REPO_ROOT / "config").glob("*.toml"))
        metafunc.parametrize("shipped_scenario", names)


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
