"""The layers hold: every module's imports (lazy ones inside functions included) are read with
`ast` and checked against the rules below; a broken rule fails naming the file and the import.

Layers, from pyproject.toml's package-dir: core/ is the package `stepmpc` itself; codegen/,
runtime/ and sim/ each stand on the core only; app/ stands on all of them; experiments/ on top.
The runtime (the robot's process) also never imports casadi or pybullet, and the core neither.
"""

from __future__ import annotations

import ast
import tomllib
from pathlib import Path

import pytest

from stepmpc.config import REPO_ROOT

LAYER_OF_PACKAGE = {"stepmpc.codegen": "codegen", "stepmpc.runtime": "runtime", "stepmpc.sim": "sim",
                    "stepmpc.app": "app", "stepmpc.experiments": "experiments", "stepmpc": "core"}
MAY_IMPORT = {
    "core": {"core"},
    "codegen": {"core", "codegen"},
    "runtime": {"core", "runtime"},
    "sim": {"core", "sim"},
    "app": {"core", "codegen", "runtime", "sim", "app"},
    "experiments": {"core", "codegen", "runtime", "sim", "app", "experiments"},
}
FORBIDDEN_THIRD_PARTY = {"core": {"casadi", "pybullet"}, "runtime": {"casadi", "pybullet"}}


def package_folders() -> dict[str, str]:
    """Top-level package name -> folder, from pyproject.toml (e.g. stepmpc.runtime -> runtime)."""
    pyproject = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())
    return pyproject["tool"]["setuptools"]["package-dir"]


def layer_of(module: str) -> str | None:
    """The layer of a stepmpc module name, None for a module outside the project."""
    if module != "stepmpc" and not module.startswith("stepmpc."):
        return None
    for package, layer in LAYER_OF_PACKAGE.items():  # the longest names first, "stepmpc" last
        if module == package or module.startswith(package + "."):
            return layer
    raise AssertionError(module)


def module_name(path: Path, folders: dict[str, str]) -> str:
    """The dotted module name of a source file of the project."""
    relative = path.relative_to(REPO_ROOT)
    for package, folder in sorted(folders.items(), key=lambda item: -len(item[1])):
        try:
            inside = relative.relative_to(folder)
        except ValueError:
            continue
        parts = [package] + list(inside.with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        return ".".join(parts)
    raise AssertionError(f"{relative} is in no package of pyproject.toml")


def imported_modules(source: str, module: str, is_package: bool) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in `source`, wherever it stands."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")
                base = base[:len(base) - node.level + (1 if is_package else 0)]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module
            # `from . import pipeline` imports the module stepmpc.codegen.pipeline
            found += [(node.lineno, name)] if node.module else [(node.lineno, f"{name}.{a.name}") for a in node.names]
    return found


def module_exists(name: str, folders: dict[str, str]) -> bool:
    """Whether a stepmpc module name is a module or package of the source tree (a name after
    `from X import` may also be an attribute of X: then X must exist)."""
    for package, folder in sorted(folders.items(), key=lambda item: -len(item[0])):
        if name == package or name.startswith(package + "."):
            path = REPO_ROOT / folder / Path(*name[len(package):].lstrip(".").split(".")) if name != package \
                else REPO_ROOT / folder
            return path.with_suffix(".py").exists() or (path / "__init__.py").exists()
    return False


def violations(path: Path, source: str, folders: dict[str, str]) -> list[str]:
    """The broken rules of one file, each naming the file, the line and the import."""
    module = module_name(path, folders)
    layer = layer_of(module)
    relative = path.relative_to(REPO_ROOT)
    broken = []
    for line, name in imported_modules(source, module, path.name == "__init__.py"):
        target = layer_of(name)
        if target is not None and not (module_exists(name, folders) or module_exists(name.rpartition(".")[0], folders)):
            broken.append(f"{relative}:{line}: {name} is no module of the project")
        if target is not None and target not in MAY_IMPORT[layer]:
            broken.append(f"{relative}:{line}: {layer} imports {name} ({target})")
        if name.split(".")[0] in FORBIDDEN_THIRD_PARTY.get(layer, set()):
            broken.append(f"{relative}:{line}: {layer} imports {name}")
    return broken


def project_sources(folders: dict[str, str]) -> list[Path]:
    return sorted(p for folder in set(folders.values()) for p in (REPO_ROOT / folder).rglob("*.py"))


def test_every_module_keeps_to_its_layer():
    folders = package_folders()
    sources = project_sources(folders)
    assert len(sources) > 50  # the walk found the project
    broken = [v for path in sources for v in violations(path, path.read_text(), folders)]
    assert not broken, "imports across layers:\n" + "\n".join(broken)


@pytest.mark.parametrize("file, source", [
    ("runtime/lmpc.py", "def f():\n    from stepmpc.codegen.build import shared_library\n"),
    ("runtime/node.py", "from stepmpc.sim.emulator import Emulator\n"),
    ("runtime/controller.py", "import pybullet\n"),
    ("runtime/planner.py", "import casadi as ca\n"),
    ("codegen/formulation.py", "from stepmpc.runtime.lmpc import LmpcParameters\n"),
    ("codegen/cli.py", "from stepmpc.app.cli import print_json\n"),
    ("sim/cli.py", "from stepmpc.app import cli\n"),
    ("sim/node.py", "from ..runtime import controller\n"),
    ("core/model.py", "from stepmpc.sim.body import PybulletBody\n"),
    ("core/link.py", "from .app.session import run_session\n"),
    ("app/plots.py", "from stepmpc.experiments.figures import sweep_figure\n"),
    ("app/commands.py", "from .sim.body import PybulletBody\n"),
])
def test_a_broken_rule_is_named(file, source):
    """The check fails on each edge the layers forbid, naming the file."""
    broken = violations(REPO_ROOT / file, source, package_folders())
    assert broken and all(b.startswith(f"{file}:") for b in broken), broken


def test_allowed_imports_pass():
    folders = package_folders()
    assert not violations(REPO_ROOT / "runtime/node.py", "from .controller import Controller\n"
                          "from stepmpc.link import HardwareClient\n", folders)
    assert not violations(REPO_ROOT / "app/session.py", "from stepmpc.codegen.build import shared_library\n", folders)
