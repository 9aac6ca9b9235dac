"""`stepmpc bench link`: what the link and the emulator cost (a benchmark, not a test).

- rtt_us: round trip of a sensor-packet-sized payload over Zenoh between this process and an
  echo process (loopback peer sessions, as `stepmpc sim` uses);
- socket_rtt_us: the same payload over a plain loopback TCP socket (TCP_NODELAY) to an echo
  process: the floor for any transport on this machine; rtt_vs_socket = the ratio of medians;
- physics_steps_per_s: physics steps per wall second of the in-process Emulator with the robot
  standing under a joint PD (drivers' torque every step, sensor packet every tick);
- lockstep_rtf: simulated seconds per wall second of `stepmpc sim` in lockstep, driven over
  Zenoh by a trivial controller (joint PD to the nominal stance) in this process.

`python -m stepmpc.sim.bench zenoh|socket ENDPOINT` is the echo process.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time

import numpy as np

from stepmpc.link import free_tcp_endpoint, open_session, subscribe
from stepmpc.messages import JointCommand, SensorPacket, wire_size
from stepmpc.stats import median_p99

PING, PONG, STOP = "stepmpc/bench/ping", "stepmpc/bench/pong", "stepmpc/bench/stop"
READY = "ready"


def _echo_zenoh(endpoint: str, low_latency: bool) -> None:
    session = open_session("peer", [endpoint], (), low_latency)
    publisher = session.declare_publisher(PONG, express=True)
    done = threading.Event()
    echo = session.declare_subscriber(PING, lambda sample: publisher.put(sample.payload))
    stop = session.declare_subscriber(STOP, lambda sample: done.set())
    print(READY, flush=True)
    done.wait(120.0)
    for entity in (echo, stop, publisher):
        entity.undeclare()
    session.close()


def _echo_socket(endpoint: str) -> None:
    host, port = endpoint.split("/", 1)[1].rsplit(":", 1)
    with socket.create_server((host, int(port))) as server:
        print(READY, flush=True)
        conn, _ = server.accept()
        with conn:
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            while data := conn.recv(65536):
                conn.sendall(data)


def _start_echo(kind: str, *args: str) -> subprocess.Popen:
    process = subprocess.Popen([sys.executable, "-m", "stepmpc.sim.bench", kind, *args], stdout=subprocess.PIPE,
                               text=True)
    if process.stdout.readline().strip() != READY:
        raise RuntimeError(f"the {kind} echo process did not start")
    return process


def round_trips(payload: bytes, samples: int, low_latency: bool) -> tuple[list[float], list[float]]:
    """Round-trip times (s) of `payload` to echo processes over Zenoh and over a plain loopback
    TCP socket, measured alternately so that both see the same machine load."""
    zenoh_endpoint, socket_endpoint = free_tcp_endpoint(), free_tcp_endpoint()
    echoes = [_start_echo("zenoh", zenoh_endpoint, str(int(low_latency))), _start_echo("socket", socket_endpoint)]
    session = open_session("peer", (), [zenoh_endpoint], low_latency)
    arrived = threading.Event()
    sub = subscribe(session, PONG, lambda data: arrived.set())
    publisher = session.declare_publisher(PING, express=True)
    host, port = socket_endpoint.split("/", 1)[1].rsplit(":", 1)
    conn = socket.create_connection((host, int(port)))
    conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)

    def over_zenoh() -> float:
        arrived.clear()
        start = time.perf_counter()
        publisher.put(payload)
        if not arrived.wait(2.0):
            raise RuntimeError("an echo over Zenoh was lost")
        return time.perf_counter() - start

    def over_socket() -> float:
        start = time.perf_counter()
        conn.sendall(payload)
        received = 0
        while received < len(payload):
            received += len(conn.recv(65536))
        return time.perf_counter() - start

    try:
        deadline = time.perf_counter() + 10.0
        while not arrived.is_set():  # until the Zenoh route is up both ways
            publisher.put(payload)
            arrived.wait(0.05)
            if time.perf_counter() > deadline:
                raise RuntimeError("no echo over Zenoh")
        warmup = samples // 10
        times = [(over_zenoh(), over_socket()) for _ in range(samples + warmup)][warmup:]
    finally:
        conn.close()
        session.put(STOP, b"")
        sub.undeclare()
        publisher.undeclare()
        session.close()
        for echo in echoes:
            echo.wait(10.0)
    return [t[0] for t in times], [t[1] for t in times]


def physics_steps_per_s(config, ticks: int = 2000) -> float:
    """Physics steps per wall second of the in-process Emulator with the robot standing under a
    joint PD (each step with the drivers' torque; each tick with the sensor packet)."""
    from .emulator import Emulator

    with Emulator(config, "stand", seed=0) as em:
        packet = em.reset()
        em.arm()
        start = time.perf_counter()
        for _ in range(ticks):
            packet = em.tick(_stand(config, packet.seq))
        elapsed = time.perf_counter() - start
        if em.fallen:
            raise RuntimeError("the robot fell during the physics benchmark")
    return ticks * em.substeps / elapsed


def _stand(config, seq: int, n: int = 18) -> JointCommand:
    return JointCommand(seq=seq, q_des=config.robot.nominal_joint_vector(), kp=np.full(n, 600.0),
                        kd=np.full(n, 10.0))


def lockstep_rtf(config, config_dir: str | None, seconds: float) -> float:
    """Simulated s per wall s of `stepmpc sim` in lockstep, driven over Zenoh by a PD stander."""
    from stepmpc.link import HardwareClient

    endpoint = free_tcp_endpoint()
    cmd = [sys.executable, "-m", "stepmpc.app.cli"] + (["--config", config_dir] if config_dir else []) + [
        "sim", "--scenario", "stand", "--duration", str(seconds), "--listen", endpoint, "--log", os.devnull]
    process = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    client = HardwareClient(config.hardware.link, connect=[endpoint])
    try:
        packet = client.next_packet(timeout=60.0)
        client.arm()
        n_ticks = int(round(seconds * config.hardware.tick_rate))
        start = time.perf_counter()
        while packet.seq < n_ticks:
            client.send(_stand(config, packet.seq))
            packet = client.next_packet()
        elapsed = time.perf_counter() - start
    finally:
        client.close()
        process.wait(30.0)
    return seconds / elapsed


def run(config, samples: int, seconds: float, config_dir: str | None = None) -> dict:
    payload = bytes(wire_size(SensorPacket))
    zenoh_times, socket_times = round_trips(payload, samples, config.hardware.link.low_latency)
    zenoh, tcp = median_p99(zenoh_times, 1e6), median_p99(socket_times, 1e6)
    return {"payload_bytes": len(payload), "samples": samples, "rtt_us": zenoh, "socket_rtt_us": tcp,
            "rtt_vs_socket": zenoh["median"] / tcp["median"], "physics_steps_per_s": physics_steps_per_s(config),
            "zenoh_low_latency": config.hardware.link.low_latency, "physics_rate_hz": config.hardware.physics_rate, "tick_rate_hz": config.hardware.tick_rate,
            "lockstep_rtf": lockstep_rtf(config, config_dir, seconds),
            "goals": {"rtt_vs_socket": "<= 2", "lockstep_rtf": ">= 2"}}


if __name__ == "__main__":
    if sys.argv[1] == "zenoh":
        _echo_zenoh(sys.argv[2], sys.argv[3] == "1")
    else:
        _echo_socket(sys.argv[2])
