"""The session log as MCAP (`session.mcap`): one file per session, written from the emulator's
log and the runtime's once both processes have ended, read back by the summary, the plots and the
experiments (`read_session`). Written with the `mcap` library; the viewer channels are encoded
with `foxglove-sdk`'s schemas (protobuf). Deterministic: messages are written in (log time,
channel, arrival) order with fixed chunking and no wall-clock stamps, so two lockstep runs give
the same bytes except on /runtime/timing (wall-clock compute times; see README).

Log time of a message: the hardware time (ns) of the tick it belongs to (a command: the tick it
arrived at; publish time: the tick of the packet it answers). Channels:

    /link/<key>          every message of the Zenoh link, the wire bytes as sent
                         (`stepmpc.messages`; message encoding "stepmpc-wire", schema: the wire
                         layout as JSON): hw/sensor, hw/oracle (oracle mode), cmd/velocity,
                         hw/status, tools/ground_truth (as published: at the telemetry rate and
                         on change), hw/command (accepted, as they arrived), hw/arm. A packet
                         re-published unchanged while the emulator waits is written once.
    /emulator/truth, /emulator/status, /emulator/velocity
                         the same wire messages at every tick (what the emulator logs)
    /emulator/events, /emulator/faults   JSON: {tick, time, text} / {tick, reason, detail}
    /runtime/estimate    JSON per answered packet: the runtime log's estimate row and q (25)
    /runtime/plan        JSON per adopted LMPC plan: time, com (N + 1, 3), step1, step2
    /runtime/steps       JSON per stance change: side, taken (the new stance sole), planned
                         (the step target it was swung to)
    /runtime/terrain     JSON per terrain plane estimate (`stepmpc.runtime.node.terrain_arrays`)
    /runtime/timing      JSON: tick_us, tsc_us per tick, lmpc_solve_us per solve (wall clock)
    /truth/tf, /estimate/tf     foxglove.FrameTransforms: world -> truth/<link>, estimate/<link>
    /scene/robot, /scene/terrain   foxglove.SceneUpdate, once: the URDF's primitives (locked to
                         those frames) and the terrain mesh
    /scene/feet, /scene/footsteps, /scene/capture_point, /scene/com_path, /scene/push
                         foxglove.SceneUpdate per frame

The viewer channels (/truth, /estimate, /scene) are written at the telemetry rate. Metadata
records "emulator" and "runtime" hold the two logs' meta (JSON).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

SESSION_LOG = "session.mcap"
WIRE_ENCODING = "stepmpc-wire"
LIBRARY = "stepmpc"  # the MCAP header's library string: fixed, so the bytes do not follow library versions
CHUNK_SIZE = 1 << 20  # bytes

_JSON_SCHEMA = json.dumps({"type": "object"}).encode()


def _ns(seconds: float) -> int:
    return int(round(float(seconds) * 1e9))


def _json(value: Any) -> bytes:
    return json.dumps(value, separators=(",", ":"), sort_keys=True, allow_nan=True).encode()


def _plain(value: Any) -> Any:
    """numpy values as JSON values (floats keep their repr: exact and deterministic)."""
    array = np.asarray(value)
    if array.dtype == bool:
        return array.tolist()
    if array.dtype.kind in "iu":
        return array.astype(int).tolist()
    if array.dtype.kind == "f":
        return array.astype(float).tolist()
    return str(value)


def wire_schema(cls: type) -> bytes:
    """The wire layout of a message class as JSON: the header (a struct format and its fields) and
    the payload's fields in order (numpy dtype, shape), so that another program can decode it."""
    from stepmpc import messages

    dtype = messages.payload_dtype(cls)
    return _json({"kind": messages.KINDS[cls], "header": {"struct": messages.HEADER.format,
                  "fields": ["magic", "schema_version", "kind", "robot_id", "reserved", "payload_size",
                             "seq", "hw_time"]},
                  "payload": [{"name": name, "dtype": dtype[name].base.str, "shape": list(dtype[name].shape)}
                              for name in dtype.names],
                  "doc": "stepmpc.messages: little-endian, header then payload, packed without padding"})


class _Channels:
    """Collects messages on channels, then writes them sorted, deterministically."""

    def __init__(self):
        self.schemas: list[tuple[str, str, bytes]] = []
        self.channels: list[tuple[str, str, int]] = []
        self.messages: list[tuple[int, int, int, int, bytes]] = []  # log time, channel, index, publish time, data
        self._ids: dict[str, int] = {}

    def channel(self, topic: str, schema_name: str, schema_encoding: str, schema_data: bytes,
                message_encoding: str) -> int:
        if topic not in self._ids:
            self.schemas.append((schema_name, schema_encoding, schema_data))
            self.channels.append((topic, message_encoding, len(self.schemas)))
            self._ids[topic] = len(self.channels)
        return self._ids[topic]

    def add(self, channel: int, log_time: int, data: bytes, publish_time: int | None = None) -> None:
        self.messages.append((log_time, channel, len(self.messages),
                              log_time if publish_time is None else publish_time, data))

    def write(self, path: Path, metadata: dict[str, dict[str, str]]) -> None:
        from mcap.writer import CompressionType, Writer

        with open(path, "wb") as stream:
            writer = Writer(stream, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
            writer.start(profile="", library=LIBRARY)
            for name, encoding, data in self.schemas:
                writer.register_schema(name=name, encoding=encoding, data=data)
            for topic, encoding, schema in self.channels:
                writer.register_channel(topic=topic, message_encoding=encoding, schema_id=schema)
            sequence: dict[int, int] = {}
            for log_time, channel, _, publish_time, data in sorted(self.messages, key=lambda m: m[:3]):
                sequence[channel] = sequence.get(channel, -1) + 1
                writer.add_message(channel_id=channel, log_time=log_time, data=data, publish_time=publish_time,
                                   sequence=sequence[channel])
            for name, values in metadata.items():
                writer.add_metadata(name, values)
            writer.finish()


def _rows(stream: dict[str, np.ndarray], cls: type):
    """The messages of class `cls` in a log stream's columns."""
    names = [f.name for f in dataclasses.fields(cls)]
    n = len(stream[names[0]])
    for i in range(n):
        yield cls(**{name: stream[name][i] for name in names})


def write_session_mcap(path: Path, emulator_log, runtime_log: dict[str, np.ndarray] | None, config) -> Path:
    """Write `session.mcap` from the emulator's log (`stepmpc.session_log.SessionLog`) and the
    runtime's (the arrays of `RuntimeNode.log_arrays` and its meta; None: none)."""
    from stepmpc.link import keys
    from stepmpc.messages import (ArmRequest, EmulatorStatus, GroundTruth, JointCommand, OracleState, SensorPacket,
                                  VelocityCommand, encode)

    meta = emulator_log.meta
    robot_id, tick_rate = int(meta["robot_id"]), float(meta["tick_rate"])
    out = _Channels()
    key = keys(robot_id)

    def wire_channel(topic: str, cls: type) -> int:
        return out.channel(topic, f"stepmpc.messages.{cls.__name__}", WIRE_ENCODING,
                           wire_schema(cls), WIRE_ENCODING)

    def json_channel(topic: str, name: str) -> int:
        return out.channel(topic, name, "jsonschema", _JSON_SCHEMA, "json")

    streams = emulator_log.streams
    tick_ns = lambda tick: _ns(int(tick) / tick_rate)  # noqa: E731 (a one-line conversion)
    link = [("sensor", key.sensor, SensorPacket), ("oracle", key.oracle, OracleState),
            ("velocity", key.velocity, VelocityCommand), ("status", key.status, EmulatorStatus),
            ("truth", key.ground_truth, GroundTruth)]
    for stream, wire_key, cls in link:
        if stream not in streams:
            continue
        published = streams[stream].get("published")
        link_id = wire_channel(f"/link/{wire_key.split('/', 2)[2]}", cls)
        every_tick = wire_channel(f"/emulator/{stream}", cls) if published is not None else None
        # A velocity command has no time of its own: it is logged, as sent, with each tick's packet.
        times = streams[stream]["hw_time"] if "hw_time" in streams[stream] else streams["sensor"]["hw_time"]
        for i, msg in enumerate(_rows(streams[stream], cls)):
            data, stamp = encode(msg, robot_id), _ns(times[i])
            if published is None or published[i]:
                out.add(link_id, stamp, data)
            if every_tick is not None:
                out.add(every_tick, stamp, data)
    if "command" in streams:
        channel = wire_channel(f"/link/{key.command.split('/', 2)[2]}", JointCommand)
        for msg, tick in zip(_rows(streams["command"], JointCommand), streams["command"]["arrival_tick"]):
            out.add(channel, tick_ns(tick), encode(msg, robot_id), publish_time=tick_ns(msg.seq))
    if "arm" in streams:
        channel = wire_channel(f"/link/{key.arm.split('/', 2)[2]}", ArmRequest)
        for msg, tick in zip(_rows(streams["arm"], ArmRequest), streams["arm"]["arrival_tick"]):
            out.add(channel, tick_ns(tick), encode(msg, robot_id))
    events = json_channel("/emulator/events", "stepmpc.Event")
    for tick, time, text in zip(streams["event"]["tick"], streams["event"]["time"], streams["event"]["text"]):
        out.add(events, _ns(time), _json({"tick": int(tick), "time": float(time), "text": str(text)}))
    faults = json_channel("/emulator/faults", "stepmpc.Fault")
    for tick, reason, detail in zip(streams["fault"]["tick"], streams["fault"]["reason"], streams["fault"]["detail"]):
        out.add(faults, tick_ns(tick), _json({"tick": int(tick), "reason": str(reason), "detail": str(detail)}))
    metadata = {"emulator": {"meta": json.dumps(meta, sort_keys=True)}}
    if runtime_log is not None:
        _runtime_channels(out, runtime_log, json_channel)
        metadata["runtime"] = {"meta": str(runtime_log["meta"])}
    _scene_channels(out, emulator_log, runtime_log, config)
    path = Path(path)
    out.write(path, metadata)
    return path


def _by_prefix(log: dict[str, np.ndarray], prefix: str) -> dict[str, np.ndarray]:
    return {name[len(prefix):]: np.asarray(value) for name, value in log.items() if name.startswith(prefix)}


def _runtime_channels(out: _Channels, runtime_log: dict[str, np.ndarray], json_channel) -> None:
    estimate = _by_prefix(runtime_log, "estimate/")
    times = estimate.get("hw_time", np.zeros(0))
    channel = json_channel("/runtime/estimate", "stepmpc.runtime.Estimate")
    for i, t in enumerate(times):
        out.add(channel, _ns(t), _json({name: _plain(values[i]) for name, values in estimate.items()}))
    plan = _by_prefix(runtime_log, "plan/")
    channel = json_channel("/runtime/plan", "stepmpc.runtime.LmpcPlan")
    for i, t in enumerate(plan.get("time", [])):
        out.add(channel, _ns(t), _json({name: _plain(values[i]) for name, values in plan.items()}))
    channel = json_channel("/runtime/steps", "stepmpc.runtime.Footstep")
    for step in runtime_steps(estimate):
        out.add(channel, _ns(step["time"]), _json(step))
    terrain = _by_prefix(runtime_log, "terrain/")
    channel = json_channel("/runtime/terrain", "stepmpc.runtime.TerrainEstimate")
    for i, t in enumerate(terrain.get("time", [])):
        out.add(channel, _ns(t), _json({name: _plain(values[i]) for name, values in terrain.items()}))
    timing = _by_prefix(runtime_log, "timing/")
    channel = json_channel("/runtime/timing", "stepmpc.runtime.Timing")
    last = float(times[-1]) if len(times) else 0.0
    per_tick = [name for name in ("tick_us", "tsc_us") if name in timing]
    for i in range(max((len(timing[name]) for name in per_tick), default=0)):
        # tick_us and tsc_us are per answered packet, the estimate's rows being those past the first
        t = float(times[min(i, len(times) - 1)]) if len(times) else last
        out.add(channel, _ns(t), _json({name: float(timing[name][i]) for name in per_tick if i < len(timing[name])}))
    for t, us in zip(timing.get("lmpc_solve_at", []), timing.get("lmpc_solve_us", [])):
        out.add(channel, _ns(t), _json({"lmpc_solve_us": float(us), "lmpc_solve_at": float(t)}))


def runtime_steps(estimate: dict[str, np.ndarray]) -> list[dict]:
    """The footsteps as the runtime saw them: at each change of the stance foot, the new stance's
    sole point (taken, m, world) and the step target it had been swung to (planned)."""
    steps = []
    if "stance_side" not in estimate:
        return steps
    side = np.asarray(estimate["stance_side"])
    for i in np.flatnonzero((side[1:] != side[:-1]) & (side[1:] >= 0)) + 1:
        stance = int(side[i])
        steps.append({"time": float(estimate["hw_time"][i]), "side": ("left", "right")[stance],
                      "taken": _plain(estimate["sole"][i][stance]),
                      "planned": _plain(estimate["step_target"][i - 1])})
    return steps


# ---------------------------------------------------------------------------- viewer channels
def _scene_channels(out: _Channels, emulator_log, runtime_log, config) -> None:
    from . import foxglove_scene as fox
    from .scene import SessionScene

    scene = SessionScene(emulator_log.meta, config, runtime_log is not None and "estimate/q" in runtime_log)
    channels = {topic: out.channel(topic, *fox.schema(kind), "protobuf") for topic, kind in fox.TOPICS.items()}
    for i, frame in enumerate(scene.frames(emulator_log, runtime_log)):
        stamp = _ns(frame.time)
        if i == 0:
            out.add(channels["/scene/robot"], stamp, fox.robot(scene.shapes, stamp, scene.with_estimate))
            out.add(channels["/scene/terrain"], stamp, fox.terrain(*scene.terrain_mesh, stamp))
        for topic, data in fox.frame_messages(frame, stamp, config.robot.foot).items():
            out.add(channels[topic], stamp, data)


# ---------------------------------------------------------------------------- reading back
def decode_wire_rows(cls: type, data: list[bytes]) -> dict[str, np.ndarray]:
    """Many wire messages of class `cls` at once, as columns (one per field of `cls`, a row per
    message): what `stepmpc.messages.decode` gives one by one, with its checks (magic, version,
    checksum, kind, size, finite values), in one pass."""
    import zlib

    from stepmpc import messages

    header = [("magic", "S4"), ("version", "<u2"), ("kind", "<u2"), ("robot_id", "<u2"), ("reserved", "<u2"),
              ("size", "<u4"), ("seq", "<i8"), ("hw_time", "<f8")]
    payload = messages.payload_dtype(cls)
    dtype = np.dtype(header + [(name, payload[name]) for name in payload.names] + [("checksum", "<u4")])
    if any(len(d) != dtype.itemsize for d in data):
        raise messages.MessageError("size", f"a {cls.__name__} in the log is not {dtype.itemsize} bytes")
    table = np.frombuffer(b"".join(data), dtype)
    if any(zlib.crc32(d[:-messages.CHECKSUM.size]) != checksum for d, checksum in zip(data, table["checksum"])):
        raise messages.MessageError("checksum", f"a {cls.__name__} in the log does not match its CRC-32")
    if (np.any(table["magic"] != messages.MAGIC) or np.any(table["version"] != messages.SCHEMA_VERSION)
            or np.any(table["kind"] != messages.KINDS[cls])):
        raise messages.MessageError("kind", f"the log's {cls.__name__} channel holds other messages")
    columns = {}
    for field in dataclasses.fields(cls):
        column = table[field.name]
        if column.dtype.base.kind == "f" and not np.all(np.isfinite(column)):
            raise messages.MessageError("non_finite", f"{cls.__name__}.{field.name} contains NaN or infinity")
        kind = column.dtype.base.kind
        columns[field.name] = column.astype(bool if kind == "u" else np.int64 if kind == "i" else float)
    return columns



@dataclass
class Session:
    """A session read back from its MCAP: the emulator's log (as `stepmpc.session_log.read_log`
    gives it) and the runtime's arrays (as `RuntimeNode.log_arrays`, with meta; None: none)."""

    emulator: Any
    runtime: dict[str, np.ndarray] | None


_RUNTIME_DTYPES = {"estimate/seq": np.int64, "estimate/stance_side": np.int64, "estimate/tsc_status": np.int64,
                   "estimate/tsc_failed": bool, "terrain/side": np.int64}


def read_session(path: str | Path) -> Session:
    """Read a session's MCAP (the file, or a session directory holding `session.mcap`)."""
    from mcap.reader import make_reader

    from stepmpc import messages
    from stepmpc.session_log import SessionLog

    path = Path(path)
    if path.is_dir():
        path = path / SESSION_LOG
    kinds = {f"stepmpc.messages.{cls.__name__}": cls for cls in messages.KINDS}
    emulator_topics = {"/emulator/truth": "truth", "/emulator/status": "status", "/emulator/velocity": "velocity",
                       "/link/hw/sensor": "sensor", "/link/hw/oracle": "oracle", "/link/hw/command": "command",
                       "/link/hw/arm": "arm"}
    published_topics = {"/link/hw/status": "status", "/link/cmd/velocity": "velocity",
                        "/link/tools/ground_truth": "truth"}
    rows: dict[str, list[bytes]] = {}
    kinds_of: dict[str, type] = {}
    arrival: dict[str, list] = {}
    published: dict[str, set[int]] = {name: set() for name in published_topics.values()}
    json_rows: dict[str, list[dict]] = {}
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        metadata = {record.name: record.metadata for record in reader.iter_metadata()}
        meta = json.loads(metadata["emulator"]["meta"])
        tick_rate = float(meta["tick_rate"])
        # In the file's order, which is the log time's (`_Channels.write`): no merge of the chunks needed.
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if channel.topic in published_topics:
                published[published_topics[channel.topic]].add(message.log_time)
            elif channel.topic in emulator_topics:
                name = emulator_topics[channel.topic]
                kinds_of[name] = kinds[schema.name]
                rows.setdefault(name, []).append(message.data)
                if name in ("command", "arm"):
                    arrival.setdefault(name, []).append(int(round(message.log_time * tick_rate / 1e9)))
            elif channel.message_encoding == "json" and (channel.topic.startswith("/emulator/")
                                                        or channel.topic.startswith("/runtime/")):
                json_rows.setdefault(channel.topic, []).append(json.loads(message.data))
    streams: dict[str, dict[str, np.ndarray]] = {}
    for name, data in rows.items():
        streams[name] = decode_wire_rows(kinds_of[name], data)
        if name in arrival:
            streams[name]["arrival_tick"] = np.array(arrival[name], dtype=np.int64)
    for name, times in published.items():  # the ticks whose message also went out on the link
        if name in streams:
            ticks = streams["sensor"]["hw_time"] if name == "velocity" else streams[name]["hw_time"]
            streams[name]["published"] = np.array([_ns(t) in times for t in ticks], dtype=bool)
    events, faults = json_rows.get("/emulator/events", []), json_rows.get("/emulator/faults", [])
    streams["event"] = {"tick": np.array([e["tick"] for e in events], dtype=np.int64),
                        "time": np.array([e["time"] for e in events], dtype=float),
                        "text": np.array([e["text"] for e in events], dtype=str)}
    streams["fault"] = {"tick": np.array([f["tick"] for f in faults], dtype=np.int64),
                        "reason": np.array([f["reason"] for f in faults], dtype=str),
                        "detail": np.array([f["detail"] for f in faults], dtype=str)}
    runtime = None
    if "runtime" in metadata:
        runtime = {"meta": np.array(metadata["runtime"]["meta"])}
        for topic, prefix in (("/runtime/estimate", "estimate/"), ("/runtime/plan", "plan/"),
                              ("/runtime/terrain", "terrain/")):
            for field in (json_rows[topic][0] if json_rows.get(topic) else {}):
                key = prefix + field
                runtime[key] = np.array([row[field] for row in json_rows[topic]], dtype=_RUNTIME_DTYPES.get(key, float))
        timing = json_rows.get("/runtime/timing", [])
        for field in ("tick_us", "tsc_us", "lmpc_solve_us", "lmpc_solve_at"):
            runtime[f"timing/{field}"] = np.array([row[field] for row in timing if field in row], dtype=float)
    return Session(SessionLog(meta, streams), runtime)
