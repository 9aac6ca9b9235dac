"""Where the product's files are, in a source checkout and in an installed package alike: the
default configuration, the generated C tree the runtime uses, where `stepmpc codegen` writes and
where `stepmpc build` builds.

In a source checkout (this file is core/paths.py beside pyproject.toml) they are the checkout's
config/, generated/ and build/, as the tests and `stepmpc codegen --check` expect. An installed
package ships the default configuration and the generated tree as package data (stepmpc/data/),
used read-only; what the user makes goes to the user's XDG base directories instead, never into
site-packages:

    $XDG_DATA_HOME/stepmpc/generated   `stepmpc codegen` output (default ~/.local/share/...);
                                       once it holds a tree, builds and the runtime use it
    $XDG_CACHE_HOME/stepmpc/build      `stepmpc build` and the library lookup (default ~/.cache/...)

Functions, not constants: the environment is read when a path is asked for.
"""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
# In the wheel this directory is site-packages/stepmpc; only the checkout names it core/.
IN_CHECKOUT = PACKAGE_DIR.name == "core" and (PACKAGE_DIR.parent / "pyproject.toml").is_file()
REPO_ROOT: Path | None = PACKAGE_DIR.parent if IN_CHECKOUT else None
PACKAGE_DATA = PACKAGE_DIR / "data"  # pyproject.toml maps config/ and generated/ here in the wheel
MANIFEST = "manifest.json"


def _xdg(variable: str, fallback: str) -> Path:
    value = os.environ.get(variable)
    # The XDG spec says a relative value is invalid and to be ignored.
    base = Path(value) if value and Path(value).is_absolute() else Path.home() / fallback
    return base / "stepmpc"


def default_config_dir() -> Path:
    """The shipped configuration: the checkout's config/, or the installed package's copy."""
    return REPO_ROOT / "config" if IN_CHECKOUT else PACKAGE_DATA / "config"


def packaged_generated_dir() -> Path:
    """The generated tree made from the default configuration: the checkout's generated/, or the
    installed package's read-only copy."""
    return REPO_ROOT / "generated" if IN_CHECKOUT else PACKAGE_DATA / "generated"


def codegen_output_dir() -> Path:
    """Where `stepmpc codegen` writes by default: generated/ in a checkout, else the user's data dir."""
    return REPO_ROOT / "generated" if IN_CHECKOUT else _xdg("XDG_DATA_HOME", ".local/share") / "generated"


def generated_dir() -> Path:
    """The generated tree that builds and the runtime use by default: generated/ in a checkout;
    in an installed package the user's codegen output once there is one, else the packaged tree."""
    if IN_CHECKOUT:
        return REPO_ROOT / "generated"
    user = codegen_output_dir()
    return user if (user / MANIFEST).is_file() else packaged_generated_dir()


def build_root() -> Path:
    """Where the LMPC library is built: build/ in a checkout, else the user's cache dir."""
    return REPO_ROOT / "build" if IN_CHECKOUT else _xdg("XDG_CACHE_HOME", ".cache") / "build"


def source_file(name: str) -> Path:
    """A project source named by its path in the checkout (e.g. "codegen/formulation.py", as the
    generated manifest names its inputs), where this installation holds it: the wheel puts core/
    at stepmpc/ and every other folder F at stepmpc/F (pyproject.toml's package-dir)."""
    if IN_CHECKOUT:
        return REPO_ROOT / name
    folder, _, inside = name.partition("/")
    return PACKAGE_DIR / inside if folder == "core" else PACKAGE_DIR / name
