"""A session's MCAP read back as another program would: with the `mcap` reader, the link's
messages decoded from the wire layout the file itself carries (not with stepmpc.messages), the
Foxglove channels decoded with protobuf from the schemas in the file, the counts following the
rates, and the project's reader giving the same streams as the processes' own logs."""

import json
import struct
import zlib

import numpy as np
import pytest
from mcap.reader import make_reader

from stepmpc.app.session import run_session
from stepmpc.app.session_mcap import read_session
from stepmpc.config import load_config
from stepmpc.session_log import read_log

SECONDS = 2.5  # the walking command starts at 1 s: a few steps


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    out = tmp_path_factory.mktemp("mcap")
    summary = run_session("walk", "lmpc", out_dir=out, duration=SECONDS, plots=False, progress=None)
    assert summary["survived"], summary
    with open(out / "session.mcap", "rb") as stream:
        reader = make_reader(stream)
        summary_section = reader.get_summary()
        messages = {}
        for schema, channel, message in reader.iter_messages():
            messages.setdefault(channel.topic, []).append((schema, channel, message))
    return out, summary_section, messages


def test_channels_schemas_and_counts(session):
    _, summary, messages = session
    config = load_config()
    ticks = int(round(SECONDS * config.hardware.tick_rate))
    frames = ticks // int(round(config.hardware.tick_rate / config.hardware.telemetry_rate)) + 1
    encodings = {channel.topic: (channel.message_encoding, summary.schemas[channel.schema_id].name)
                 for channel in summary.channels.values()}
    assert encodings["/link/hw/sensor"] == ("stepmpc-wire", "stepmpc.messages.SensorPacket")
    assert encodings["/link/hw/command"] == ("stepmpc-wire", "stepmpc.messages.JointCommand")
    assert encodings["/runtime/estimate"] == ("json", "stepmpc.runtime.Estimate")
    assert encodings["/truth/tf"] == ("protobuf", "foxglove.FrameTransforms")
    assert encodings["/estimate/tf"] == ("protobuf", "foxglove.FrameTransforms")
    for topic in ("/scene/robot", "/scene/terrain", "/scene/feet", "/scene/footsteps", "/scene/capture_point",
                  "/scene/com_path", "/scene/push"):
        assert encodings[topic] == ("protobuf", "foxglove.SceneUpdate"), topic
    count = {topic: len(rows) for topic, rows in messages.items()}
    assert count["/link/hw/sensor"] == ticks + 1  # packet 0 (held until armed), then one per tick
    assert count["/emulator/truth"] == ticks + 1
    assert count["/link/hw/command"] == ticks  # lockstep: every packet answered once
    assert frames <= count["/link/tools/ground_truth"] <= frames + 2  # the telemetry rate, plus changes
    assert count["/truth/tf"] == count["/scene/feet"] == frames
    assert count["/scene/robot"] == count["/scene/terrain"] == 1
    assert count["/runtime/estimate"] >= ticks - 1
    assert count["/runtime/plan"] >= 1 and count["/runtime/steps"] >= 2
    times = [message.log_time for rows in messages.values() for _, _, message in rows]
    assert min(times) == 0 and max(times) == round(SECONDS * 1e9)


def test_link_messages_decode_from_the_files_own_schema(session):
    _, _, messages = session
    schema, _, message = messages["/link/hw/sensor"][-1]
    layout = json.loads(schema.data)
    header = struct.Struct(layout["header"]["struct"])
    fields = dict(zip(layout["header"]["fields"], header.unpack_from(message.data)))
    payload = np.frombuffer(message.data, np.dtype([(f["name"], f["dtype"], tuple(f["shape"]))
                                                   for f in layout["payload"]]), count=1, offset=header.size)[0]
    assert fields["magic"] == b"SMPC" and fields["kind"] == layout["kind"]
    assert fields["hw_time"] == pytest.approx(SECONDS) and message.log_time == round(SECONDS * 1e9)
    assert payload["joint_position"].shape == (18,) and np.isclose(np.linalg.norm(payload["imu_quat_xyzw"]), 1.0)
    trailer = struct.Struct(layout["trailer"]["struct"])
    body = len(message.data) - trailer.size
    assert header.size + payload.dtype.itemsize == body
    assert trailer.unpack_from(message.data, body)[0] == zlib.crc32(message.data[:body])


def _protobuf_class(schema):
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    files = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
    pool = descriptor_pool.DescriptorPool()
    for file in files.file:
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))


def test_foxglove_channels_decode_with_their_protobuf_schemas(session):
    out, _, messages = session
    links = [link.name for link in load_config().robot.links]
    schema, _, message = messages["/truth/tf"][-1]
    transforms = _protobuf_class(schema).FromString(message.data).transforms
    assert [t.child_frame_id for t in transforms] == [f"truth/{name}" for name in links]
    truth = read_log(out / "emulator.npz")["truth"]
    torso = transforms[links.index("torso")]  # the base link
    assert [torso.translation.x, torso.translation.y, torso.translation.z] == pytest.approx(
        truth["base_position"][-1], abs=1e-9)
    schema, _, message = messages["/scene/robot"][0]
    entities = _protobuf_class(schema).FromString(message.data).entities
    assert {e.frame_id for e in entities} == {f"{source}/{name}" for source in ("truth", "estimate") for name in links}
    assert all(len(e.cubes) + len(e.cylinders) == 1 and e.frame_locked for e in entities)
    schema, _, message = messages["/scene/terrain"][0]
    mesh = _protobuf_class(schema).FromString(message.data).entities[0].triangles[0]
    assert len(mesh.indices) % 3 == 0 and len(mesh.points) >= 4
    schema, _, message = messages["/scene/footsteps"][-1]
    footsteps = _protobuf_class(schema).FromString(message.data).entities[0]
    assert len(footsteps.cubes) >= 2  # the steps taken so far and the planned one


def test_reader_gives_the_processes_logs(session):
    out, _, _ = session
    read = read_session(out)
    emulator = read_log(out / "emulator.npz")
    assert read.emulator.meta == emulator.meta
    for stream, columns in emulator.streams.items():
        for name, column in columns.items():
            assert np.array_equal(read.emulator[stream][name], column), f"{stream}/{name}"
    with np.load(out / "runtime.npz") as runtime:
        for name in runtime.files:
            if name != "meta":
                assert np.array_equal(read.runtime[name], runtime[name], equal_nan=True), name


@pytest.mark.parametrize("content", [None, b"not an mcap"])
def test_view_refuses_what_is_not_a_session_log_in_one_line(tmp_path, capsys, content):
    from stepmpc.app.cli import main

    path = tmp_path / "x.mcap"
    if content is not None:
        path.write_bytes(content)
    assert main(["view", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "stepmpc view:" in err and "Traceback" not in err
