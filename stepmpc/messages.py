"""Messages between the controller (runtime) and the robot's hardware (or its emulator).

This module is the contract between the two processes: both import it, nothing else crosses the
link. Units SI; frames x forward, y left, z up. Joint vectors have `N_JOINTS` entries in
`RobotConfig.actuated_joint_names` order. The IMU frame is the torso (base link) frame.

The wire format (fixed little-endian layout, schema version, robot id, sequence number,
timestamp, payload) is implemented by `encode` / `decode` (see the emulator issue).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

N_JOINTS = 18


def _zeros(n: int = N_JOINTS):
    return field(default_factory=lambda: np.zeros(n))


class DriveMode(IntEnum):
    """State of the joint drivers as the hardware reports it."""

    DISARMED = 0  # no torque; waiting for an ARM request
    ARMED = 1  # following joint commands
    DAMPING = 2  # watchdog tripped: joints damped until re-armed


@dataclass
class SensorPacket:
    """What the hardware reports each tick: encoders and IMU. Never ground truth."""

    seq: int = 0  # hardware tick counter
    hw_time: float = 0.0  # hardware clock, s
    drive_mode: int = DriveMode.DISARMED
    last_command_seq: int = -1  # seq of the command applied this tick (-1: none yet)
    joint_position: np.ndarray = _zeros()  # rad
    joint_velocity: np.ndarray = _zeros()  # rad/s
    joint_torque: np.ndarray = _zeros()  # applied joint torque as the drivers measure it, N m
    imu_quat_xyzw: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))  # IMU -> world
    imu_angular_velocity: np.ndarray = _zeros(3)  # in the IMU frame, rad/s
    imu_linear_acceleration: np.ndarray = _zeros(3)  # specific force in the IMU frame, m/s^2 (+g up at rest)


@dataclass
class JointCommand:
    """What the controller sends each tick, as motor drivers accept it:
    tau = tau_ff + kp (q_des - q) + kd (qd_des - qd), saturated at the actuator limits."""

    seq: int = 0  # controller's counter; in lockstep it equals the sensor seq it answers
    tau_ff: np.ndarray = _zeros()  # N m
    q_des: np.ndarray = _zeros()  # rad
    qd_des: np.ndarray = _zeros()  # rad/s
    kp: np.ndarray = _zeros()  # N m / rad
    kd: np.ndarray = _zeros()  # N m s / rad


@dataclass
class VelocityCommand:
    """The walking command for the controller, in the robot's heading frame."""

    seq: int = 0
    forward: float = 0.0  # m/s
    lateral: float = 0.0  # m/s, positive left
    yaw_rate: float = 0.0  # rad/s, positive counter-clockwise
