"""`stepmpc build`: compile generated/ with CMake, natively or for aarch64 (Debian's cross gcc).

The build directory is build/lmpc-<target> (gitignored). A stamp file holds the hash of the
generated tree it was built from, so `ensure_built` rebuilds exactly when generated/ changed.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
from pathlib import Path

from stepmpc.config import REPO_ROOT

TARGETS = ("native", "aarch64")
STAMP = "stepmpc-build-stamp"
SHARED_LIBRARY = "libstepmpc_lmpc.so"


class BuildError(RuntimeError):
    """CMake or the compiler failed, or a tool is missing; the message says which."""


def build_dir(target: str, build_root: Path | None = None) -> Path:
    return Path(build_root or REPO_ROOT / "build") / f"lmpc-{target}"


def source_stamp(source: Path) -> str:
    """Hash of the generated tree (its manifest lists every file's hash)."""
    manifest = Path(source) / "manifest.json"
    if not manifest.exists():
        raise BuildError(f"{manifest} is missing: run `stepmpc codegen` first")
    return hashlib.sha256(manifest.read_bytes() + str(Path(source).resolve()).encode()).hexdigest()


def _run(cmd: list[str], cwd: Path) -> None:
    result = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    if result.returncode != 0:
        raise BuildError(f"`{' '.join(cmd)}` failed:\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}")


def build(target: str = "native", source: Path | None = None, build_root: Path | None = None) -> Path:
    """Configure and build `source` (default generated/) for `target`; return the build dir."""
    if target not in TARGETS:
        raise BuildError(f"unknown target {target!r} (known: {', '.join(TARGETS)})")
    source = Path(source or REPO_ROOT / "generated").resolve()
    out = build_dir(target, build_root)
    tools = ["cmake"] + (["aarch64-linux-gnu-gcc"] if target == "aarch64" else [])
    missing = [t for t in tools if shutil.which(t) is None]
    if missing:
        raise BuildError(f"{', '.join(missing)} not found (apt-get install cmake gcc-aarch64-linux-gnu)")
    stamp = source_stamp(source)
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    configure = ["cmake", "-S", str(source), "-B", str(out), "-DCMAKE_BUILD_TYPE=Release"]
    if target == "aarch64":
        configure.append(f"-DCMAKE_TOOLCHAIN_FILE={source / 'toolchain-aarch64.cmake'}")
    _run(configure, out)
    _run(["cmake", "--build", str(out), "-j", "2"], out)
    # A content-addressed copy: a process that already loaded an older build of the same path
    # would otherwise get the old code back from dlopen.
    shutil.copy2(out / SHARED_LIBRARY, out / _versioned_library(stamp))
    (out / STAMP).write_text(json.dumps({"source": str(source), "stamp": stamp}) + "\n")
    return out


def _versioned_library(stamp: str) -> str:
    return SHARED_LIBRARY.replace(".so", f"-{stamp[:16]}.so")


def shared_library(target: str = "native", source: Path | None = None, build_root: Path | None = None) -> Path:
    """The shared library built from the current generated tree, built first if needed."""
    out = ensure_built(target, source, build_root)
    return out / _versioned_library(json.loads((out / STAMP).read_text())["stamp"])


def is_current(target: str, source: Path | None = None, build_root: Path | None = None) -> bool:
    source = Path(source or REPO_ROOT / "generated").resolve()
    out = build_dir(target, build_root)
    stamp_file = out / STAMP
    if not stamp_file.exists():
        return False
    try:
        stamp = json.loads(stamp_file.read_text())["stamp"]
    except (ValueError, KeyError):
        return False
    return stamp == source_stamp(source) and (out / _versioned_library(stamp)).exists()


def ensure_built(target: str = "native", source: Path | None = None, build_root: Path | None = None) -> Path:
    """The build dir for `target`, rebuilt first if it is missing or older than generated/."""
    if is_current(target, source, build_root):
        return build_dir(target, build_root)
    return build(target, source, build_root)
