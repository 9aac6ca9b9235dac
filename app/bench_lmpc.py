"""`stepmpc bench lmpc`: the generated LMPC against the Python path, a peer solver and a floor.

All figures come from one run on one walking-like sequence (codegen.scenarios), in microseconds:
  c_full_update_us   LmpcParameters in, fill, solve, solution out, through the ctypes binding;
  c_loop_us          the same inside the C test program (no Python);
  python_path_us     the same QP built by CasADi in Python and solved by osqp-python;
  peer_solver_us     proxsuite (sparse, warm-started, eps_abs as OSQP's) on the same QP data;
  peer_matched_accuracy  proxsuite at the loosest eps_abs (of 1, 3, 10, 30, 100 times OSQP's)
                     whose plans are at least as accurate as the generated solver's on every
                     measure below, with vs_peer_matched_accuracy (the same eps_abs is not the same
                     accuracy: OSQP's criterion adds eps_rel times the iterates' norms,
                     proxsuite's here is absolute; at OSQP's eps_abs its largest errors are 10-80x smaller);
  kkt_floor_us       one dense LAPACK LU factorisation and solve of the QP's KKT system
                     [[P + sigma I, A'], [A, -I / rho]] (single-threaded), a floor for any method
                     that solves it once with dense linear algebra;
  peer_exact_us      proxsuite at eps_abs EXACT_EPS (the accuracy reference below), timed alike, with
                     vs_peer_exact;
and accuracy_vs_exact: the plans' errors against proxsuite at eps_abs EXACT_EPS (m, rad/s, N), and
peer_accuracy_vs_exact the peer's at OSQP's eps_abs.
These top-level figures are the configured solver's (`solver`: `lmpc.solver`, by default
"condensed_daqp": the states condensed out, the dense QP solved exactly by DAQP); the library's
other solver holds the same figures (full update, C loop, iterations, statuses, accuracy, the
ratios to the same peers) under its name ("osqp" or "condensed_daqp"), measured in the same run
and the same turns. `speedup_median` and `vs_floor` are the configured solver's too.
Timing is wall-clock and noisy (shared machine): read the medians and the ratios. The solvers take
turns, BLOCK problems each (each keeps its own warm start along the sequence), so that a change of
the machine's load during the run weighs on all of them alike.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from stepmpc.codegen import pipeline
from stepmpc.codegen.build import ensure_built, shared_library
from stepmpc.codegen.reference import ProxsuiteSolver, PythonLmpc
from stepmpc.codegen.scenarios import walking_sequence
from stepmpc.config import Config
from stepmpc.stats import median_p99

KKT_SAMPLES = 50
EXACT_EPS = 1e-9  # proxsuite's eps_abs for the exact plans
PEER_EPS_FACTORS = (1, 3, 10, 30, 100)  # the peer's eps_abs candidates, in units of OSQP's eps_abs
# Problems a solver solves in a row before the next takes its turn: long enough that its data stay
# in cache (solving problem by problem in turn, every solver's first touch of its workspace misses:
# the generated solve 440 us instead of 285, proxsuite's 565 instead of 470), short enough that a
# change of the machine's load weighs on all of them alike.
BLOCK = 50


def _interleaved(solvers: dict, items: list[tuple]) -> dict[str, tuple[list[float], list]]:
    """Wall-clock time (us) and result of every solver on every item, in order, the solvers taking
    turns every BLOCK items: solvers[name] is (function, index of its argument in each item's tuple)."""
    out = {name: ([], []) for name in solvers}
    for first in range(0, len(items), BLOCK):
        for name, (fn, arg) in solvers.items():
            for item in items[first:first + BLOCK]:
                start = time.perf_counter()
                result = fn(item[arg])
                out[name][0].append(1e6 * (time.perf_counter() - start))
                out[name][1].append(result)
    return out


_FLOOR_SCRIPT = """
import sys, time, numpy as np, scipy.linalg
kkt = np.load(sys.argv[1]); rhs = np.load(sys.argv[2]); times = []
for _ in range(int(sys.argv[3])):
    start = time.perf_counter()
    scipy.linalg.lu_solve(scipy.linalg.lu_factor(kkt, check_finite=False), rhs, check_finite=False)
    times.append(1e6 * (time.perf_counter() - start))
print(float(np.median(times)))
"""


def kkt_floor_us(qp, rho: float, sigma: float) -> float:
    """Median time of one dense LU factorisation + solve (LAPACK getrf/getrs via scipy) of the
    KKT matrix, in a single-threaded subprocess (a multi-threaded BLAS on a busy 2-core machine
    measures contention, not the floor)."""
    p = qp.full_p().toarray()
    a = qp.A.toarray()
    n, m = a.shape[1], a.shape[0]
    kkt = np.block([[p + sigma * np.eye(n), a.T], [a, -np.eye(m) / rho]])
    rhs = np.r_[-qp.q, np.zeros(m)]
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    with tempfile.TemporaryDirectory() as tmp:
        np.save(Path(tmp) / "kkt.npy", kkt)
        np.save(Path(tmp) / "rhs.npy", rhs)
        result = subprocess.run([sys.executable, "-c", _FLOOR_SCRIPT, str(Path(tmp) / "kkt.npy"),
                                 str(Path(tmp) / "rhs.npy"), str(KKT_SAMPLES)],
                                capture_output=True, text=True, check=True, env=env)
    return float(result.stdout)


def c_loop(vectors: np.ndarray, build: Path, solver: str = "osqp") -> dict:
    """lmpc_test's timing of `solver` on the problems `vectors` (one line of JSON: median_us, p99_us)."""
    with tempfile.TemporaryDirectory() as tmp:
        params, out = Path(tmp) / "params.bin", Path(tmp) / "solutions.bin"
        vectors.astype("<f8").tofile(params)
        result = subprocess.run([str(build / "lmpc_test"), str(params), str(out), solver], capture_output=True,
                                text=True, check=True)
    return json.loads(result.stdout)


def run(config: Config, problems: int) -> dict:
    from stepmpc.runtime.lmpc import LmpcSolver

    cfg = config.lmpc
    body = pipeline.check_consistency(config)
    foot = config.robot.foot
    sequence = walking_sequence(problems, cfg.horizon, cfg.nominal_ts, body.mass, body.com_height,
                                (foot.heel_length, foot.toe_length))
    vectors = np.array([p.pack(cfg.horizon) for p in sequence])

    library = shared_library("native")
    solver = LmpcSolver(library)
    condensed = LmpcSolver(library, solver="condensed_daqp")
    reference = PythonLmpc(config)
    qps = [reference.qp_data(v) for v in vectors]
    n_variables = reference.functions.n_variables
    peers = {factor * cfg.osqp.eps_abs: ProxsuiteSolver(n_variables, eps_abs=factor * cfg.osqp.eps_abs)
             for factor in PEER_EPS_FACTORS}
    exact = ProxsuiteSolver(n_variables, eps_abs=EXACT_EPS)
    for peer in [*peers.values(), exact]:
        peer.solve(qps[0])  # set up (and the first warm start), untimed
    splits = [peers[cfg.osqp.eps_abs].split(qp) for qp in qps]  # the same split for every eps
    runs = _interleaved({"c": (solver.solve, 0), "condensed": (condensed.solve, 0), "python": (reference.solve, 1),
                         "exact": (exact.solve_split, 2), **{eps: (peer.solve_split, 2) for eps, peer in peers.items()}},
                        list(zip(sequence, vectors, splits)))
    build = ensure_built("native")
    floor = kkt_floor_us(qps[len(qps) // 2], cfg.osqp.rho, cfg.osqp.sigma)
    z_scale = reference.functions.z_scale
    exact_plans = [z_scale * z for z in runs["exact"][1]]
    peer_accuracies = {eps: _accuracy([z_scale * z for z in runs[eps][1]], exact_plans, cfg.horizon) for eps in peers}
    peer_us = {eps: float(np.median(runs[eps][0])) for eps in peers}
    exact_us = float(np.median(runs["exact"][0]))

    def figures(name: str, solver_name: str) -> dict:
        """The figures of one generated solver (`runs[name]`, lmpc_test's `solver_name`)."""
        times, solutions = runs[name]
        stats = median_p99(times, digits=2)
        loop = c_loop(vectors, build, solver_name)
        accuracy = _accuracy([_plan(s) for s in solutions], exact_plans, cfg.horizon)
        matched = matched_eps(accuracy, peer_accuracies)
        statuses = [s.status.name for s in solutions]
        return {
            "c_full_update_us": stats,
            "c_loop_us": {"median": round(loop["median_us"], 2), "p99": round(loop["p99_us"], 2)},
            "iterations": median_p99([s.iterations for s in solutions]),
            "status_counts": {status: statuses.count(status) for status in sorted(set(statuses))},
            "vs_peer": round(stats["median"] / peer_us[cfg.osqp.eps_abs], 3),
            "vs_peer_exact": round(stats["median"] / exact_us, 3),
            "accuracy_vs_exact": accuracy,
            "peer_matched_accuracy": None if matched is None else {
                "eps_abs": float(f"{matched:.3g}"), "us": median_p99(runs[matched][0], digits=2),
                "accuracy_vs_exact": peer_accuracies[matched]},
            "vs_peer_matched_accuracy": None if matched is None else round(stats["median"] / peer_us[matched], 3),
        }

    by_solver = {"osqp": figures("c", "osqp"), "condensed_daqp": figures("condensed", "condensed_daqp")}
    configured = by_solver.pop(cfg.solver)
    (other_name, other), = by_solver.items()
    py_stats = median_p99(runs["python"][0], digits=2)
    c_median = configured["c_full_update_us"]["median"]
    return {
        "solver": cfg.solver,
        "horizon": cfg.horizon,
        "n_variables": solver.n_variables,
        "n_constraints": solver.n_constraints,
        "nnz_P": solver.nnz_p,
        "nnz_A": solver.nnz_a,
        "problems": problems,
        **{key: configured[key] for key in ("c_full_update_us", "c_loop_us")},
        "python_path_us": py_stats,
        "speedup_median": round(py_stats["median"] / c_median, 2),
        **{key: configured[key] for key in ("iterations", "status_counts")},
        "peer_solver": "proxsuite.proxqp.sparse (warm start, eps_abs as OSQP's, eps_rel 0)",
        "peer_solver_us": median_p99(runs[cfg.osqp.eps_abs][0], digits=2),
        "peer_exact_us": {"eps_abs": EXACT_EPS, **median_p99(runs["exact"][0], digits=2)},
        "kkt_floor_us": {"median": round(floor, 2)},
        **{key: configured[key] for key in ("vs_peer", "vs_peer_exact")},
        "vs_floor": round(c_median / floor, 3),
        "accuracy_vs_exact": configured["accuracy_vs_exact"],
        "peer_accuracy_vs_exact": peer_accuracies[cfg.osqp.eps_abs],
        **{key: configured[key] for key in ("peer_matched_accuracy", "vs_peer_matched_accuracy")},
        "osqp_settings": pipeline.osqp_settings(cfg),
        other_name: other,
    }


def matched_eps(generated: dict, peers: dict[float, dict]) -> float | None:
    """The largest eps_abs of `peers` (eps_abs -> the peer's errors, as `_accuracy` gives them)
    whose largest error is no larger than `generated`'s on every measure; None if there is none."""
    as_accurate = [eps for eps, errors in peers.items()
                   if all(errors[name]["max"] <= generated[name]["max"] for name in generated)]
    return max(as_accurate, default=None)


def _plan(solution) -> np.ndarray:
    """A solution as the physical decision vector z of stepmpc.lmpc_abi (x_1..x_N, u, delta_c_1, delta_c_2)."""
    return np.concatenate([solution.x[1:].ravel(), solution.u.ravel(), solution.delta_c_1, solution.delta_c_2])


def _accuracy(plans, exact_plans, horizon: int) -> dict:
    """Largest and median error of plans (physical decision vectors) against proxsuite's at eps_abs
    1e-9 (the exact optimum, to this purpose): CoM path (m), angular rates (rad/s), contact forces
    (N) and the two steps (m)."""
    errors = {"com_m": [], "angular_rate_rad_s": [], "force_n": [], "step_m": []}
    n = horizon
    for plan, exact in zip(plans, exact_plans):
        error = np.abs(plan - exact)
        states = error[:15 * n].reshape(n, 15)
        errors["com_m"].append(states[:, 0:3].max())
        errors["angular_rate_rad_s"].append(states[:, 9:12].max())
        errors["force_n"].append(error[15 * n:21 * n].reshape(n, 6)[:, 0:3].max())
        errors["step_m"].append(error[21 * n:].max())
    return {name: {"max": float(f"{max(v):.3g}"), "median": float(f"{np.median(v):.3g}")}
            for name, v in errors.items()}
