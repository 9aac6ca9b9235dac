"""The Zenoh link between the runtime and the hardware (robot or emulator).

Both processes open a session with `open_session` and exchange `stepmpc.messages` wire bytes on
the key expressions below (`keys(robot_id)`). The default session is a loopback-only peer:
multicast and gossip scouting off, explicit tcp endpoints on 127.0.0.1, so nothing reaches the
network; endpoints come from `config/hardware.toml` [link]. Across machines, either the runtime
connects to the hardware's listen endpoint directly (peer mode), or both sides run in client
mode and connect to a `stepmpc router` (Zenoh routes between clients, not between peers that
have scouting off).

Key expressions (ROBOT is the robot id of [link]):

    stepmpc/ROBOT/hw/sensor        hardware -> runtime   SensorPacket, one per hardware tick
    stepmpc/ROBOT/hw/command       runtime -> hardware   JointCommand
    stepmpc/ROBOT/hw/arm           runtime -> hardware   ArmRequest (arm, re-arm after a trip, disarm)
    stepmpc/ROBOT/hw/status        hardware -> all       EmulatorStatus, at the telemetry rate and on change
    stepmpc/ROBOT/hw/oracle        hardware -> runtime   OracleState (only in oracle mode)
    stepmpc/ROBOT/cmd/velocity     scenario -> runtime   VelocityCommand, on change and at the telemetry rate;
                                                         its seq: the hardware tick it holds from (0: at once)
    stepmpc/ROBOT/tools/ground_truth  emulator -> tools  GroundTruth, at the telemetry rate: tools, visualisation
                                                         only; a controller must never subscribe
    stepmpc/ROBOT/tools/estimate_plan runtime -> tools   EstimateAndPlan, at the telemetry rate: the runtime's
                                                         estimate and plan for tools (the live view); the
                                                         hardware routes it, never reads it

Networked robot: with [link] `certificates = "DIR"` (made by `stepmpc link certs DIR`,
`stepmpc.link_certs`) every endpoint is `tls/HOST:PORT` and both ends present a certificate that
the link's own authority signed (mutual TLS; Zenoh's `transport/link/tls`, no other protocol
accepted): a peer without one cannot connect. The hardware side also runs Zenoh's access
control (`hardware_access_control`), default deny: only the runtime's identity may put on the
command and arm keys (and estimate_plan), the runtime and the observer (tools) may subscribe to
what the hardware publishes (and estimate_plan), nothing else passes. Without `certificates` (the
default) the link is plain tcp on loopback. Zenoh peers do not route between peers: a tool that
wants the runtime's estimate_plan connects to the hardware in client mode (the hardware's peer
routes for its clients; `stepmpc live` does).
"""

from __future__ import annotations

import json
import os
import queue
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import zenoh


@dataclass(frozen=True)
class Keys:
    sensor: str
    command: str
    arm: str
    status: str
    oracle: str
    velocity: str
    ground_truth: str
    estimate_plan: str


def keys(robot_id: int) -> Keys:
    """The key expressions of one robot."""
    prefix = f"stepmpc/{robot_id}"
    return Keys(sensor=f"{prefix}/hw/sensor", command=f"{prefix}/hw/command", arm=f"{prefix}/hw/arm",
                status=f"{prefix}/hw/status", oracle=f"{prefix}/hw/oracle", velocity=f"{prefix}/cmd/velocity",
                ground_truth=f"{prefix}/tools/ground_truth", estimate_plan=f"{prefix}/tools/estimate_plan")


def tls_settings(link, identity: str) -> dict[str, Any] | None:
    """Zenoh's `transport/link/tls` settings for `identity` (a key of `link_certs.IDENTITIES`)
    from [link] `certificates`: mutual TLS with that identity's certificate and key, trusting only
    the link's authority. None when the link has no certificates (plain tcp)."""
    if not link.certificates:
        return None
    from .config import ConfigError
    from .link_certs import certificate_path, key_path

    directory = Path(link.certificates)
    ca, certificate, key = certificate_path(directory, "ca"), certificate_path(directory, identity), key_path(
        directory, identity)
    for path in (ca, certificate, key):
        if not path.is_file():
            raise ConfigError("hardware", "link.certificates",
                              f"{path} is missing (make the link's certificates with `stepmpc link certs {directory}`)")
    return {"root_ca_certificate": str(ca), "enable_mtls": True,
            "listen_certificate": str(certificate), "listen_private_key": str(key),
            "connect_certificate": str(certificate), "connect_private_key": str(key)}


def hardware_access_control(robot_id: int) -> dict[str, Any]:
    """Zenoh's `access_control` settings of the hardware side (with certificates): default deny;
    the runtime's identity may put on the command and arm keys and on its estimate-and-plan key
    for tools (and is told of their subscribers); the runtime and the observer may subscribe to,
    and receive, what the hardware publishes and routes. Identities are the certificates' common
    names (`link_certs.IDENTITIES`)."""
    from .link_certs import IDENTITIES

    k = keys(robot_id)
    commands = [k.command, k.arm, k.estimate_plan]  # what the runtime may put
    published = [k.sensor, k.status, k.oracle, k.velocity, k.ground_truth, k.estimate_plan]
    rules = [
        {"id": "command", "permission": "allow", "flows": ["ingress"], "messages": ["put"], "key_exprs": commands},
        {"id": "command_subscribers", "permission": "allow", "flows": ["egress"], "messages": ["declare_subscriber"],
         "key_exprs": commands},
        {"id": "subscribe", "permission": "allow", "flows": ["ingress"], "messages": ["declare_subscriber"],
         "key_exprs": published},
        {"id": "receive", "permission": "allow", "flows": ["egress"], "messages": ["put"], "key_exprs": published},
    ]
    subjects = [{"id": identity, "cert_common_names": [IDENTITIES[identity]]} for identity in ("runtime", "observer")]
    policies = [{"rules": ["command", "command_subscribers", "subscribe", "receive"], "subjects": ["runtime"]},
                {"rules": ["subscribe", "receive"], "subjects": ["observer"]}]
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies}


def session_config(mode: str = "peer", listen: Sequence[str] = (), connect: Sequence[str] = (),
                   low_latency: bool = True, tls: dict[str, Any] | None = None,
                   access_control: dict[str, Any] | None = None) -> zenoh.Config:
    """A Zenoh configuration with scouting off and explicit endpoints (e.g. "tcp/127.0.0.1:7447").
    `low_latency`: Zenoh's low-latency unicast transport (no batching, no QoS priorities; about
    half the round trip on loopback, see `stepmpc bench link`); both ends of a link must agree.
    `tls`: `tls_settings` (then only tls/ endpoints are accepted); `access_control`: Zenoh's
    access-control settings (`hardware_access_control`)."""
    config = zenoh.Config()
    if tls is not None:
        config.insert_json5("transport/link/protocols", json.dumps(["tls"]))
        config.insert_json5("transport/link/tls", json.dumps(tls))
    if access_control is not None:
        config.insert_json5("access_control", json.dumps(access_control))
    if low_latency:
        config.insert_json5("transport/unicast/lowlatency", "true")
        config.insert_json5("transport/unicast/qos/enabled", "false")
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("listen/endpoints", json.dumps(list(listen)))
    config.insert_json5("connect/endpoints", json.dumps(list(connect)))
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("scouting/gossip/enabled", "false")
    return config


class LinkError(RuntimeError):
    """A Zenoh session could not be opened: a malformed endpoint, or one already in use."""


def _zenoh_reason(err: Exception) -> str:
    """Zenoh's message without the Rust source locations it appends."""
    text = str(err)
    quoted = re.search(r'msg: "(.*?)"', text)
    return re.sub(r" at /\S+\.rs:\d+\.?", "", quoted.group(1) if quoted else text)


def open_session(mode: str = "peer", listen: Sequence[str] = (), connect: Sequence[str] = (),
                 low_latency: bool = True, tls: dict[str, Any] | None = None,
                 access_control: dict[str, Any] | None = None) -> zenoh.Session:
    """Open a Zenoh session (see `session_config`); LinkError saying why it cannot be."""
    if tls is not None:
        _ignore_broken_pipes()
    try:
        return zenoh.open(session_config(mode, listen, connect, low_latency, tls, access_control))
    except zenoh.ZError as err:
        raise LinkError(f"cannot open a Zenoh {mode} session listening on {list(listen)}, connecting to "
                        f"{list(connect)}: {_zenoh_reason(err)}") from None


def _ignore_broken_pipes() -> None:
    """Zenoh's TLS link writes to a socket its peer may have closed, which raises SIGPIPE; the
    `stepmpc` command restores SIGPIPE's default action (`stepmpc ... | head` ends quietly), which
    would end this process there and then, its log unwritten. A TLS session's process ignores
    it, as Python does by default: the write fails and Zenoh closes the link."""
    import signal
    import threading

    if hasattr(signal, "SIGPIPE") and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGPIPE, signal.SIG_IGN)


def hardware_session(link, listen: Sequence[str] | None = None, connect: Sequence[str] = ()) -> zenoh.Session:
    """The hardware side's session from a [link] config. Peer mode: listens on `listen` (default
    [link] listen) and also connects to `connect`. Client mode (through a `stepmpc router`):
    connects to `connect` (default [link] connect)."""
    if link.mode == "client":
        return open_session("client", (), list(connect) or link.connect, link.low_latency)
    tls = tls_settings(link, "hardware")
    return open_session(link.mode, link.listen if listen is None else listen, connect, link.low_latency, tls,
                        None if tls is None else hardware_access_control(link.robot_id))


def _connecting_session(link, identity: str, connect: Sequence[str] | None) -> zenoh.Session:
    """A session that connects (to [link] connect, or `connect`) as `identity` (`tls_settings`)."""
    return open_session(link.mode, (), link.connect if connect is None else connect, link.low_latency,
                        tls_settings(link, identity))


def runtime_session(link, connect: Sequence[str] | None = None) -> zenoh.Session:
    """The runtime side's session from a [link] config: connects (override with `connect`)."""
    return _connecting_session(link, "runtime", connect)


def observer_session(link, connect: Sequence[str] | None = None) -> zenoh.Session:
    """A tool's session (progress display, viewer) from a [link] config: connects as the runtime
    does, with the observer's identity (it may subscribe, not command)."""
    return _connecting_session(link, "observer", connect)


def free_endpoint(link, host: str = "127.0.0.1") -> str:
    """A free endpoint (`free_tcp_endpoint`) in the link's protocol: tls/ with certificates."""
    endpoint = free_tcp_endpoint(host)
    return "tls/" + endpoint.removeprefix("tcp/") if link.certificates else endpoint


class Publisher:
    """Publishes messages of one kind on one key, encoded for one robot. `drop_when_congested`:
    a put that finds the link congested drops the message rather than waiting (telemetry for
    tools, which must never hold up the publisher)."""

    def __init__(self, session: zenoh.Session, key: str, robot_id: int, drop_when_congested: bool = False):
        from .messages import encode

        self._encode = encode
        self.robot_id = robot_id
        congestion = zenoh.CongestionControl.DROP if drop_when_congested else zenoh.CongestionControl.BLOCK
        self._publisher = session.declare_publisher(key, congestion_control=congestion, express=True)

    def put(self, msg) -> None:
        self._publisher.put(self._encode(msg, self.robot_id))

    def put_bytes(self, data: bytes) -> None:
        """Raw bytes (tests use this to send malformed packets)."""
        self._publisher.put(data)

    def undeclare(self) -> None:
        self._publisher.undeclare()


def subscribe(session: zenoh.Session, key: str, on_bytes: Callable[[bytes], None]) -> zenoh.Subscriber:
    """Call `on_bytes(payload)` (in Zenoh's thread) for every sample on `key`."""
    return session.declare_subscriber(key, lambda sample: on_bytes(sample.payload.to_bytes()))


def subscribe_queued(session: zenoh.Session, key: str, capacity: int) -> zenoh.Subscriber:
    """Keep the samples on `key` in Zenoh's own queue until `take` takes them: no Python runs when
    one arrives, so it is in the queue even while this process's threads hold the GIL (a Python
    callback waits for it). A full queue (`capacity` samples not taken) holds Zenoh's receiving
    thread until there is room."""
    return session.declare_subscriber(key, zenoh.handlers.FifoChannel(capacity))


def take(subscriber: zenoh.Subscriber) -> bytes | None:
    """The oldest sample `subscribe_queued` holds, as bytes; None when there is none."""
    sample = subscriber.try_recv()
    return None if sample is None else sample.payload.to_bytes()


LOCKSTEP_POLL_S = 0.002  # s a lockstep wait for the other process's message polls before it blocks


def next_item(inbox: queue.Queue, timeout: float, poll: float = 0.0):
    """The next item of `inbox`, waiting up to `timeout` s (queue.Empty if none came): for the
    first `poll` s by polling it, yielding the CPU between polls (the GIL too: Zenoh's thread
    puts the item), then blocked on it. In lockstep each process waits for the other's message
    for about one tick's compute of the other: blocked, its CPU goes idle, and waking an idle CPU
    and the thread on it costs more than the message's own trip (README, "The lockstep loop").
    Only for a process without realtime scheduling: at a realtime priority the polling would
    keep the CPU from its other threads."""
    deadline = time.perf_counter() + timeout
    poll_until = min(deadline, time.perf_counter() + poll)
    while time.perf_counter() < poll_until:
        try:
            return inbox.get_nowait()
        except queue.Empty:
            os.sched_yield()
    return inbox.get(timeout=max(0.0, deadline - time.perf_counter()))


IDLE_POLL_S = 0.0001  # s between tries of `poll_until` once its polling time is over (its CPU idles)


def poll_until(take_all: Callable[[], list], deadline: float, poll: float = 0.0) -> list:
    """The first non-empty list `take_all()` returns (what Zenoh's own queues hold: `take`),
    trying until `deadline` (time.perf_counter, s), then its empty answer: for the first `poll` s
    yielding the CPU between tries (the Zenoh threads that fill the queues may need it), then
    sleeping IDLE_POLL_S between them. Zenoh's queues cannot be waited on with a timeout; as in
    `next_item`, polling first keeps the CPU awake for a message due within a tick's compute."""
    poll_end = min(deadline, time.perf_counter() + poll)
    while True:
        items = take_all()
        now = time.perf_counter()
        if items or now >= deadline:
            return items
        if now < poll_end:
            os.sched_yield()
        else:
            time.sleep(min(IDLE_POLL_S, deadline - now))


def free_tcp_endpoint(host: str = "127.0.0.1") -> str:
    """A tcp endpoint on a port that is free now (tests: one per run, so parallel runs never collide)."""
    import socket

    with socket.socket() as sock:
        sock.bind((host, 0))
        return f"tcp/{host}:{sock.getsockname()[1]}"


class HardwareClient:
    """The runtime's end of the link, a `stepmpc.hardware.Hardware`: arm/disarm, send joint
    commands, wait for sensor packets, and the velocity command bound to each packet.
    `tools=True` also subscribes to the status, the oracle state and the ground truth (tools and
    tests only, never a controller: read them with `get`).

    The sensor packets and the velocity commands land in one queue in the order they arrived, and
    packet n gets the newest command with seq <= n taken from the queue before it. Zenoh keeps the
    order of one key's messages but not across keys: under load a command put just before packet
    n has been seen to arrive after it (one tick late). A run that must be a function of its
    packets (lockstep) takes its commands from a schedule on the packets' clock instead
    (`stepmpc runtime --scenario`; `stepmpc session` does).

    `poll`: how long, s, a wait for a packet polls before it blocks (`next_item`; 0: it blocks at
    once, as a realtime process must)."""

    def __init__(self, link, connect: Sequence[str] | None = None, tools: bool = False, poll: float = 0.0):
        import threading

        from .hardware import VelocityBinding
        from .messages import (ArmRequest, EmulatorStatus, GroundTruth, MessageError, OracleState, SensorPacket,
                               VelocityCommand, decode)

        self.robot_id = link.robot_id
        self.keys = keys(self.robot_id)
        self.session = runtime_session(link, connect)
        self._decode = decode
        self._MessageError = MessageError
        self._arm_seq = 0
        self._ArmRequest = ArmRequest
        self._inbox: queue.Queue = queue.Queue()  # (kind, bytes): sensor packets and velocity commands
        self._poll = poll
        self._velocity = VelocityBinding()
        self.latest: dict[str, object] = {}
        self._lock = threading.Lock()
        self.last_seq = -1
        self.skipped_packets = 0  # packets passed over for a newer one (see next_packet)
        self.rejected_messages = 0  # velocity commands that could not be decoded
        self.command = Publisher(self.session, self.keys.command, self.robot_id)
        self.arm_pub = Publisher(self.session, self.keys.arm, self.robot_id)
        self.estimate_plan_pub = Publisher(self.session, self.keys.estimate_plan, self.robot_id,
                                           drop_when_congested=True)
        self._subs = [subscribe(self.session, self.keys.sensor, lambda d: self._inbox.put((SensorPacket, d))),
                      subscribe(self.session, self.keys.velocity, lambda d: self._inbox.put((VelocityCommand, d)))]
        if tools:  # a controller acts on its sensor packets; decoding these would only cost it time
            for name, kind in (("status", EmulatorStatus), ("oracle", OracleState), ("ground_truth", GroundTruth)):
                self._subs.append(subscribe(self.session, getattr(self.keys, name),
                                            lambda d, name=name, kind=kind: self._keep(name, kind, d)))
        self._SensorPacket = SensorPacket

    def _keep(self, name: str, kind: type, data: bytes) -> None:
        msg = self._decode(kind, data, self.robot_id)
        with self._lock:
            self.latest[name] = msg

    def get(self, name: str):
        """The newest status / oracle / ground_truth message received (or None; `tools=True`)."""
        with self._lock:
            return self.latest.get(name)

    def _take(self, block: bool, timeout: float):
        """The next queued sensor packet's bytes, velocity commands before it offered to the
        binding; None when the queue is empty (queue.Empty when blocking ran out)."""
        while True:
            try:
                kind, data = next_item(self._inbox, timeout, self._poll) if block else self._inbox.get_nowait()
            except queue.Empty:
                if block:
                    raise
                return None
            if kind is self._SensorPacket:
                return data
            try:
                self._velocity.offer(self._decode(kind, data, self.robot_id))
            except self._MessageError:
                self.rejected_messages += 1

    def next_packet(self, timeout: float = 5.0):
        """The newest sensor packet newer than the last one returned; TimeoutError if none comes.

        Packets that queued up behind it (the caller fell behind the hardware) are skipped and
        counted in `skipped_packets`: a controller acts on the newest state, never on a backlog.
        A malformed packet raises MessageError (the next call goes on with the queue)."""
        deadline = time.perf_counter() + timeout
        while True:
            try:
                data = self._take(True, max(0.0, deadline - time.perf_counter()))
            except queue.Empty:
                raise TimeoutError(f"no sensor packet on {self.keys.sensor} within {timeout} s") from None
            while (newer := self._take(False, 0.0)) is not None:
                self.skipped_packets += 1
                data = newer
            packet = self._decode(self._SensorPacket, data, self.robot_id)
            if packet.seq > self.last_seq:
                self.last_seq = packet.seq
                self._velocity.bind(packet.seq)
                return packet

    def velocity_command(self):
        """The walking command in force for the last packet returned (None before any arrived)."""
        return self._velocity.in_force

    def arm(self, action: int = 1) -> None:
        """Arm (or re-arm after a watchdog trip); action 0 disarms."""
        self._arm_seq += 1
        self.arm_pub.put(self._ArmRequest(seq=self._arm_seq, action=action))

    def send(self, command) -> None:
        self.command.put(command)

    def publish_estimate_plan(self, msg) -> None:
        """Put the runtime's EstimateAndPlan for tools (dropped, not waited for, when congested)."""
        self.estimate_plan_pub.put(msg)

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()
        self.command.undeclare()
        self.arm_pub.undeclare()
        self.estimate_plan_pub.undeclare()
        self.session.close()
