"""Helpers of the emulator tests: the emulator as a second process (`stepmpc sim`) on a free
loopback port, and a joint-space PD stander as the controller. (Private, edited copies of the
configuration: the `config_copy` fixture of tests/conftest.py.)"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from stepmpc.config import load_config
from stepmpc.link import HardwareClient, free_tcp_endpoint
from stepmpc.messages import JointCommand

STAND_KP = 1000.0  # N m / rad, every joint (600 let a 1 kg heavier torso sag into a fall)
STAND_KD = 10.0  # N m s / rad


def stand_command(config, packet) -> JointCommand:
    """Joint-space PD to the nominal stance, answering `packet`."""
    n = len(packet.joint_position)
    return JointCommand(seq=packet.seq, q_des=config.robot.nominal_joint_vector(), kp=np.full(n, STAND_KP),
                        kd=np.full(n, STAND_KD))


def corrupted_frame(rng: np.random.Generator, good: bytes) -> bytes:
    """`good` as a link might corrupt it: random bytes instead, 1 to 8 bit flips, or cut short
    (and then maybe extended). Its checksum never matches (but by a 2**-32 chance)."""
    way = rng.integers(3)
    if way == 0:
        return rng.bytes(int(rng.integers(0, 2 * len(good))))
    if way == 1:
        flipped = bytearray(good)
        for bit in rng.choice(8 * len(good), size=int(rng.integers(1, 9)), replace=False):
            flipped[bit // 8] ^= 1 << (bit % 8)
        return bytes(flipped)
    return good[:int(rng.integers(0, len(good)))] + rng.bytes(int(rng.integers(0, 9)))


class SimProcess:
    """`stepmpc sim` in a subprocess and a HardwareClient connected to it (or to `via`, a router)."""

    def __init__(self, config_dir: Path, scenario: str, *args: str, tools: bool = True, via: str | None = None,
                 **popen_options):
        self.endpoint = free_tcp_endpoint()
        self.config = load_config(config_dir)
        cmd = [sys.executable, "-m", "stepmpc.app.cli", "--config", str(config_dir), "sim", "--scenario", scenario,
               "--listen", self.endpoint, *args]
        # cwd: a default session log lands in the test's directory, not the repository.
        self.process = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                        cwd=config_dir.parent, **popen_options)
        self.client = HardwareClient(self.config.hardware.link, connect=[via or self.endpoint], tools=tools)

    def stand_until(self, packet, seq: int):
        """Answer every sensor packet from `packet` on with the PD stander until packet `seq`
        has come; returns that packet."""
        while packet.seq < seq:
            self.client.send(stand_command(self.config, packet))
            packet = self.client.next_packet()
        return packet

    def finish(self, timeout: float = 60.0, returncode: int = 0) -> dict:
        """Wait for the emulator to end (with exit code `returncode`); its outcome (the last
        stdout line, JSON)."""
        out, err = self.process.communicate(timeout=timeout)
        assert self.process.returncode == returncode, err
        return json.loads(out.strip().splitlines()[-1])

    def close(self) -> None:
        self.client.close()
        if self.process.poll() is None:
            self.process.kill()
            self.process.communicate()


@pytest.fixture
def sim_process():
    started = []

    def start(config_dir, scenario, *args, **kwargs):
        sim = SimProcess(config_dir, scenario, *args, **kwargs)
        started.append(sim)
        return sim

    yield start
    for sim in started:
        sim.close()
