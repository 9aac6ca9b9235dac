"""The robot's hardware as the emulator reproduces it (`config/hardware.toml`).

Physics and hardware-tick rates, command latency, sensor noise, the drivers' watchdog and
damping mode, the rotor-inertia treatment, the Zenoh link endpoints, how realtime runs are
scheduled, and the faults the emulator injects (`[faults]`, all off by default). Units SI.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from .loader import check


@dataclass(frozen=True)
class EncoderNoise:
    position_std: float = field(metadata=check(ge=0.0, unit="rad", doc="white noise on joint angles"))
    position_resolution: float = field(metadata=check(ge=0.0, unit="rad", doc="quantisation step (0: none)"))
    velocity_std: float = field(metadata=check(ge=0.0, unit="rad/s", doc="white noise on joint velocities"))


@dataclass(frozen=True)
class ImuNoise:
    """White noise plus a bias that performs a random walk (std of its increment per sqrt(s))."""

    gyro_std: float = field(metadata=check(ge=0.0, unit="rad/s"))
    gyro_bias_walk: float = field(metadata=check(ge=0.0, unit="rad/s/sqrt(s)"))
    accel_std: float = field(metadata=check(ge=0.0, unit="m/s^2"))
    accel_bias_walk: float = field(metadata=check(ge=0.0, unit="m/s^2/sqrt(s)"))
    orientation_std: float = field(metadata=check(ge=0.0, unit="rad", doc="per-axis orientation error"))
    orientation_bias_walk: float = field(metadata=check(ge=0.0, unit="rad/sqrt(s)", doc="orientation drift"))


@dataclass(frozen=True)
class Oracle:
    """Opt-in base-state publication with Gaussian noise (as the paper's own simulation did)."""

    position_std: float = field(metadata=check(ge=0.0, unit="m"))
    velocity_std: float = field(metadata=check(ge=0.0, unit="m/s"))
    orientation_std: float = field(metadata=check(ge=0.0, unit="rad"))
    angular_velocity_std: float = field(metadata=check(ge=0.0, unit="rad/s"))


@dataclass(frozen=True)
class Contact:
    lateral_friction: float = field(metadata=check(gt=0.0))
    spinning_friction: float = field(metadata=check(ge=0.0, unit="m"))


@dataclass(frozen=True)
class Link:
    """Zenoh endpoints. Default: a loopback-only peer (no scouting, explicit tcp endpoints);
    with `certificates`, mutual TLS and access control (tls/ endpoints, peer mode).
    Peer mode: the hardware side listens on `listen`, the runtime connects to `connect`. Client
    mode (through `stepmpc router`): both sides connect to `connect`; `listen` is unused."""

    mode: Literal["peer", "client"]
    listen: tuple[str, ...]
    connect: tuple[str, ...]
    robot_id: int = field(metadata=check(ge=0, le=65535))
    low_latency: bool = True  # Zenoh's low-latency unicast transport (no batching, no QoS); both ends must agree
    # Mutual TLS and access control (stepmpc.link): the directory `stepmpc link certs DIR` made (absolute,
    # or relative to where the processes run); "": plain tcp.
    certificates: str = ""

    def validate(self) -> None:
        for endpoint in self.listen + self.connect:
            if "/" not in endpoint:
                raise ValueError(f"endpoint {endpoint!r} must look like tcp/HOST:PORT")
            if self.certificates and not endpoint.startswith("tls/"):
                raise ValueError(f"with certificates every endpoint must be tls/HOST:PORT (got {endpoint!r})")
            if not self.certificates and endpoint.startswith("tls/"):
                raise ValueError(f"endpoint {endpoint!r} needs certificates = DIR (`stepmpc link certs DIR` makes them)")
        if self.certificates and self.mode != "peer":
            raise ValueError("certificates (TLS with access control) need mode = \"peer\": the hardware side "
                             "enforces who may command, a router would not")
        if not self.connect:
            raise ValueError("connect must name at least one endpoint (the runtime connects there)")
        if self.mode == "peer" and not self.listen:
            raise ValueError("in peer mode the hardware side needs a listen endpoint")


@dataclass(frozen=True)
class Realtime:
    """How a realtime run's processes are scheduled (`--realtime` of `stepmpc session`, `sim`
    and `runtime`; lockstep runs never use it). See `stepmpc.realtime`."""

    priority: int = field(metadata=check(ge=0, le=98, doc="SCHED_FIFO priority of each process's tick "
                                         "thread, Zenoh's one above, workers one below; 0: the normal scheduler"))
    switch_interval: float = field(metadata=check(ge=1e-5, le=0.1, unit="s",
                                                  doc="the interpreter's GIL switch interval (Python's own: 0.005)"))
    collect_between_ticks: bool = field(metadata=check(
        doc="the garbage collector's young generations only between ticks, the set-up frozen, no full collection"))


@dataclass(frozen=True)
class PacketFaults:
    """Faults of one direction of the link (`[faults.sensor]`: packets out, `[faults.command]`:
    joint commands in), each packet drawn independently. A burst loses `burst_length` packets in
    a row; a reordered packet goes out after the next one that is not lost (the receiver then
    finds it older than what it has and drops it)."""

    loss: float = field(default=0.0, metadata=check(ge=0.0, le=1.0, doc="probability a packet is lost"))
    burst_rate: float = field(default=0.0, metadata=check(ge=0.0, le=1.0,
                                                           doc="probability per packet that a burst of losses starts"))
    burst_length: int = field(default=0, metadata=check(ge=0, le=10000, doc="packets a burst loses"))
    duplicate: float = field(default=0.0, metadata=check(ge=0.0, le=1.0, doc="probability a packet arrives twice"))
    reorder: float = field(default=0.0, metadata=check(ge=0.0, le=1.0,
                                                        doc="probability a packet arrives after the next one"))

    @property
    def active(self) -> bool:
        return bool(self.loss or (self.burst_rate and self.burst_length) or self.duplicate or self.reorder)

    def validate(self) -> None:
        if self.burst_rate > 0.0 and self.burst_length == 0:
            raise ValueError("burst_rate > 0 needs burst_length >= 1")


@dataclass(frozen=True)
class Faults:
    """Faults the emulator injects (`stepmpc experiment faults` grades them), all off by
    default; each kind draws from its own generator seeded from the run's seed. See sim/faults.py."""

    sensor: PacketFaults = field(default_factory=PacketFaults)
    command: PacketFaults = field(default_factory=PacketFaults)
    latency_jitter_ticks: int = field(default=0, metadata=check(
        ge=0, le=100, doc="a command acts latency_ticks + U{-J..J} ticks after it arrives (at least 0)"))
    imu_gyro_bias: tuple[float, float, float] = field(default=(0.0, 0.0, 0.0), metadata=check(
        ge=-10.0, le=10.0, unit="rad/s", doc="constant gyro bias, IMU frame, on top of its random walk"))
    imu_accel_bias: tuple[float, float, float] = field(default=(0.0, 0.0, 0.0), metadata=check(
        ge=-50.0, le=50.0, unit="m/s^2", doc="constant accelerometer bias, IMU frame"))
    imu_noise_scale: float = field(default=1.0, metadata=check(
        ge=0.0, le=100.0, doc="multiplies every [imu] white-noise std and bias walk"))
    encoder_offset: dict[str, float] = field(default_factory=dict, metadata=check(
        ge=-math.pi, le=math.pi, unit="rad", doc="joint name -> constant offset of its measured angle"))
    torque_limit_scale: float = field(default=1.0, metadata=check(
        gt=0.0, le=1.0, doc="the drivers' torque limits times this (derating)"))

    @property
    def active(self) -> bool:
        """Whether any fault is on (off: the emulator runs exactly as without this table)."""
        return (self.sensor.active or self.command.active or self.latency_jitter_ticks > 0
                or any(self.imu_gyro_bias) or any(self.imu_accel_bias) or self.imu_noise_scale != 1.0
                or any(self.encoder_offset.values()) or self.torque_limit_scale != 1.0)


def _divides(slow: float, fast: float) -> bool:
    """Whether rate `fast` is an integer multiple (>= 1) of rate `slow`."""
    ratio = fast / slow
    return ratio >= 1.0 and abs(ratio - round(ratio)) <= 1e-9


@dataclass(frozen=True)
class HardwareConfig:
    physics_rate: float = field(metadata=check(ge=200.0, le=10000.0, unit="Hz"))
    tick_rate: float = field(metadata=check(ge=100.0, le=2000.0, unit="Hz", doc="hardware (sensor/command) tick"))
    telemetry_rate: float = field(metadata=check(gt=0.0, unit="Hz", doc="status and tools' ground truth on the link"))
    latency_ticks: int = field(metadata=check(ge=0, le=100, doc="a command for tick n acts at tick n + latency"))
    watchdog_timeout: float = field(metadata=check(gt=0.0, unit="s"))
    damping_gain: float = field(metadata=check(ge=0.0, unit="N m s/rad", doc="kd of the drivers' damping mode"))
    lockstep_timeout: float = field(metadata=check(gt=0.0, unit="s", doc="lockstep: wait this long for a command"))
    controller_grace: float = field(metadata=check(
        ge=0.0, le=600.0, unit="s", doc="lockstep: a silent controller's drives damped, end the run after this long"))
    lockstep_overlap: bool = field(metadata=check(
        doc="lockstep: simulate tick n while the runtime computes command n, where exact (`overlaps`)"))
    rotor_inertia: Literal["none", "foot_link", "all_links"] = field(
        metadata=check(doc="how the reflected rotor inertia enters PyBullet (see sim/rotor.py)"))
    encoder: EncoderNoise
    imu: ImuNoise
    oracle: Oracle
    contact: Contact
    link: Link
    realtime: Realtime
    faults: Faults = field(default_factory=Faults)

    @property
    def overlaps(self) -> bool:
        """Whether a lockstep run simulates tick n while the runtime computes command n
        (`lockstep_overlap`): only where that is exact, where no command can act in the tick of
        the packet it answers (a latency of at least one tick, jitter included:
        latency_ticks - latency_jitter_ticks >= 1); else the serial loop (stepmpc.sim.node)."""
        return self.lockstep_overlap and self.latency_ticks - self.faults.latency_jitter_ticks >= 1

    @property
    def physics_steps_per_tick(self) -> int:
        return round(self.physics_rate / self.tick_rate)

    @property
    def ticks_per_telemetry(self) -> int:
        return round(self.tick_rate / self.telemetry_rate)

    @property
    def tick_period(self) -> float:
        """Hardware tick period, s."""
        return 1.0 / self.tick_rate

    def validate(self) -> None:
        if not _divides(self.tick_rate, self.physics_rate):
            raise ValueError(f"physics_rate {self.physics_rate} Hz must be an integer multiple of tick_rate "
                             f"{self.tick_rate} Hz")
        if not _divides(self.telemetry_rate, self.tick_rate):
            raise ValueError(f"telemetry_rate {self.telemetry_rate} Hz must divide tick_rate {self.tick_rate} Hz")
        if self.watchdog_timeout < 2.0 / self.tick_rate:
            raise ValueError(f"watchdog_timeout {self.watchdog_timeout} s must span at least two ticks")
