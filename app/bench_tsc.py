"""`stepmpc bench tsc`: the TSC's QP (runtime/tsc.py, eq. 14) through its two solvers and a peer.

The QPs are recorded from short in-process lockstep runs (the real `RuntimeNode` on
`InProcessHardware`, the Python TSC with the configured solver in the loop, whatever `[tsc]
implementation` says), by default `walk` and `push`. Each
solver then solves each run's QPs in the run's order, from a fresh workspace per run and starting
every solve from the previous one, as in the loop:

  osqp       OSQP as configured ([solver.osqp] in config/tsc.toml): the TSC's own `OsqpSolver`;
  daqp       DAQP as configured ([solver.daqp]): the TSC's own `DaqpSolver`;
  proxsuite  proxsuite's dense PROXQP, a peer: eps_abs 1e-8, infeasibility tests at 1e-12, warm
             started from the previous solution, the equality rows as its equalities (set up
             again, cold, whenever they change: a contact change);
  generated  the generated TSC (`stepmpc.runtime.tsc_generated`, the library `stepmpc build`
             builds, built first if stale): DAQP as configured, in C, on the loop's states and
             references rather than its QPs (it builds the QP itself). Its time is the binding's
             whole `solve` (packing the reference, the C's fill and solve, the results out);
             `c_time_us` the C's fill and DAQP alone. Skipped, saying why, when generated/ was
             made from other settings than the configuration's.

Per solver: the time of each update + solve (us; for OSQP and DAQP their `solve` on the TSC's
dense buffers, which includes OSQP's gathering of the pattern's values; for proxsuite its update
and solve on the rows already split), its iterations (OSQP's ADMM iterations, DAQP's active-set
changes, PROXQP's inner iterations), the QPs it did not solve, and the torque error of the ones
it did: |tau(z) - tau(z_ref)|, N m, with tau(z) = S (H qdd + C - J_c^T w), the torque rows of A
(the clipping to the effort limits left out). The reference z_ref: DAQP from a cold start at
primal_tol 1e-10, each solution checked against the QP's KKT conditions (`kkt_residuals`); a QP
DAQP finds infeasible, or whose reference fails the check, is left out of the errors and counted
(an infeasible QP is a failure for every solver: the loop sends the previous torques again).

Timing is wall-clock on a shared machine: `--cpu` pins the process to one CPU; read the medians.
"""

from __future__ import annotations

import copy
import dataclasses
import os
import platform
import time
from dataclasses import dataclass

import daqp
import numpy as np

from stepmpc.config import Config
from stepmpc.lmpc_library import LibraryNotBuilt
from stepmpc.runtime.node import RuntimeNode
from stepmpc.runtime.tsc_solvers import DAQP_EQUALITY, QpStatus, make_solver
from stepmpc.sim.emulator import Emulator
from stepmpc.sim.inprocess import InProcessHardware
from stepmpc.stats import median_p99

REFERENCE_PRIMAL_TOL = 1e-10
# A reference solution is accepted when it satisfies the KKT conditions to these: stationarity
# |P z + q + A^T y| relative to the largest of its terms; primal violation in the rows' units;
# complementarity, |y_i| times the distance of row i from the bound y_i acts on, relative to the
# largest |y_i| (near-infeasible QPs have multipliers of 1e5).
KKT_STATIONARITY = 1e-9
KKT_VIOLATION = 1e-8
KKT_COMPLEMENTARITY = 1e-8
PROXSUITE_EPS_ABS = 1e-8
PROXSUITE_EPS_INFEASIBLE = 1e-12


@dataclass
class Qp:
    """One TSC QP as the loop gave it to its solver: minimise 1/2 z^T P z + q^T z subject to
    l <= A z <= u (A row-major here), and the loop's solution and status."""

    p: np.ndarray
    q: np.ndarray
    a: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    z: np.ndarray
    status: QpStatus


class RecordingSolver:
    """Stands in for the TSC's solver in the loop: lets it solve each QP and keeps a copy of the
    QP and its answer."""

    def __init__(self, solver):
        self.solver = solver
        self.backend = solver.backend
        self.matrix_order = solver.matrix_order
        self.qps: list[Qp] = []

    @property
    def status(self) -> QpStatus:
        return self.solver.status

    def solve(self, p, lin, a, lower, upper) -> np.ndarray:
        z = self.solver.solve(p, lin, a, lower, upper)
        self.qps.append(Qp(p.copy(), lin.copy(), np.ascontiguousarray(a).copy(), lower.copy(), upper.copy(),
                           z.copy(), self.solver.status))
        return z


@dataclass
class Recording:
    scenario: str
    seconds: float
    qps: list[Qp]
    states: list[tuple]  # (q, v, TscReference) of each QP, as the loop gave them to the TSC
    fall: str | None
    torque_rows: slice
    a_pattern: np.ndarray
    p_pattern: np.ndarray


def record(config, scenario: str, seconds: float, strategy: str) -> Recording:
    """The TSC QPs of `seconds` of `scenario` in lockstep under `strategy`, in order, and the
    states and references they came from."""
    # The Python TSC, whose solver the recorder wraps, whichever implementation is configured.
    config = Config({**config.sections, "tsc": dataclasses.replace(config.tsc, implementation="python")})
    emulator = Emulator(config, scenario)
    node = RuntimeNode(config, strategy, InProcessHardware(emulator, seconds))
    tsc = node.controller.tsc
    recorder = tsc.solver = RecordingSolver(tsc.solver)
    states = []
    solve = tsc.solve

    def recording_solve(q, v, ref):
        states.append((q.copy(), v.copy(), copy.deepcopy(ref)))
        return solve(q, v, ref)

    tsc.solve = recording_solve
    try:
        node.run()
    finally:
        node.close()
    fall = None if emulator.fall is None else f"{emulator.fall.reason} at {emulator.fall.time:.2f} s"
    return Recording(scenario, seconds, recorder.qps, states, fall, tsc.rows_torque, tsc.a_pattern, tsc.p_pattern)


def kkt_residuals(qp: Qp, z: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    """(stationarity, violation, complementarity) of primal z and multipliers y (DAQP's sign: y_i
    > 0 on an upper bound, < 0 on a lower one) for `qp`; see the KKT_* thresholds."""
    az = qp.a @ z
    terms = (qp.p @ z, qp.q, qp.a.T @ y)
    scale = max(1.0, *(float(np.abs(t).max()) for t in terms))
    stationarity = float(np.abs(sum(terms)).max()) / scale
    violation = float(max(0.0, (qp.lower - az).max(), (az - qp.upper).max()))
    with np.errstate(invalid="ignore"):  # inf - inf on free rows, whose multipliers are 0
        gap = np.where(y > 0, qp.upper - az, np.where(y < 0, az - qp.lower, 0.0))
    complementarity = float(np.nan_to_num(np.abs(y) * np.abs(gap)).max()) / max(1.0, float(np.abs(y).max()))
    return stationarity, violation, complementarity


@dataclass
class Reference:
    """Each QP's reference solution (None where there is none: see `reference`), the largest KKT
    residuals of the accepted ones (stationarity, violation, complementarity), and how many QPs
    DAQP found infeasible or whose solution failed the check."""

    solutions: list[np.ndarray | None]
    worst: np.ndarray
    infeasible: int
    failed_check: int


def reference(qps: list[Qp]) -> Reference:
    """The reference solution of each QP: DAQP, cold, at primal_tol 1e-10, accepted when its KKT
    residuals are within the KKT_* thresholds."""
    solutions, worst, infeasible, failed = [], np.zeros(3), 0, 0
    for qp in qps:
        sense = np.where(qp.lower == qp.upper, DAQP_EQUALITY, 0).astype(np.intc)
        z, _, exitflag, info = daqp.solve(qp.p, qp.q, qp.a, qp.upper, qp.lower, sense,
                                          primal_tol=REFERENCE_PRIMAL_TOL)
        residuals = np.array(kkt_residuals(qp, z, info["lam"]))
        accepted = exitflag == 1 and bool(np.all(residuals <= [KKT_STATIONARITY, KKT_VIOLATION, KKT_COMPLEMENTARITY]))
        if accepted:
            worst = np.maximum(worst, residuals)
        infeasible += exitflag == -1
        failed += not accepted and exitflag != -1
        solutions.append(z if accepted else None)
    return Reference(solutions, worst, infeasible, failed)


def replay_tsc_solver(settings, recording: Recording) -> list[tuple[float, np.ndarray, QpStatus]]:
    """(time us, z, status) of each QP of `recording` through a fresh TSC solver (`make_solver`)."""
    solver = make_solver(settings, recording.a_pattern, recording.p_pattern)
    out = []
    for qp in recording.qps:
        a = np.asarray(qp.a, order=solver.matrix_order)  # the loop's buffer order, before the clock starts
        start = time.perf_counter()
        z = solver.solve(qp.p, qp.q, a, qp.lower, qp.upper)
        elapsed = 1e6 * (time.perf_counter() - start)
        out.append((elapsed, z.copy(), solver.status))
    return out


def replay_proxsuite(recording: Recording) -> list[tuple[float, np.ndarray, QpStatus]]:
    """(time us, z, status) of each QP of `recording` through proxsuite's dense PROXQP."""
    import proxsuite

    proxqp = proxsuite.proxqp
    out, solver, roles = [], None, None
    for qp in recording.qps:
        equality = qp.lower == qp.upper
        free = np.isinf(qp.lower) & np.isinf(qp.upper)
        inequality = ~equality & ~free
        these_roles = np.concatenate([equality, free])
        args = (qp.p, qp.q, qp.a[equality], qp.lower[equality], qp.a[inequality], qp.lower[inequality],
                qp.upper[inequality])
        start = time.perf_counter()
        if roles is None or not np.array_equal(roles, these_roles):
            roles = these_roles
            solver = proxqp.dense.QP(qp.p.shape[0], int(equality.sum()), int(inequality.sum()))
            solver.settings.eps_abs, solver.settings.eps_rel = PROXSUITE_EPS_ABS, 0.0
            # Its infeasibility tests at their default 1e-4 call a quarter of the feasible QPs of
            # a push's recovery infeasible (P's condition number is about 1e7).
            solver.settings.eps_primal_inf = solver.settings.eps_dual_inf = PROXSUITE_EPS_INFEASIBLE
            solver.settings.verbose = False
            solver.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            solver.init(*args)
        else:
            solver.update(*args)
        solver.solve()
        elapsed = 1e6 * (time.perf_counter() - start)
        info = solver.results.info
        ok = info.status == proxqp.QPSolverOutput.PROXQP_SOLVED
        out.append((elapsed, solver.results.x.copy(), QpStatus("proxsuite", int(info.status.value), info.status.name, ok,
                                                               int(info.iter))))
    return out


def replay_generated(tsc, recording: Recording) -> tuple[list[tuple[float, np.ndarray, QpStatus]], list[float]]:
    """(time us, z, status) of each QP of `recording` through the generated TSC `tsc` (fresh: no
    solve yet) from the loop's states and references, and the C's own time of each (us)."""
    out, c_times = [], []
    for q, v, ref in recording.states:
        start = time.perf_counter()
        result = tsc.solve(q, v, ref)
        elapsed = 1e6 * (time.perf_counter() - start)
        z = np.concatenate([result.qdd, *result.wrench.values()])
        out.append((elapsed, z, tsc.last_status))
        c_times.append(1e6 * (tsc.last_fill_s + tsc.last_solve_s))
    return out, c_times


def generated_figures(config, recordings: list[Recording], references) -> dict:
    """The generated TSC's figures (see the module docstring), or why they are missing."""
    from stepmpc.codegen.build import shared_library
    from stepmpc.model import RobotModel
    from stepmpc.runtime.tsc_generated import GeneratedTsc

    model = RobotModel(config.robot)
    runs, c_times = [], []
    try:
        library = shared_library("native", solver="tsc")
        for recording in recordings:
            solved, times = replay_generated(GeneratedTsc(model, config.tsc, library), recording)
            runs.append(solved)
            c_times += times
    except LibraryNotBuilt as err:
        return {"skipped": str(err)}
    return {"settings": dataclasses.asdict(config.tsc.solver.daqp), **summarise(runs, recordings, references),
            "c_time_us": median_p99(c_times, digits=1)}


def summarise(runs: list[list[tuple[float, np.ndarray, QpStatus]]], recordings: list[Recording],
              references: list[list[np.ndarray | None]]) -> dict:
    """One solver's figures over every run (see the module docstring)."""
    times, iterations, errors, failures = [], [], [], 0
    for solved, recording, refs in zip(runs, recordings, references):
        for (elapsed, z, status), qp, ref in zip(solved, recording.qps, refs):
            times.append(elapsed)
            iterations.append(status.iterations)
            if not status.ok:
                failures += 1
            elif ref is not None:
                errors.append(float(np.abs(qp.a[recording.torque_rows] @ (z - ref)).max()))
    error = {**median_p99(errors), "max": max(errors) if errors else None}
    return {"time_us": median_p99(times, digits=1), "iterations": median_p99(iterations, digits=1),
            "failures": failures, "torque_error_nm": {k: None if v is None else float(f"{v:.3g}") for k, v in error.items()}}


def run(config, scenarios: list[str], seconds: float, strategy: str) -> dict:
    """Record `seconds` of each scenario under `strategy`, replay the QPs through every solver."""
    recordings = [record(config, scenario, seconds, strategy) for scenario in scenarios]
    checked = [reference(recording.qps) for recording in recordings]
    references = [c.solutions for c in checked]
    worst = np.max([c.worst for c in checked], axis=0)
    solver_cfg = config.tsc.solver
    solvers = {}
    for backend in ("osqp", "daqp"):
        settings = dataclasses.replace(solver_cfg, backend=backend)
        runs = [replay_tsc_solver(settings, recording) for recording in recordings]
        solvers[backend] = {"settings": dataclasses.asdict(getattr(solver_cfg, backend)),
                            **summarise(runs, recordings, references)}
        if backend == solver_cfg.backend:  # the loop's own solver: its replay should be the loop
            solvers[backend]["replay_matches_loop"] = all(
                z.tobytes() == qp.z.tobytes() for solved, recording in zip(runs, recordings)
                for (_, z, _), qp in zip(solved, recording.qps))
    try:
        import proxsuite  # noqa: F401  (the test extra's: a peer, not a dependency)
    except ImportError:
        solvers["proxsuite"] = {"skipped": "proxsuite is not installed (pip install proxsuite, or the test extra)"}
    else:
        runs = [replay_proxsuite(recording) for recording in recordings]
        solvers["proxsuite"] = {"settings": {"eps_abs": PROXSUITE_EPS_ABS, "eps_rel": 0.0,
                                             "eps_primal_inf": PROXSUITE_EPS_INFEASIBLE,
                                             "eps_dual_inf": PROXSUITE_EPS_INFEASIBLE, "dense": True,
                                             "warm_start": "previous result"},
                                **summarise(runs, recordings, references)}
    solvers["generated"] = generated_figures(config, recordings, references)
    first = recordings[0].qps[0]
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {
        "strategy": strategy, "loop_solver": solver_cfg.backend,
        "qp": {"n": int(first.a.shape[1]), "m": int(first.a.shape[0])},
        "runs": [{"scenario": r.scenario, "seconds": r.seconds, "qps": len(r.qps), "fall": r.fall,
                  "loop_failures": sum(not qp.status.ok for qp in r.qps)} for r in recordings],
        "reference": {"solver": f"daqp, cold, primal_tol {REFERENCE_PRIMAL_TOL:g}",
                      "kkt_max": {"stationarity_rel": float(worst[0]), "violation": float(worst[1]),
                                  "complementarity_rel": float(worst[2])},
                      "infeasible": sum(c.infeasible for c in checked),
                      "failed_check": sum(c.failed_check for c in checked)},
        "solvers": solvers,
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, {cpus} allowed to this process",
    }
