"""What the controller counts for the session summary: faults and compute samples."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class ControllerCounters:
    """What the session summary reports: fault counts and compute samples (microseconds)."""

    qp_failures: int = 0  # TSC QPs that failed: previous torques sent again
    qp_relaxed: int = 0  # TSC QPs solved only without their torque rows (tsc.infeasible_fallback)
    lmpc_failures: int = 0  # LMPC solves not usable: previous plan kept
    rejected_packets: int = 0
    touchdowns: int = 0
    tsc_us: list[float] = field(default_factory=list)
    lmpc_solve_us: list[float] = field(default_factory=list)
    lmpc_c_us: list[float] = field(default_factory=list)  # each solve's fill and solve inside the C (its own clock)
    # The hardware time (s) of the state each LMPC solve started from: in lockstep, of the tick
    # the solve ran in; with the worker thread, the solve ran beside the ticks after it.
    lmpc_solve_at: list[float] = field(default_factory=list)
