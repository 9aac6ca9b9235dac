"""`stepmpc bench controller`: per-tick compute of the runtime node in a closed loop, lockstep
against the in-process emulator (`InProcessHardware`: the real `RuntimeNode`, its arming and
health checks included, without the Zenoh link).

Reports, in microseconds, the whole `Controller.step` (estimator, gait, planner, TSC), the TSC QP
(kinematics, matrices and OSQP) and the LMPC solve when it runs, as median / 99th percentile / max,
plus the closed loop's outcome (fall, mean velocity). Timings are wall-clock on this machine.

In lockstep (the default) the LMPC solves inside the tick that re-plans (every `lmpc_period` and
at each touchdown), so those ticks carry the solve: `controller_step_without_lmpc` is the step over
the other ticks, the tick's own compute. `lmpc_thread` runs the LMPC on its worker thread, as on
the robot (`stepmpc session --realtime`): no tick waits for it, and the run is no longer a
deterministic function of its packets."""

from __future__ import annotations

import numpy as np

from stepmpc.runtime.node import RuntimeNode
from stepmpc.sim.emulator import Emulator
from stepmpc.sim.inprocess import InProcessHardware
from stepmpc.stats import median_p99


class _PacketTimes(InProcessHardware):
    """The in-process hardware, keeping the hardware time (s) of each packet it hands the node:
    one per `Controller.step`, in the order of the node's step times."""

    def __init__(self, emulator: Emulator, duration: float):
        super().__init__(emulator, duration)
        self.packet_times: list[float] = []

    def next_packet(self, timeout: float = 0.0):
        packet = super().next_packet(timeout)
        self.packet_times.append(packet.hw_time)
        return packet


def _stats(samples_us) -> dict:
    values = np.asarray(samples_us, float)
    if values.size == 0:
        return {"count": 0}
    spread = median_p99(values, digits=1)
    return {"count": int(values.size), "median_us": spread["median"], "p99_us": spread["p99"],
            "max_us": round(float(values.max()), 1)}


def run(config, scenario: str, seconds: float, strategy: str, lmpc_thread: bool = False) -> dict:
    emulator = Emulator(config, scenario)
    start_base = emulator.ground_truth().base_position
    hardware = _PacketTimes(emulator, seconds)
    node = RuntimeNode(config, strategy, hardware, lmpc_thread=lmpc_thread)
    try:
        stats = node.run()
        end = emulator.ground_truth()
    finally:
        node.close()
    counters = node.controller.counters
    tick_us = np.asarray(stats.tick_us)
    solved_in_tick = set() if lmpc_thread else set(counters.lmpc_solve_at)
    without_lmpc = [us for us, t in zip(tick_us, hardware.packet_times) if t not in solved_in_tick]
    return {
        "scenario": scenario, "strategy": strategy, "lmpc_thread": lmpc_thread, "seconds": round(emulator.time, 3),
        "tick_period_us": round(1e6 * config.hardware.tick_period, 1),
        "controller_step": _stats(tick_us), "controller_step_without_lmpc": _stats(without_lmpc),
        "tsc": _stats(counters.tsc_us), "lmpc": _stats(counters.lmpc_solve_us),
        "qp_failures": counters.qp_failures, "lmpc_failures": counters.lmpc_failures,
        "touchdowns": counters.touchdowns, "fall": None if emulator.fall is None else emulator.fall.reason,
        "disarmed_unhealthy": stats.disarmed_unhealthy, "rearms": stats.rearms,
        "mean_velocity_xy": [round(float(v), 3) for v in (end.base_position - start_base)[:2] / max(emulator.time, 1e-9)],
    }
