"""`stepmpc bench controller`: per-tick compute of the runtime node in a closed loop, lockstep
against the in-process emulator (`InProcessHardware`: the real `RuntimeNode`, its arming and
health checks included, without the Zenoh link).

Reports, in microseconds, the whole `Controller.step` (estimator, gait, planner, TSC), the TSC QP
(kinematics, matrices and OSQP) and the LMPC solve when it runs, as median / 99th percentile / max,
plus the closed loop's outcome (fall, mean velocity). Timings are wall-clock on this machine."""

from __future__ import annotations

import numpy as np

from stepmpc.runtime.node import RuntimeNode
from stepmpc.sim.emulator import Emulator
from stepmpc.sim.inprocess import InProcessHardware
from stepmpc.stats import median_p99


def _stats(samples_us) -> dict:
    values = np.asarray(samples_us, float)
    if values.size == 0:
        return {"count": 0}
    spread = median_p99(values, digits=1)
    return {"count": int(values.size), "median_us": spread["median"], "p99_us": spread["p99"],
            "max_us": round(float(values.max()), 1)}


def run(config, scenario: str, seconds: float, strategy: str) -> dict:
    emulator = Emulator(config, scenario)
    start_base = emulator.ground_truth().base_position
    node = RuntimeNode(config, strategy, InProcessHardware(emulator, seconds))
    try:
        stats = node.run()
        end = emulator.ground_truth()
    finally:
        node.close()
    counters = node.controller.counters
    return {
        "scenario": scenario, "strategy": strategy, "seconds": round(emulator.time, 3),
        "tick_period_us": round(1e6 * config.hardware.tick_period, 1),
        "controller_step": _stats(stats.tick_us), "tsc": _stats(counters.tsc_us), "lmpc": _stats(counters.lmpc_solve_us),
        "qp_failures": counters.qp_failures, "lmpc_failures": counters.lmpc_failures,
        "touchdowns": counters.touchdowns, "fall": None if emulator.fall is None else emulator.fall.reason,
        "disarmed_unhealthy": stats.disarmed_unhealthy, "rearms": stats.rearms,
        "mean_velocity_xy": [round(float(v), 3) for v in (end.base_position - start_base)[:2] / max(emulator.time, 1e-9)],
    }
