"""Where the generated solvers' shared libraries (the LMPC's and the TSC's, both from the one CMake
project of generated/) are built, and how a process finds the ones built from the current
generated tree, without building anything (`stepmpc build`, in `stepmpc.codegen.build`, writes
this layout; the runtime only reads it). The default tree and BUILD_ROOT are `stepmpc.paths`': the
checkout's generated/ and build/, or for an installed package the user's.

    BUILD_ROOT/lmpc-TARGET/                       the CMake build of generated/ for TARGET
    BUILD_ROOT/lmpc-TARGET/stepmpc-build-stamp    JSON {source, stamp}: the tree it was built from
    BUILD_ROOT/lmpc-TARGET/libstepmpc_lmpc-HASH.so  a content-addressed copy of each library (and
    BUILD_ROOT/lmpc-TARGET/libstepmpc_tsc-HASH.so   of the TSC's): a process that already loaded an
        older build of the same path would otherwise get the old code back from dlopen
    BUILD_ROOT/lmpc-TARGET/libstepmpc_daqp.so     DAQP, which both load from their own directory
        ($ORIGIN): one copy in a process that loads both (not content-addressed: it is the vendored
        DAQP, which changes only with its version)
"""

from __future__ import annotations

import ctypes
import hashlib
import json
from pathlib import Path

import numpy as np

from . import paths

TARGETS = ("native", "aarch64")
STAMP = "stepmpc-build-stamp"
LIBRARIES = {"lmpc": "libstepmpc_lmpc.so", "tsc": "libstepmpc_tsc.so"}  # by solver


class LibraryNotBuilt(RuntimeError):
    """No usable library of a generated solver: none built from the current generated tree (the
    message names the command to run), or one that does not load or does not fit."""


_DOUBLE_P = ctypes.POINTER(ctypes.c_double)


class SolverLibrary:
    """A generated solver's shared library, loaded, with the layout functions its C API shares
    (generated/include/stepmpc_lmpc.h, stepmpc_tsc.h): PREFIX_dimension(i), PREFIX_workspace_size()
    in bytes and PREFIX_offset(block), a block's byte offset in the workspace. `title` names the
    solver in errors ("LMPC", "TSC"); LibraryNotBuilt if the file does not load."""

    def __init__(self, path: Path, prefix: str, title: str):
        try:
            self.lib = ctypes.CDLL(str(path))
        except OSError as err:
            raise LibraryNotBuilt(f"cannot load the {title} library {path}: {err}") from None
        self._dimension = getattr(self.lib, f"{prefix}_dimension")
        self._dimension.restype = ctypes.c_int
        self._workspace_size = getattr(self.lib, f"{prefix}_workspace_size")
        self._workspace_size.restype = ctypes.c_ulong
        self._offset = getattr(self.lib, f"{prefix}_offset")
        self._offset.restype = ctypes.c_long
        self._offset.argtypes = [ctypes.c_int]

    def dimensions(self, count: int) -> tuple[int, ...]:
        """PREFIX_dimension(0 .. count-1): what each index means is the solver's header's."""
        return tuple(self._dimension(i) for i in range(count))

    def offset(self, block: int) -> int:
        """Byte offset of workspace block `block` (the header's enumeration)."""
        return self._offset(block)

    def new_workspace(self) -> ctypes.Array:
        """A zeroed buffer of the workspace's size, for the solver's init."""
        return ctypes.create_string_buffer(self._workspace_size())

    def view(self, workspace: ctypes.Array, block: int, *shape: int) -> np.ndarray:
        """A float64 array of `shape` over workspace block `block`, sharing its memory (C order)."""
        ptr = ctypes.cast(ctypes.addressof(workspace) + self._offset(block), _DOUBLE_P)
        return np.ctypeslib.as_array(ptr, shape=shape)


def generated_dir(source: Path | None = None) -> Path:
    return Path(source or paths.generated_dir()).resolve()


def build_dir(target: str, build_root: Path | None = None) -> Path:
    return Path(build_root or paths.build_root()) / f"lmpc-{target}"


def source_stamp(source: Path) -> str:
    """Hash of the generated tree (its manifest lists every file's hash) and of where it is.
    FileNotFoundError if the tree has no manifest."""
    manifest = Path(source) / paths.MANIFEST
    if not manifest.exists():
        raise FileNotFoundError(f"{manifest} is missing: run `stepmpc codegen` first")
    return hashlib.sha256(manifest.read_bytes() + str(Path(source).resolve()).encode()).hexdigest()


def versioned_library(stamp: str, solver: str = "lmpc") -> str:
    return LIBRARIES[solver].replace(".so", f"-{stamp[:16]}.so")


def built_library(target: str = "native", source: Path | None = None, build_root: Path | None = None,
                  solver: str = "lmpc") -> Path | None:
    """The library of `solver` ("lmpc" or "tsc") built from the current `source` tree (default
    generated/), or None when it is missing or was built from another tree."""
    source = generated_dir(source)
    out = build_dir(target, build_root)
    try:
        stamp = json.loads((out / STAMP).read_text())["stamp"]
        current = source_stamp(source)
    except (OSError, ValueError, KeyError):
        return None
    library = out / versioned_library(stamp, solver)
    return library if stamp == current and library.exists() else None


def current_library(source: Path | None = None, build_root: Path | None = None, solver: str = "lmpc") -> Path:
    """The native library of `solver` built from the current generated tree; LibraryNotBuilt
    otherwise."""
    library = built_library("native", source, build_root, solver)
    if library is None:
        raise LibraryNotBuilt(f"no {solver.upper()} library built from {generated_dir(source)} in "
                              f"{build_dir('native', build_root)}: run `stepmpc build`")
    return library
