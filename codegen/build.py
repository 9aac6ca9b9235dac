"""`stepmpc build`: compile generated/ (the LMPC and the TSC) with CMake, natively or for aarch64
(Debian's cross gcc).

The build directory is BUILD_ROOT/lmpc-<target> (the checkout's gitignored build/, or for an installed
package the user's cache dir: `stepmpc.paths`; the layout is `stepmpc.lmpc_library`'s). A stamp file
holds the hash of the generated tree it was built from, so `ensure_built` rebuilds exactly when
generated/ changed. Processes that need the libraries at once (a campaign's sessions) build one at
a time: `ensure_built` holds an exclusive lock (BUILD_ROOT/lmpc-<target>.lock, flock) while it
checks and builds, so the others wait and find the build done (two that built the same directory
together each removed the other's files: "Directory not empty: CMakeFiles").
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import shutil
import subprocess
from pathlib import Path

from stepmpc.lmpc_library import (LIBRARIES, STAMP, TARGETS, build_dir, built_library, generated_dir,
                                  source_stamp, versioned_library)


class BuildError(RuntimeError):
    """CMake or the compiler failed, or a tool is missing; the message says which."""


def _stamp(source: Path) -> str:
    try:
        return source_stamp(source)
    except FileNotFoundError as err:
        raise BuildError(str(err)) from None


def _run(cmd: list[str], cwd: Path) -> None:
    result = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    if result.returncode != 0:
        raise BuildError(f"`{' '.join(cmd)}` failed:\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}")


def build(target: str = "native", source: Path | None = None, build_root: Path | None = None) -> Path:
    """Configure and build `source` (default generated/) for `target`; return the build dir."""
    if target not in TARGETS:
        raise BuildError(f"unknown target {target!r} (known: {', '.join(TARGETS)})")
    source = generated_dir(source)
    out = build_dir(target, build_root)
    tools = ["cmake"] + (["aarch64-linux-gnu-gcc"] if target == "aarch64" else [])
    missing = [t for t in tools if shutil.which(t) is None]
    if missing:
        raise BuildError(f"{', '.join(missing)} not found (apt-get install cmake gcc-aarch64-linux-gnu)")
    stamp = _stamp(source)
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    configure = ["cmake", "-S", str(source), "-B", str(out), "-DCMAKE_BUILD_TYPE=Release"]
    if target == "aarch64":
        configure.append(f"-DCMAKE_TOOLCHAIN_FILE={source / 'toolchain-aarch64.cmake'}")
    _run(configure, out)
    _run(["cmake", "--build", str(out), "-j", "2"], out)
    # The content-addressed copies that processes load (see stepmpc.lmpc_library).
    for solver, library in LIBRARIES.items():
        shutil.copy2(out / library, out / versioned_library(stamp, solver))
    (out / STAMP).write_text(json.dumps({"source": str(source), "stamp": stamp}) + "\n")
    return out


def shared_library(target: str = "native", source: Path | None = None, build_root: Path | None = None,
                   solver: str = "lmpc") -> Path:
    """The shared library of `solver` ("lmpc" or "tsc") built from the current generated tree,
    built first if needed."""
    ensure_built(target, source, build_root)
    return built_library(target, source, build_root, solver)


@contextlib.contextmanager
def build_lock(target: str = "native", build_root: Path | None = None):
    """Hold the exclusive lock of `target`'s build dir (module text) until the block ends."""
    out = build_dir(target, build_root)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out.parent / f"{out.name}.lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
        yield


def ensure_built(target: str = "native", source: Path | None = None, build_root: Path | None = None) -> Path:
    """The build dir for `target`, rebuilt first if it is missing or older than generated/ (one
    process at a time: module text)."""
    if built_library(target, source, build_root) is not None:
        return build_dir(target, build_root)
    with build_lock(target, build_root):
        if built_library(target, source, build_root) is not None:  # built while this one waited
            return build_dir(target, build_root)
        return build(target, source, build_root)
