"""The robot's hardware as the emulator reproduces it (`config/hardware.toml`).

Physics and hardware-tick rates, command latency, sensor noise, the drivers' watchdog and
damping mode, the rotor-inertia treatment, the Zenoh link endpoints and how realtime runs are
scheduled. Units SI.
"""

from __future__ import annotations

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
    """Zenoh endpoints. Default: a loopback-only peer (no scouting, explicit tcp endpoints).
    Peer mode: the hardware side listens on `listen`, the runtime connects to `connect`. Client
    mode (through `stepmpc router`): both sides connect to `connect`; `listen` is unused."""

    mode: Literal["peer", "client"]
    listen: tuple[str, ...]
    connect: tuple[str, ...]
    robot_id: int = field(metadata=check(ge=0, le=65535))
    low_latency: bool = True  # Zenoh's low-latency unicast transport (no batching, no QoS); both ends must agree

    def validate(self) -> None:
        for endpoint in self.listen + self.connect:
            if "/" not in endpoint:
                raise ValueError(f"endpoint {endpoint!r} must look like tcp/HOST:PORT")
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
    rotor_inertia: Literal["none", "foot_link", "all_links"] = field(
        metadata=check(doc="how the reflected rotor inertia enters PyBullet (see sim/rotor.py)"))
    encoder: EncoderNoise
    imu: ImuNoise
    oracle: Oracle
    contact: Contact
    link: Link
    realtime: Realtime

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
