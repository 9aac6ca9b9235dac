"""The LMPC beside the control tick: a worker thread that solves while the ticks go on.

On the robot the LMPC runs next to the 500 Hz task-space loop, and its plan arrives a few
milliseconds after the state it started from (Ding et al. 2022, sec. III). `PlanWorker` gives the
runtime the same shape for realtime sessions: `submit` hands the idle worker a problem, `poll`
returns each finished solve once, on the controller's thread, which adopts it as the plan from the
state's time (the TSC then samples it further along). The generated C is called through ctypes,
which releases the GIL, so the solve runs in parallel with the tick's Python. In lockstep the
controller solves inside the tick instead: runs stay deterministic.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Any

from stepmpc.lmpc_abi import LmpcParameters, LmpcSolution

from .lmpc import LmpcSolver


@dataclass(frozen=True)
class FinishedSolve:
    """A solve handed back by the worker: its problem, the caller's tag for it (e.g. the state's
    time and stance), the solution (None if the solver raised `error`) and its wall time (us)."""

    params: LmpcParameters
    tag: Any
    solution: LmpcSolution | None
    error: Exception | None
    solve_us: float


class PlanWorker:
    """One background thread owning `solver` while it runs: the caller must not use the solver
    itself between `submit` and the matching `poll`."""

    def __init__(self, solver: LmpcSolver):
        self._solver = solver
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._request: tuple[LmpcParameters, Any, bool] | None = None
        self._finished: FinishedSolve | None = None
        self._closed = False
        self._thread = threading.Thread(target=self._serve, name="stepmpc-lmpc", daemon=True)
        self._thread.start()

    @property
    def idle(self) -> bool:
        """No solve running and none waiting to be polled."""
        with self._lock:
            return self._request is None and self._finished is None

    def submit(self, params: LmpcParameters, tag: Any, cold_start: bool = False) -> bool:
        """Start solving `params` (cold: see `LmpcSolver.solve`) if idle; False (and nothing
        done) otherwise."""
        with self._lock:
            if self._closed or self._request is not None or self._finished is not None:
                return False
            self._request = (params, tag, cold_start)
        self._wake.set()
        return True

    def poll(self) -> FinishedSolve | None:
        """The finished solve, once; None while it runs or when nothing was submitted."""
        with self._lock:
            finished, self._finished = self._finished, None
        return finished

    def close(self) -> None:
        """Stop the thread (after the solve in progress, if any)."""
        with self._lock:
            self._closed = True
        self._wake.set()
        self._thread.join(timeout=1.0)

    def _serve(self) -> None:
        while True:
            self._wake.wait()
            self._wake.clear()
            with self._lock:
                if self._closed:
                    return
                request = self._request
            if request is None:
                continue
            params, tag, cold_start = request
            start = time.perf_counter_ns()
            solution, error = None, None
            try:
                solution = self._solver.solve(params, cold_start)
            except Exception as exc:  # handed to the controller's thread, which counts it
                error = exc
            finished = FinishedSolve(params, tag, solution, error, (time.perf_counter_ns() - start) * 1e-3)
            with self._lock:
                self._request, self._finished = None, finished
