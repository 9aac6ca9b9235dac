"""Faults the emulator injects (`[hardware.faults]`; README, Faults), all off by default.

Two kinds. The link's, where the hardware meets the wire: sensor packets going out and joint
commands coming in are lost (independently, and in bursts), duplicated or reordered
(`PacketStream`); the emulator's node and the in-process hardware pass every packet and command
through `LinkFaults`. The robot's, inside the emulator: a command's latency jitters by up to
`latency_jitter_ticks` either way, the IMU gets a constant bias and scaled noise, encoders a
constant offset per joint, the drives' torque limits a derating (`Emulator` applies them).

Every kind draws from its own generator, seeded from the run's seed and the kind's index, and
only when that fault is on: with the faults off nothing is drawn and a run is exactly as without
them; with them on a lockstep run is deterministic (the node sees one command per packet, in
order). A fault that is off draws nothing, so turning one on leaves the others' draws unchanged.
"""

from __future__ import annotations

from typing import Generic, TypeVar

import numpy as np

from stepmpc.config.hardware import Faults, PacketFaults

T = TypeVar("T")

# The generators' indices under the run's seed: fixed, so a kind's draws never depend on another's.
SENSOR_STREAM, COMMAND_STREAM, LATENCY_STREAM = 1, 2, 3


def fault_rng(seed: int, stream: int) -> np.random.Generator:
    """The generator of fault kind `stream` for a run seeded `seed` (apart from the noise's)."""
    return np.random.default_rng([seed, 0x6661756C74, stream])  # "fault"


class PacketStream(Generic[T]):
    """One direction of the link under `PacketFaults`: `through(item)` is what arrives, in order,
    when `item` is sent. `counts`: packets lost, duplicated and reordered so far."""

    def __init__(self, faults: PacketFaults, rng: np.random.Generator):
        self.faults = faults
        self.rng = rng
        self.burst_left = 0  # packets the current burst still loses
        self.held: T | None = None  # a reordered packet, waiting for the next one
        self.counts = {"lost": 0, "duplicated": 0, "reordered": 0}

    def _draw(self, probability: float) -> bool:
        return probability > 0.0 and self.rng.random() < probability

    def _lost(self) -> bool:
        f = self.faults
        if self.burst_left > 0:
            self.burst_left -= 1
            return True
        if f.burst_length > 0 and self._draw(f.burst_rate):
            self.burst_left = f.burst_length - 1
            return True
        return self._draw(f.loss)

    def through(self, item: T) -> list[T]:
        """What arrives when `item` is sent: [] (lost), [item], [item, item] (duplicated), or
        with a packet held back before (reordered) that one after it; `item` itself may be held
        back, to arrive after the next packet that is not lost (or alone, with that one lost)."""
        if not self.faults.active:
            return [item]
        held, self.held = self.held, None
        late = [] if held is None else [held]
        if self._lost():
            self.counts["lost"] += 1
            return late
        if held is None and self._draw(self.faults.reorder):
            self.held = item
            self.counts["reordered"] += 1
            return []
        out = [item]
        if self._draw(self.faults.duplicate):
            out.append(item)
            self.counts["duplicated"] += 1
        return out + late


class LinkFaults:
    """The link's faults of one run: `sensor` (packets out) and `command` (commands in)."""

    def __init__(self, faults: Faults, seed: int):
        self.sensor: PacketStream = PacketStream(faults.sensor, fault_rng(seed, SENSOR_STREAM))
        self.command: PacketStream = PacketStream(faults.command, fault_rng(seed, COMMAND_STREAM))

    def commands(self, sent: list) -> list:
        """The joint commands that reach the drivers, in order, of those `sent` (arrival order)."""
        return [arrived for command in sent for arrived in self.command.through(command)]

    def counts(self) -> dict[str, int]:
        """Per direction and kind, e.g. `sensor_lost`, `command_reordered`."""
        return {f"{name}_{kind}": n for name, stream in (("sensor", self.sensor), ("command", self.command))
                for kind, n in stream.counts.items()}


class LatencyJitter:
    """A command's latency, ticks: `latency_ticks + U{-J..J}`, at least 0 (`latency_jitter_ticks` J)."""

    def __init__(self, latency_ticks: int, jitter_ticks: int, seed: int):
        self.latency_ticks = latency_ticks
        self.jitter_ticks = jitter_ticks
        self.rng = fault_rng(seed, LATENCY_STREAM)

    def draw(self) -> int:
        if self.jitter_ticks == 0:
            return self.latency_ticks
        offset = int(self.rng.integers(-self.jitter_ticks, self.jitter_ticks + 1))
        return max(0, self.latency_ticks + offset)
