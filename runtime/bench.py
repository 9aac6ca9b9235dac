"""`stepmpc bench controller`: per-tick compute of the Controller in a closed loop, lockstep
against the in-process emulator (a tool: the controller itself never imports the emulator).

Reports, in microseconds, the whole `Controller.step` (estimator, gait, planner, TSC), the TSC QP
(kinematics, matrices and OSQP) and the LMPC solve when it runs, as median / 99th percentile / max,
plus the closed loop's outcome (fall, mean velocity). Timings are wall-clock on this machine."""

from __future__ import annotations

import time

import numpy as np

from .controller import Controller


def _stats(samples) -> dict:
    a = np.asarray(samples, float)
    if a.size == 0:
        return {"count": 0}
    return {"count": int(a.size), "median_us": round(float(np.median(a)), 1),
            "p99_us": round(float(np.percentile(a, 99)), 1), "max_us": round(float(a.max()), 1)}


def run(config, scenario: str, seconds: float, strategy: str) -> dict:
    from stepmpc.sim.emulator import Emulator  # the bench drives the emulator; the runtime never does

    with Emulator(config, scenario) as emulator:
        packet = emulator.reset()
        emulator.arm()
        controller = Controller(config, strategy)
        step_us = []
        start_base = emulator.ground_truth().base_position
        for _ in range(int(round(seconds * config.hardware.tick_rate))):
            command = emulator.velocity_command()
            t0 = time.perf_counter_ns()
            out = controller.step(packet, command)
            step_us.append((time.perf_counter_ns() - t0) * 1e-3)
            packet = emulator.tick(out)
            if emulator.fallen:
                break
        end = emulator.ground_truth()
        counters = controller.counters
        return {
            "scenario": scenario, "strategy": strategy, "seconds": round(emulator.time, 3),
            "tick_period_us": round(1e6 * config.hardware.tick_period, 1),
            "controller_step": _stats(step_us), "tsc": _stats(counters.tsc_us), "lmpc": _stats(counters.lmpc_solve_us),
            "qp_failures": counters.qp_failures, "lmpc_failures": counters.lmpc_failures,
            "touchdowns": counters.touchdowns, "fall": None if emulator.fall is None else emulator.fall.reason,
            "mean_velocity_xy": [round(float(v), 3) for v in (end.base_position - start_base)[:2] / max(emulator.time, 1e-9)],
        }
