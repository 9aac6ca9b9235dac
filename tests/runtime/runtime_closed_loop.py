"""Lockstep closed loop for the runtime's tests: the real `RuntimeNode` (arming, health checks,
disarming) on the in-process emulator (`InProcessHardware`, with its configured sensor noise and
latency), one hardware tick per controller step."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from stepmpc.app.summary import quat_to_matrix
from stepmpc.config.scenario import Scenario
from stepmpc.messages import VelocityCommand
from stepmpc.model import yaw_of
from stepmpc.runtime.controller import Controller
from stepmpc.runtime.node import RuntimeNode, RuntimeStats
from stepmpc.sim.emulator import Emulator
from stepmpc.sim.inprocess import InProcessHardware


@dataclass
class Run:
    """Ground truth after each tick and the node's estimate of the packet before it: time (s),
    base position (m), yaw (rad), CoM (m) and its velocity (m/s), estimated CoM and velocity;
    whether and when the robot fell; the node's statistics and its controller."""

    time: np.ndarray
    base: np.ndarray
    yaw: np.ndarray
    com: np.ndarray
    com_velocity: np.ndarray
    est_com: np.ndarray
    est_com_velocity: np.ndarray
    fall: object
    stats: RuntimeStats
    controller: Controller

    def window(self, start: float, end: float) -> np.ndarray:
        return (self.time >= start) & (self.time <= end)

    def mean_velocity(self, start: float, end: float) -> np.ndarray:
        """Mean base velocity over [start, end] (s) from the displacement, world x, y (m/s)."""
        idx = np.flatnonzero(self.window(start, end))
        return (self.base[idx[-1], :2] - self.base[idx[0], :2]) / (self.time[idx[-1]] - self.time[idx[0]])

    def mean_yaw_rate(self, start: float, end: float) -> float:
        idx = np.flatnonzero(self.window(start, end))
        yaw = np.unwrap(self.yaw[idx])
        return float((yaw[-1] - yaw[0]) / (self.time[idx[-1]] - self.time[idx[0]]))


def run(config, scenario: Scenario | str, seconds: float, strategy: str = "cp-bounded",
        command: Callable[[float], VelocityCommand] | None = None, seed: int = 0, lmpc_thread: bool = False) -> Run:
    """Run `seconds` of `scenario` (a name or a `Scenario`) in lockstep; `command(t)` overrides the
    scenario's velocity; `seed` seeds the emulator's noise sources; `lmpc_thread` as `Controller`'s."""
    truth_rows = []

    def record(emulator: Emulator) -> None:
        truth = emulator.ground_truth()
        truth_rows.append((truth.hw_time, *truth.base_position, yaw_of(quat_to_matrix(truth.base_quat_xyzw)),
                           *truth.com_position, *truth.com_velocity))

    hardware = InProcessHardware(Emulator(config, scenario, seed=seed), seconds, command, record)
    node = RuntimeNode(config, strategy, hardware, lmpc_thread=lmpc_thread)
    try:
        stats = node.run()
    finally:
        node.close()
    truth = np.array(truth_rows)
    est_com, est_com_velocity = np.array(node.rows["com_position"]), np.array(node.rows["com_velocity"])
    assert len(est_com) == len(truth) == stats.answered  # one tick per answered packet
    return Run(time=truth[:, 0], base=truth[:, 1:4], yaw=truth[:, 4], com=truth[:, 5:8], com_velocity=truth[:, 8:11],
               est_com=est_com, est_com_velocity=est_com_velocity, fall=hardware.emulator.fall, stats=stats,
               controller=node.controller)
