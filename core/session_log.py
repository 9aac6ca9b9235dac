"""The session log: everything that crossed the link, the ground truth, events and faults.

Format: a NumPy `.npz` archive (read with `numpy.load`, or `read_log` below), written
deterministically (fixed zip timestamps, fixed member order), so two lockstep runs with the same
seed give byte-identical files. Members:

    meta                 JSON text: scenario, seed, timing mode (lockstep: also its loop, "overlapped"
                         or "serial", stepmpc.sim.node), state source ("sensors" or
                         "oracle"), schema version, tick and physics rates, the outcome
    sensor/FIELD         one row per published SensorPacket (fields of stepmpc.messages.SensorPacket)
    command/FIELD        one row per accepted JointCommand, plus command/arrival_tick
    truth/FIELD          one row per tick: stepmpc.messages.GroundTruth
    oracle/FIELD         one row per tick in oracle mode: stepmpc.messages.OracleState
    status/FIELD         one row per tick: stepmpc.messages.EmulatorStatus
    velocity/FIELD       one row per tick: the VelocityCommand in force
    truth/published, status/published, velocity/published
                         whether that tick's message went out on the link (telemetry rate, changes)
    arm/FIELD            one row per ArmRequest received, plus arm/arrival_tick
    event/tick, event/time, event/text     arming, watchdog trips, pushes, the fall, the end
    fault/tick, fault/reason, fault/detail every refusal: frames (reason: see messages.MessageError),
                         commands (future, stale, repeated, invalid: stepmpc.sim.emulator), arm requests (arm_action)

Units are those of the message fields (SI). Rows of one stream are in time order.

Logs are written through `write_atomically` (this log, and the runtime's, stepmpc.runtime.node):
a log file is complete or absent, never cut short, even when its writer is killed mid-write.
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
import zipfile
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO, Iterator

import numpy as np

_EPOCH = (1980, 1, 1, 0, 0, 0)
PARTIAL_SUFFIX = ".partial"


def partial_path(path: str | Path) -> Path:
    """Where `write_atomically` writes the log `path` until it is complete: beside it, in the
    same directory (so that the rename cannot cross file systems)."""
    path = Path(path)
    return path.with_name(path.name + PARTIAL_SUFFIX)


@contextmanager
def write_atomically(path: str | Path) -> Iterator[BinaryIO]:
    """A binary file for the log `path`: it is `partial_path(path)`, renamed onto `path`
    (os.replace, atomic) once written and closed. So `path` holds a complete log or none: a
    writer killed mid-write leaves only the partial file (the session reports it:
    stepmpc.app.session, `lost_logs`); an exception removes it. Atomic against the writer's
    death, not the machine's (no fsync: a session's logs are not worth a disk flush each)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = partial_path(path)
    try:
        with open(partial, "wb") as stream:
            yield stream
        os.replace(partial, path)
    except BaseException:
        partial.unlink(missing_ok=True)
        raise


class SessionRecorder:
    """Collects a session's streams in memory and writes them as one .npz."""

    def __init__(self, meta: dict[str, Any]):
        self.meta = dict(meta)
        self.streams: dict[str, list] = {}
        self.extra: dict[str, list] = {}
        self.events: list[tuple[int, float, str]] = []
        self.faults: list[tuple[int, str, str]] = []

    def record(self, stream: str, msg: Any, **extra: Any) -> None:
        """Append a message (a dataclass) to `stream`, with optional extra scalar columns."""
        self.streams.setdefault(stream, []).append(msg)
        for key, value in extra.items():
            self.extra.setdefault(f"{stream}/{key}", []).append(value)

    def event(self, tick: int, time: float, text: str) -> None:
        self.events.append((tick, time, text))

    def fault(self, tick: int, reason: str, detail: str) -> None:
        self.faults.append((tick, reason, detail))

    def arrays(self) -> dict[str, np.ndarray]:
        out = {"meta": np.array(json.dumps(self.meta, sort_keys=True))}
        for stream, rows in self.streams.items():
            for f in dataclasses.fields(rows[0]):
                out[f"{stream}/{f.name}"] = np.array([np.asarray(getattr(r, f.name)) for r in rows])
        for key, values in self.extra.items():
            out[key] = np.array(values)
        out["event/tick"] = np.array([e[0] for e in self.events], dtype=np.int64)
        out["event/time"] = np.array([e[1] for e in self.events], dtype=float)
        out["event/text"] = np.array([e[2] for e in self.events], dtype=str)
        out["fault/tick"] = np.array([f[0] for f in self.faults], dtype=np.int64)
        out["fault/reason"] = np.array([f[1] for f in self.faults], dtype=str)
        out["fault/detail"] = np.array([f[2] for f in self.faults], dtype=str)
        return out

    def write(self, path: str | Path) -> Path:
        """Write the log (deterministic bytes; `write_atomically`); returns the path."""
        path = Path(path)
        with (write_atomically(path) as stream,
              zipfile.ZipFile(stream, "w", compression=zipfile.ZIP_DEFLATED) as archive):
            for name, array in self.arrays().items():
                buffer = io.BytesIO()
                np.lib.format.write_array(buffer, np.array(array, order="C"), allow_pickle=False)
                archive.writestr(zipfile.ZipInfo(f"{name}.npy", date_time=_EPOCH), buffer.getvalue(),
                                 compress_type=zipfile.ZIP_DEFLATED)
        return path


@dataclass
class SessionLog:
    """A session log read back: `meta` (dict) and `streams[name][field]` arrays."""

    meta: dict[str, Any]
    streams: dict[str, dict[str, np.ndarray]]

    def __getitem__(self, stream: str) -> dict[str, np.ndarray]:
        return self.streams[stream]


def read_log(path: str | Path) -> SessionLog:
    """Read a session log written by SessionRecorder."""
    with np.load(Path(path), allow_pickle=False) as data:
        streams: dict[str, dict[str, np.ndarray]] = {}
        meta: dict[str, Any] = {}
        for name in data.files:
            if name == "meta":
                meta = json.loads(str(data[name]))
                continue
            stream, field = name.split("/", 1)
            streams.setdefault(stream, {})[field] = data[name]
    return SessionLog(meta, streams)
