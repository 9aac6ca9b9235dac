"""What the controller counts for the session summary: faults and compute samples."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class ControllerCounters:
    """What the session summary reports: fault counts and compute samples (microseconds)."""

    qp_failures: int = 0  # TSC QPs that failed: previous torques sent again
    lmpc_failures: int = 0  # LMPC solves not usable: previous plan kept
    rejected_packets: int = 0
    touchdowns: int = 0
    tsc_us: list[float] = field(default_factory=list)
    lmpc_solve_us: list[float] = field(default_factory=list)
