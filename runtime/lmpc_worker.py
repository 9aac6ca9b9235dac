"""The LMPC beside the control tick: a worker thread that solves while the ticks go on.

On the robot the LMPC runs next to the 500 Hz task-space loop, and its plan arrives a few
milliseconds after the state it started from (Ding et al. 2022, sec. III). `PlanWorker` gives the
runtime the same shape for realtime sessions: `submit` hands the idle worker a problem, `poll`
returns each finished solve once, on the controller's thread, which adopts it as the plan from the
state's time (the TSC then samples it further along). In lockstep the controller solves inside the
tick instead: runs stay deterministic.

The worker thread holds the interpreter lock (GIL) as little as it can, because while it holds it
the tick cannot run its Python. It runs only the generated C's fill and solve (`LmpcSolver.run`),
one ctypes call, which releases the lock throughout; the parameters are packed into the C
workspace by `submit` and the plan is copied out of it by `poll`, both on the controller's thread.
Its Python is waking up and going back to sleep (`queue.SimpleQueue`, whose waits are in C)
around that call: a few microseconds, twice a solve, each taken when the tick's thread releases
the lock (its own foreign calls, its wait for the next packet, or the interpreter's switch
interval), so the tick waits at most for a hand-over. The controller (`lmpc_stepping`) builds
and submits a re-plan once the tick's command is out. The same packing, the same C call and the
same copies as `LmpcSolver.solve`: a solve on the worker gives the same plan, bit for bit, as the
same solve inside the tick.
"""

from __future__ import annotations

import queue
import threading
import time
from dataclasses import dataclass
from typing import Any

from stepmpc.lmpc_abi import LmpcParameters, LmpcSolution

from .lmpc import LmpcSolver


@dataclass(frozen=True)
class FinishedSolve:
    """A solve handed back by the worker: its problem, the caller's tag for it (e.g. the state's
    time and stance), the solution and `solve_us`, its wall time from the submit until the worker
    had the interpreter lock back after the C call (us: the plan's delay, the worker's wake-up
    and its waits for the lock included)."""

    params: LmpcParameters
    tag: Any
    solution: LmpcSolution
    solve_us: float


class PlanWorker:
    """One background thread owning `solver` while it runs: the caller must not use the solver
    itself between `submit` and the matching `poll`. `submit`, `poll`, `idle` and `close` are
    for one thread, the controller's."""

    def __init__(self, solver: LmpcSolver):
        self._solver = solver
        self._requests: queue.SimpleQueue[bool] = queue.SimpleQueue()  # True: solve what is loaded; False: stop
        self._returned: queue.SimpleQueue[int] = queue.SimpleQueue()  # when each solve returned (perf_counter_ns)
        # The solve submitted and not yet polled: its problem, tag and submit instant (perf_counter_ns).
        self._pending: tuple[LmpcParameters, Any, int] | None = None
        self._closed = False
        self._thread = threading.Thread(target=self._serve, name="stepmpc-lmpc", daemon=True)
        self._thread.start()

    @property
    def idle(self) -> bool:
        """No solve running and none waiting to be polled."""
        return self._pending is None

    def submit(self, params: LmpcParameters, tag: Any, cold_start: bool = False) -> bool:
        """Start solving `params` (cold: see `LmpcSolver.solve`) if idle; False (and nothing
        done) otherwise. Bad parameters raise ValueError here, as `LmpcSolver.solve` does, and
        nothing is submitted."""
        if self._closed or self._pending is not None:
            return False
        self._solver.load(params, cold_start)
        self._pending = (params, tag, time.perf_counter_ns())
        self._requests.put(True)
        return True

    def poll(self) -> FinishedSolve | None:
        """The finished solve, once; None while it runs or when nothing was submitted."""
        if self._pending is None or self._returned.empty():
            return None
        returned_ns = self._returned.get()
        params, tag, submitted_ns = self._pending
        self._pending = None
        return FinishedSolve(params, tag, self._solver.solution(), (returned_ns - submitted_ns) * 1e-3)

    def close(self) -> None:
        """Stop the thread (after the solve in progress, if any)."""
        self._closed = True
        self._requests.put(False)
        self._thread.join(timeout=1.0)

    def _serve(self) -> None:
        # Nothing here but the waits, the C call and the instant it returned (module text).
        run, requests, returned = self._solver.run, self._requests, self._returned
        while requests.get():
            run()
            returned.put(time.perf_counter_ns())
