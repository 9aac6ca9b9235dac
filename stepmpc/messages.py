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


@dataclass
class GroundTruth:
    """The emulator's true state, for tools and visualisation only: never on the control
    channel. World frame; the base is the torso link frame (as `stepmpc.model`)."""

    seq: int = 0  # hardware tick of the sensor packet it belongs to
    hw_time: float = 0.0  # s
    base_position: np.ndarray = _zeros(3)  # m, world
    base_quat_xyzw: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))  # base -> world
    base_linear_velocity: np.ndarray = _zeros(3)  # of the base frame origin, world, m/s
    base_angular_velocity: np.ndarray = _zeros(3)  # world, rad/s
    base_linear_acceleration: np.ndarray = _zeros(3)  # of the base frame origin, world, m/s^2
    com_position: np.ndarray = _zeros(3)  # whole-body CoM, world, m
    com_velocity: np.ndarray = _zeros(3)  # world, m/s
    joint_position: np.ndarray = _zeros()  # rad, noise-free
    joint_velocity: np.ndarray = _zeros()  # rad/s, noise-free
    contact: np.ndarray = _zeros(2)  # 1.0 where the left / right foot touches the ground
    foot_wrench: np.ndarray = field(default_factory=lambda: np.zeros((2, 6)))  # left/right: force (N), torque
    # (N m) about the foot's sole point {F}, both in the world frame, exerted by the ground on the foot
    push_force: np.ndarray = _zeros(3)  # external push being applied, world, N
    push_point: np.ndarray = _zeros(3)  # its application point, world, m
    imu_gyro_bias: np.ndarray = _zeros(3)  # current gyro bias, IMU frame, rad/s
    imu_accel_bias: np.ndarray = _zeros(3)  # current accelerometer bias, IMU frame, m/s^2


@dataclass
class OracleState:
    """Opt-in (`stepmpc sim --oracle`): the base state with Gaussian noise, as the paper's own
    simulation gave its controller. World frame."""

    seq: int = 0
    hw_time: float = 0.0  # s
    base_position: np.ndarray = _zeros(3)  # m
    base_quat_xyzw: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))  # base -> world
    base_linear_velocity: np.ndarray = _zeros(3)  # m/s, world
    base_angular_velocity: np.ndarray = _zeros(3)  # rad/s, world


class ArmAction(IntEnum):
    DISARM = 0
    ARM = 1  # enable the drivers (also the explicit re-arm after a watchdog trip)


@dataclass
class ArmRequest:
    """The runtime asks the drivers to arm (or re-arm after a watchdog trip) or disarm."""

    seq: int = 0
    action: int = ArmAction.ARM


@dataclass
class EmulatorStatus:
    """The hardware's health, published every tick on the status key."""

    seq: int = 0  # hardware tick
    hw_time: float = 0.0  # s
    drive_mode: int = DriveMode.DISARMED
    watchdog_trips: int = 0  # times the watchdog switched the drives to damping
    deadline_misses: int = 0  # ticks without a fresh command (realtime); previous command held
    rejected_messages: int = 0  # malformed packets refused (wrong version, size, robot id, NaN/inf)
    last_command_seq: int = -1
    fallen: bool = False
    fall_time: float = -1.0  # s, -1 while standing
