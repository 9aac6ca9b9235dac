"""`stepmpc bench controller`: per-tick compute of the runtime node in a closed loop, lockstep
against the in-process emulator (`InProcessHardware`: the real `RuntimeNode`, its arming and
health checks included, without the Zenoh link).

Reports, in microseconds, the whole `Controller.step` (estimator, gait, planner, TSC: what the
tick's command waits for), `after_step` (`Controller.after_step`: the tick's work once its command
is out), the TSC QP (kinematics, matrices and the solver) and the LMPC solve, as median / 99th
percentile / max, plus the closed loop's outcome (fall, mean velocity), and `cpus`, the CPUs the
process may run on (`taskset`). Timings are wall-clock on this machine.

With the LMPC the same walk runs twice, one configuration after the other:
- `lockstep`: the LMPC solves inside the tick that re-plans (every `lmpc_period` and at each
  touchdown), as lockstep sessions run it (a deterministic function of the packets). Those ticks
  carry the solve; `controller_step_without_lmpc` is the step over the other ticks, the tick's own
  compute.
- `lmpc_thread`: the realtime runtime's configuration (`stepmpc session --realtime`): the LMPC on
  its worker thread (`runtime.lmpc_worker`; the re-planning tick's problem is built and packed in
  its `after_step`), and the realtime process's interpreter switch interval and garbage collection
  between ticks (`[hardware.realtime]`; on the normal scheduler: the emulator's physics runs in
  the tick's thread here, and a FIFO tick thread that never sleeps would starve the worker). No
  tick waits for a solve; whether the worker takes the tick's CPU or interpreter shows in
  `controller_step_during_solve` (the ticks that overlap a solve) against
  `controller_step_outside_solve`; `lmpc` is a solve's wall time from the submit until the worker
  has the interpreter lock back after the C call (the plan's delay: its wake-up and waits for the
  lock and the CPU included).
`lmpc_c` is the C's own fill and solve time of each solve (its clock), in both: a solve slowed
by the tick beside it on the other CPU would show there. `realtime_tick` repeats the median and
p99 of the realtime configuration's figures: issue 12's goal is about its `controller_step`.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time

import numpy as np

from stepmpc.realtime import RealtimeProcess
from stepmpc.runtime.node import RuntimeNode
from stepmpc.sim.emulator import Emulator
from stepmpc.sim.inprocess import InProcessHardware
from stepmpc.stats import median_p99


class _PacketTimes(InProcessHardware):
    """The in-process hardware, keeping for each packet it hands the node (one per
    `Controller.step`, in the order of the node's step times) its hardware time (s) and the
    wall-clock instant it was handed over (`time.perf_counter_ns`, ns: the tick starts then)."""

    def __init__(self, emulator: Emulator, duration: float):
        super().__init__(emulator, duration)
        self.packet_times: list[float] = []
        self.handed_ns: list[int] = []

    def next_packet(self, timeout: float = 0.0):
        packet = super().next_packet(timeout)
        self.packet_times.append(packet.hw_time)
        self.handed_ns.append(time.perf_counter_ns())
        return packet


def _stats(samples_us) -> dict:
    values = np.asarray(samples_us, float)
    if values.size == 0:
        return {"count": 0}
    spread = median_p99(values, digits=1)
    return {"count": int(values.size), "median_us": spread["median"], "p99_us": spread["p99"],
            "max_us": round(float(values.max()), 1)}


def _during_solves(start_ns: np.ndarray, tick_us: np.ndarray, submitted: np.ndarray, solve_us) -> np.ndarray:
    """Which ticks (wall-clock starts `start_ns`, ns, and durations `tick_us`) overlap a worker
    solve: the one submitted by tick `submitted[i]` (in its `after_step`, before the next tick
    starts) runs from that tick's start until `solve_us[i]` after the next tick's start, an
    interval that may hold a tick too many. A polled solve's tick is never the last tick."""
    end_ns = start_ns + (1e3 * tick_us).astype(np.int64)
    during = np.zeros(len(start_ns), dtype=bool)
    for tick, us in zip(submitted, solve_us):
        during |= (start_ns < start_ns[tick + 1] + int(1e3 * us)) & (end_ns > start_ns[tick])
    return during


def _closed_loop(config, scenario: str, seconds: float, strategy: str, lmpc_thread: bool) -> dict:
    """One closed-loop run; with `lmpc_thread` in the realtime runtime's configuration (module text)."""
    emulator = Emulator(config, scenario)
    start_base = emulator.ground_truth().base_position
    hardware = _PacketTimes(emulator, seconds)
    realtime, switch_interval = None, sys.getswitchinterval()
    if lmpc_thread:
        realtime = RealtimeProcess(dataclasses.replace(config.hardware.realtime, priority=0),
                                   "stepmpc bench controller")
        realtime.start()  # the interpreter's switch interval, for the whole process: restored below
    try:
        node = RuntimeNode(config, strategy, hardware, lmpc_thread=lmpc_thread, realtime=realtime)
        try:
            stats = node.run()
            end = emulator.ground_truth()
        finally:
            node.close()
    finally:
        sys.setswitchinterval(switch_interval)
    counters = node.controller.counters
    tick_us = np.asarray(stats.tick_us)
    report = {"lmpc_thread": lmpc_thread, "seconds": round(emulator.time, 3), "controller_step": _stats(tick_us),
              "after_step": _stats(stats.after_step_us)}
    if lmpc_thread:
        # a solve's state time is the hardware time of the packet whose tick submitted it
        tick_of_packet = {t: i for i, t in enumerate(hardware.packet_times[:len(tick_us)])}
        submitted = np.array([tick_of_packet[t] for t in counters.lmpc_solve_at], dtype=int)
        during = _during_solves(np.asarray(hardware.handed_ns[:len(tick_us)], dtype=np.int64), tick_us, submitted,
                                counters.lmpc_solve_us)
        report["controller_step_during_solve"] = _stats(tick_us[during])
        report["controller_step_outside_solve"] = _stats(tick_us[~during])
    else:
        solved_in_tick = set(counters.lmpc_solve_at)
        report["controller_step_without_lmpc"] = _stats(
            [us for us, t in zip(tick_us, hardware.packet_times) if t not in solved_in_tick])
    velocity = (end.base_position - start_base)[:2] / max(emulator.time, 1e-9)
    report.update({
        "tsc": _stats(counters.tsc_us), "lmpc": _stats(counters.lmpc_solve_us), "lmpc_c": _stats(counters.lmpc_c_us),
        "qp_failures": counters.qp_failures, "qp_relaxed": counters.qp_relaxed, "lmpc_failures": counters.lmpc_failures,
        "touchdowns": counters.touchdowns, "fall": None if emulator.fall is None else emulator.fall.reason,
        "disarmed_unhealthy": stats.disarmed_unhealthy, "rearms": stats.rearms,
        "mean_velocity_xy": [round(float(v), 3) for v in velocity],
    })
    return report


def run(config, scenario: str, seconds: float, strategy: str) -> dict:
    """The bench's report (module text): `lockstep`, and for the LMPC `lmpc_thread` too."""
    report = {"scenario": scenario, "strategy": strategy, "cpus": sorted(os.sched_getaffinity(0)),
              "tick_period_us": round(1e6 * config.hardware.tick_period, 1),
              "lockstep": _closed_loop(config, scenario, seconds, strategy, lmpc_thread=False)}
    if strategy == "lmpc":
        realtime = report["lmpc_thread"] = _closed_loop(config, scenario, seconds, strategy, lmpc_thread=True)
        figures = (("controller_step", "controller_step"), ("during_solve", "controller_step_during_solve"),
                   ("outside_solve", "controller_step_outside_solve"), ("after_step", "after_step"))
        report["realtime_tick"] = {name: {key: realtime[figure].get(key) for key in ("median_us", "p99_us")}
                                   for name, figure in figures}
    return report
