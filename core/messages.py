"""Messages between the controller (runtime) and the robot's hardware (or its emulator).

This module is the contract between the two processes: both import it, nothing else crosses the
link. Units SI; frames x forward, y left, z up. Joint vectors have `N_JOINTS` entries in
`RobotConfig.actuated_joint_names` order. The IMU frame is the torso (base link) frame.

Wire format (`encode` / `decode`): a 32-byte little-endian header, the payload, then a CRC-32.

    offset size  field
    0      4     magic b"SMPC"
    4      2     schema version (SCHEMA_VERSION), uint16
    6      2     message kind (KINDS), uint16
    8      2     robot id, uint16
    10     2     reserved, zero
    12     4     payload size in bytes, uint32
    16     8     sequence number (the message's `seq`), int64
    24     8     timestamp, s (the message's `hw_time`, or 0.0), float64
    32     ...   payload: the message's other fields in declaration order, packed without
                 padding; int fields int64, float fields and arrays float64 (row-major), bools uint8
    32+size 4    CRC-32 (IEEE 802.3, as zlib.crc32) of every byte before it, uint32

`decode` refuses with a `MessageError` (a ValueError naming what is wrong) a wrong magic or
version, a checksum that does not match (checked before anything else is read), a wrong kind,
robot id or size, and any NaN or infinity; it never returns a partial message. The CRC catches
corruption, not forgery: that is the link's access control.
"""

from __future__ import annotations

import dataclasses
import struct
import zlib
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any

import numpy as np

from .finite import all_finite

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

    seq: int = 0  # the seq of the sensor packet it answers (the hardware's acceptance rules: README, "Faults")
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
    imu_orientation_bias: np.ndarray = _zeros(3)  # current orientation error, rotation vector in the IMU frame, rad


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
    """What an ArmRequest asks; the hardware refuses (and counts) any other value."""

    DISARM = 0
    ARM = 1  # enable the drivers (also the explicit re-arm after a watchdog trip); resets command acceptance


@dataclass
class ArmRequest:
    """The runtime asks the drivers to arm (or re-arm after a watchdog trip) or disarm."""

    seq: int = 0
    action: int = ArmAction.ARM


@dataclass
class EmulatorStatus:
    """The hardware's health, on the status key at the telemetry rate and when it changes."""

    seq: int = 0  # hardware tick
    hw_time: float = 0.0  # s
    drive_mode: int = DriveMode.DISARMED
    watchdog_trips: int = 0  # times the watchdog switched the drives to damping
    deadline_misses: int = 0  # ticks without a fresh command (realtime); previous command held
    rejected_messages: int = 0  # frames refused undecoded (magic, version, checksum, kind, robot id, size, NaN/inf)
    # Well-formed commands and arm requests the hardware refused, by reason (README, "Faults"):
    refused_future: int = 0  # commands naming a sensor packet not sent yet
    refused_stale: int = 0  # commands naming a packet older than the watchdog timeout
    refused_repeated: int = 0  # commands not newer than the last accepted one (duplicates, backward seq)
    refused_invalid: int = 0  # commands the drivers cannot take (negative gains)
    refused_arm: int = 0  # arm requests with an unknown action
    last_command_seq: int = -1
    fallen: bool = False
    fall_time: float = -1.0  # s, -1 while standing


@dataclass
class EstimateAndPlan:
    """The runtime's view of the robot, for tools and visualisation only (the live view): its
    estimate and its stepping plan, at the telemetry rate, after the tick's command is out. World
    frame; the base is the torso link frame (as `stepmpc.model`). The hardware never reads it."""

    seq: int = 0  # the sensor packet (hardware tick) it answered
    hw_time: float = 0.0  # that packet's hardware time, s
    base_position: np.ndarray = _zeros(3)  # m, estimated
    base_quat_xyzw: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))  # base -> world
    joint_position: np.ndarray = _zeros()  # rad, as the controller used them
    com_position: np.ndarray = _zeros(3)  # whole-body CoM, m, estimated
    com_velocity: np.ndarray = _zeros(3)  # m/s, estimated
    capture_point: np.ndarray = _zeros(3)  # xi = c + c_dot / omega (m; omega from the nominal CoM height),
    # at the height of the lower estimated sole
    stance_side: int = -1  # the gait's stance foot: 0 left, 1 right, -1 standing
    has_step_target: bool = False  # step_target holds a step (walking, or kept from the last walking tick)
    step_target: np.ndarray = _zeros(3)  # the swing foot's planned landing point (sole), m
    has_plan: bool = False  # plan_steps holds the LMPC's plan (none with the capture-point strategies)
    plan_time: float = 0.0  # the plan's start, s
    plan_steps: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))  # its next two steps, m


# ---------------------------------------------------------------------------- wire codec
SCHEMA_VERSION = 2  # 2: the CRC-32 trailer, EmulatorStatus's refusal counts
MAGIC = b"SMPC"
HEADER = struct.Struct("<4sHHHHIqd")
CHECKSUM = struct.Struct("<I")  # the trailer: CRC-32 of the header and payload
# Message kind numbers on the wire; never renumber (add new kinds at the end).
KINDS: dict[type, int] = {SensorPacket: 1, JointCommand: 2, VelocityCommand: 3, GroundTruth: 4,
                          OracleState: 5, ArmRequest: 6, EmulatorStatus: 7, EstimateAndPlan: 8}
_HEADER_FIELDS = ("seq", "hw_time")


class MessageError(ValueError):
    """A packet was refused. `reason` is one of: magic, version, checksum, kind, robot_id, size,
    non_finite."""

    def __init__(self, reason: str, detail: str):
        self.reason = reason
        super().__init__(f"{reason}: {detail}")


def _payload_dtype(cls: type) -> np.dtype:
    """The payload layout of a message class, derived from its fields' defaults."""
    default = cls()
    fields = []
    for f in dataclasses.fields(cls):
        if f.name in _HEADER_FIELDS:
            continue
        value = getattr(default, f.name)
        if isinstance(value, np.ndarray):
            fields.append((f.name, "<f8", value.shape))
        elif isinstance(value, bool):
            fields.append((f.name, "u1"))
        elif isinstance(value, int):
            fields.append((f.name, "<i8"))
        else:
            fields.append((f.name, "<f8"))
    return np.dtype(fields)


_DTYPES = {cls: _payload_dtype(cls) for cls in KINDS}
_BY_NUMBER = {number: cls for cls, number in KINDS.items()}
_INT64 = struct.Struct("<q")


@dataclass(frozen=True)
class _Layout:
    """Where `decode` reads one kind's payload (a tick decodes a packet: no per-field NumPy
    indexing). `float_runs`: (byte offset in the payload, count) of each run of adjacent float64
    values, each checked for NaN and infinity at once; `fields`: per payload field in order, its
    name, dtype kind ("f", "i", "u"), byte offset, shape (() for a scalar), and for floats its
    run, its first index in it and its count of values; `has_hw_time`: the header's timestamp
    is the message's `hw_time`."""

    float_runs: tuple[tuple[int, int], ...]
    fields: tuple[tuple[str, str, int, tuple[int, ...], int, int, int], ...]
    has_hw_time: bool


def _layout(cls: type) -> _Layout:
    dtype = _DTYPES[cls]
    runs: list[list[int]] = []
    fields = []
    for name in dtype.names:
        sub, offset = dtype.fields[name][:2]
        run = start = -1
        count = int(np.prod(sub.shape, dtype=int))
        if sub.base.kind == "f":
            if not (runs and runs[-1][0] + 8 * runs[-1][1] == offset):  # not adjacent to the run before
                runs.append([offset, 0])
            run, start = len(runs) - 1, runs[-1][1]
            runs[-1][1] += count
        fields.append((name, sub.base.kind, offset, sub.shape, run, start, count))
    return _Layout(tuple((offset, count) for offset, count in runs), tuple(fields),
                   "hw_time" in {f.name for f in dataclasses.fields(cls)})


_LAYOUTS = {cls: _layout(cls) for cls in KINDS}


def payload_dtype(cls: type) -> np.dtype:
    """The payload layout of message class `cls` on the wire (after the header)."""
    return _DTYPES[cls]


def wire_size(cls: type) -> int:
    """Bytes on the wire for one message of class `cls`."""
    return HEADER.size + _DTYPES[cls].itemsize + CHECKSUM.size


def seal(frame: bytes) -> bytes:
    """`frame` (a header and a payload) with its CRC-32 trailer appended."""
    return frame + CHECKSUM.pack(zlib.crc32(frame))


def encode(msg: Any, robot_id: int = 0) -> bytes:
    """The wire bytes of a message (one of the classes in KINDS)."""
    cls = type(msg)
    dtype = _DTYPES[cls]
    payload = np.zeros((), dtype)
    for name in dtype.names:
        payload[name] = getattr(msg, name)
    header = HEADER.pack(MAGIC, SCHEMA_VERSION, KINDS[cls], robot_id, 0, dtype.itemsize, int(msg.seq),
                         float(getattr(msg, "hw_time", 0.0)))
    return seal(header + payload.tobytes())


def decode(kind: type, data: bytes, robot_id: int | None = None) -> Any:
    """A message of class `kind` from wire bytes; `robot_id`, if given, must match.
    Raises MessageError saying what is wrong."""
    data = bytes(data)
    if len(data) < HEADER.size + CHECKSUM.size:
        raise MessageError("size", f"{len(data)} bytes is shorter than the {HEADER.size}-byte header and the "
                                   f"{CHECKSUM.size}-byte checksum")
    magic, version, number, rid, _, size, seq, stamp = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise MessageError("magic", f"expected {MAGIC!r}, got {magic!r}")
    if version != SCHEMA_VERSION:
        raise MessageError("version", f"schema version {version}, this build speaks {SCHEMA_VERSION}")
    (checksum,) = CHECKSUM.unpack_from(data, len(data) - CHECKSUM.size)
    body = data[:-CHECKSUM.size]
    if zlib.crc32(body) != checksum:
        raise MessageError("checksum", f"CRC-32 {zlib.crc32(body):#010x} of the frame, trailer says {checksum:#010x}")
    if number != KINDS[kind]:
        name = _BY_NUMBER[number].__name__ if number in _BY_NUMBER else f"unknown kind {number}"
        raise MessageError("kind", f"expected {kind.__name__}, got {name}")
    if robot_id is not None and rid != robot_id:
        raise MessageError("robot_id", f"packet for robot {rid}, this is robot {robot_id}")
    dtype = _DTYPES[kind]
    if size != dtype.itemsize or len(body) != HEADER.size + dtype.itemsize:
        raise MessageError("size", f"{kind.__name__} payload must be {dtype.itemsize} bytes "
                                   f"(header says {size}, packet carries {len(body) - HEADER.size})")
    if not np.isfinite(stamp):
        raise MessageError("non_finite", f"timestamp is {stamp}")
    layout = _LAYOUTS[kind]
    runs = [np.frombuffer(body, "<f8", count, HEADER.size + offset) for offset, count in layout.float_runs]
    if not all(map(all_finite, runs)):
        bad = next(name for name, base, _, _, run, start, count in layout.fields
                   if base == "f" and not np.isfinite(runs[run][start:start + count]).all())
        raise MessageError("non_finite", f"{kind.__name__}.{bad} contains NaN or infinity")
    runs = [run.copy() for run in runs]  # writable, and independent of the frame's bytes
    values: dict[str, Any] = {"seq": int(seq)}
    if layout.has_hw_time:
        values["hw_time"] = float(stamp)
    for name, base, offset, shape, run, start, count in layout.fields:
        if base == "f":
            values[name] = runs[run][start:start + count].reshape(shape) if shape else float(runs[run][start])
        elif base == "u":
            values[name] = bool(body[HEADER.size + offset])
        else:
            values[name] = _INT64.unpack_from(body, HEADER.size + offset)[0]
    return kind(**values)
