"""Lockstep closed loop for the runtime's tests: the Controller against the in-process Emulator
(with its configured sensor noise and latency), one hardware tick per controller step."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from stepmpc.config.scenario import Scenario
from stepmpc.messages import VelocityCommand
from stepmpc.runtime.controller import Controller
from stepmpc.sim.emulator import Emulator


@dataclass
class Run:
    """Ground truth and estimate per tick: time (s), base position (m), yaw (rad), CoM (m) and its
    velocity (m/s), estimated CoM and velocity; whether and when the robot fell."""

    time: np.ndarray
    base: np.ndarray
    yaw: np.ndarray
    com: np.ndarray
    com_velocity: np.ndarray
    est_com: np.ndarray
    est_com_velocity: np.ndarray
    fall: object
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


def _yaw(quat_xyzw) -> float:
    x, y, z, w = quat_xyzw
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def run(config, scenario: Scenario | str, seconds: float, strategy: str = "cp-bounded",
        command: Callable[[float], VelocityCommand] | None = None, seed: int = 0, lmpc_thread: bool = False) -> Run:
    """Run `seconds` of `scenario` (a name or a `Scenario`) in lockstep; `command(t)` overrides the
    scenario's velocity; `seed` seeds the emulator's noise sources; `lmpc_thread` as `Controller`'s."""
    emulator = Emulator(config, scenario, seed=seed)
    controller = Controller(config, strategy, lmpc_thread)
    try:
        packet = emulator.reset()
        emulator.arm()
        rows = []
        for _ in range(int(round(seconds * config.hardware.tick_rate))):
            cmd = emulator.velocity_command() if command is None else command(emulator.time)
            packet = emulator.tick(controller.step(packet, cmd))
            truth, state = emulator.ground_truth(), controller.state
            rows.append((truth.hw_time, *truth.base_position, _yaw(truth.base_quat_xyzw), *truth.com_position,
                         *truth.com_velocity, *state.com, *state.com_velocity))
            if emulator.fallen:
                break
        data = np.array(rows)
        return Run(time=data[:, 0], base=data[:, 1:4], yaw=data[:, 4], com=data[:, 5:8], com_velocity=data[:, 8:11],
                   est_com=data[:, 11:14], est_com_velocity=data[:, 14:17], fall=emulator.fall, controller=controller)
    finally:
        controller.close()
        emulator.close()
