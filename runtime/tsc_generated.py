"""The task-space controller as generated C: a thin ctypes binding to the library `stepmpc build`
builds from generated/ (`stepmpc codegen`), with `TaskSpaceController`'s interface (no casadi and
no Pinocchio here: the C computes the full-body terms itself).

    tsc = GeneratedTsc(model, cfg)          # loads libstepmpc_tsc.so
    result = tsc.solve(q, v, ref)           # TscReference -> TscResult, every control tick

The QP is the one of `stepmpc.runtime.tsc` (eq. (14) of Ding et al. 2022, sec. III-A), from the
same settings, solved by DAQP with the `[solver.daqp]` settings (config/tsc.toml), from the
previous solve's active set, afresh when the equality rows change and after a failure; torques
clipped to the effort limits. Buffers are bound once: `solve` packs the reference straight into the
C workspace (through the block views of a `stepmpc.runtime.tsc_parameters.ReferencePacker`), makes
one foreign call to fill and solve, and copies the results out of pre-bound arrays. Units SI;
world frame x forward, y left, z up; q and v in Pinocchio's convention (`stepmpc.model`).
"""

from __future__ import annotations

import ctypes
import weakref
from pathlib import Path

import numpy as np

from stepmpc.config.tsc import TscConfig, generated_settings_digest
from stepmpc.finite import all_finite
from stepmpc.lmpc_library import LibraryNotBuilt, SolverLibrary, current_library
from stepmpc.model import SIDES, RobotModel
from stepmpc.tsc_abi import constraint_blocks, decision_blocks, parameter_blocks, size

from .tsc import TscReference, TscResult
from .tsc_parameters import ReferencePacker
from .tsc_solvers import DAQP_EXIT_FLAGS, QpStatus

_DOUBLE_P = ctypes.POINTER(ctypes.c_double)
# stepmpc_tsc_status (generated/include/stepmpc_tsc.h)
SOLVED, FAILED, INVALID_INPUT, SOLVED_RELAXED = 1, 2, 3, 4
BACKEND = "daqp"  # the solver inside the generated TSC, as `QpStatus.backend` names it


def _release(lib: ctypes.CDLL, workspace: ctypes.Array) -> None:
    lib.stepmpc_tsc_free(ctypes.byref(workspace))


class GeneratedTsc:
    """The generated TSC for robot `model` and settings `cfg`, loaded from `library_path` or the
    library built from the current generated tree (`stepmpc.lmpc_library.current_library`;
    LibraryNotBuilt when it is missing or stale, does not load, or was generated from another
    robot or other TSC settings than `model.robot` and `cfg`)."""

    def __init__(self, model: RobotModel, cfg: TscConfig, library_path: Path | None = None):
        self.library_path = Path(library_path) if library_path is not None else current_library(solver="tsc")
        solver = SolverLibrary(self.library_path, "stepmpc_tsc", "TSC")
        lib = solver.lib
        lib.stepmpc_tsc_settings_digest.restype = ctypes.c_char_p
        nj = model.n_joints
        self.nq, self.nv, self.n_joints, self.n_parameters, self.n, self.m = (
            solver.dimensions(6))
        expected = (model.nq, model.nv, nj, size(parameter_blocks(nj)), size(decision_blocks(nj)),
                    size(constraint_blocks(nj)))
        if (self.nq, self.nv, self.n_joints, self.n_parameters, self.n, self.m) != expected:
            raise LibraryNotBuilt(f"{self.library_path} does not fit this robot and stepmpc.tsc_abi: "
                                  "run `stepmpc codegen` and `stepmpc build`")
        if lib.stepmpc_tsc_settings_digest().decode() != generated_settings_digest(model.robot, cfg):
            raise LibraryNotBuilt(f"{self.library_path} was generated from another robot or other TSC settings "
                                  "than the configuration's: run `stepmpc codegen` and `stepmpc build`")
        self.model = model
        self.cfg = cfg
        self._lib = lib
        self._ws = solver.new_workspace()
        ws = ctypes.c_void_p(ctypes.addressof(self._ws))
        if lib.stepmpc_tsc_init(ws) != 0:
            raise MemoryError("stepmpc_tsc_init: out of memory")
        weakref.finalize(self, _release, lib, self._ws)  # DAQP's workspace, allocated by init

        def view(which: int, *shape: int) -> np.ndarray:
            return solver.view(self._ws, which, *shape)

        n, m = self.n, self.m
        self._q, self._v, self._p = view(0, self.nq), view(1, self.nv), view(2, self.n_parameters)
        # q, v and p follow one another in the workspace (stepmpc_tsc.h): one view checks all three.
        if solver.offset(1) - solver.offset(0) != 8 * self.nq or solver.offset(2) - solver.offset(1) != 8 * self.nv:
            raise LibraryNotBuilt(f"{self.library_path}: q, v and p are not contiguous in the workspace")
        self._inputs = view(0, self.nq + self.nv + self.n_parameters)
        self._qp = {"P": view(3, n, n), "f": view(4, n), "A": view(5, m, n), "l": view(6, m), "u": view(7, m),
                    "tau_map": view(8, n, nj).T, "tau_offset": view(9, nj)}  # tau_map is column-major in C
        self._z, self._tau, self._qdd, self._wrench = view(10, n), view(11, nj), view(12, self.nv), view(13, 12)
        self._packer = ReferencePacker(nj, out=self._p)
        self._wrench_of = [(side, self._wrench[6 * i: 6 * i + 6]) for i, side in enumerate(SIDES)]
        self._info = np.zeros(5)
        info_ptr = self._info.ctypes.data_as(_DOUBLE_P)
        self._solve = lambda: lib.stepmpc_tsc_solve(ws)
        self._solve_relaxed = lambda: lib.stepmpc_tsc_solve_relaxed(ws)
        self._relax = cfg.infeasible_fallback == "relax_torque_limits"
        self._fill = lambda: lib.stepmpc_tsc_fill(ws)
        self._get_info = lambda: lib.stepmpc_tsc_get_info(ws, info_ptr)
        self.last_status = QpStatus.unsolved(BACKEND)
        self.last_fill_s = self.last_solve_s = 0.0  # the last solve's fill and DAQP times in C, s

    def solve(self, q: np.ndarray, v: np.ndarray, ref: TscReference) -> TscResult:
        """Solve the QP for state (q, v) (Pinocchio convention, q's quaternion of unit norm) and
        the reference, as `TaskSpaceController.solve`: torques tau = H_a qdd + C_a - J_c,a^T w
        (N m), clipped to the effort limits. ValueError for a reference without a swing target
        for a foot not in contact, or inputs of wrong shape or not finite."""
        self._load(q, v, ref)
        if self._solve() == FAILED and self._relax:
            self._solve_relaxed()
        self._get_info()
        info = self._info.tolist()  # Python floats: cheaper to read one by one than numpy scalars
        status, exitflag, iterations = int(info[0]), int(info[1]), int(info[2])
        self.last_fill_s, self.last_solve_s = info[3], info[4]
        if status == INVALID_INPUT:
            text = "invalid input: the base quaternion is not of unit norm"
        else:
            text = DAQP_EXIT_FLAGS.get(exitflag, "unknown")
        ok = status == SOLVED or status == SOLVED_RELAXED
        self.last_status = QpStatus(BACKEND, exitflag, text, ok, iterations)
        return TscResult(tau=self._tau.copy(), qdd=self._qdd.copy(),
                         wrench={side: wrench.copy() for side, wrench in self._wrench_of},
                         ok=ok, status=text, iterations=iterations, relaxed=status == SOLVED_RELAXED)

    def qp_data(self, q: np.ndarray, v: np.ndarray, ref: TscReference) -> dict[str, np.ndarray]:
        """The QP the C builds for (q, v, ref), without solving: P (n x n), f (n), A (m x n), l, u
        (m; +-1e30 for no bound), tau_map (n_j x n), tau_offset (n_j)."""
        self._load(q, v, ref)
        if self._fill() != 0:
            raise ValueError("TSC inputs refused by the C checks (the base quaternion is not of unit norm)")
        return {name: value.copy() for name, value in self._qp.items()}

    def _load(self, q: np.ndarray, v: np.ndarray, ref: TscReference) -> None:
        """Write q, v and the reference into the workspace; ValueError for a wrong shape or a
        value that is not finite, naming it."""
        targets = (("q", self._q), ("v", self._v))
        for (name, target), value in zip(targets, (q, v)):
            shape = value.shape if isinstance(value, np.ndarray) else np.shape(value)
            if shape != target.shape:
                raise ValueError(f"TSC {name}: expected {target.shape[0]} finite values, got shape {shape}")
            target[:] = value
        self._packer.write(ref)
        if not all_finite(self._inputs):  # the common case in one call; then say which
            for name, target in targets:
                if not np.isfinite(target).all():
                    raise ValueError(f"TSC {name}: expected {target.shape[0]} finite values, got non-finite ones")
            self._packer.check_finite()
