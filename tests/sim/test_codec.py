"""The wire codec: round trip, and every kind of malformed packet refused with its reason."""

import numpy as np
import pytest

from stepmpc.messages import (CHECKSUM, HEADER, KINDS, SCHEMA_VERSION, JointCommand, MessageError, SensorPacket,
                              decode, encode, seal, wire_size)

from .conftest import corrupted_frame


def test_every_message_round_trips():
    for kind in KINDS:
        data = encode(kind(), robot_id=7)
        assert len(data) == wire_size(kind)
        assert isinstance(decode(kind, data, robot_id=7), kind)


def test_sensor_packet_fields_survive():
    packet = SensorPacket(seq=12, hw_time=0.024, drive_mode=1, last_command_seq=10,
                          joint_position=np.linspace(-1, 1, 18), imu_quat_xyzw=np.array([0.1, 0.2, 0.3, 0.9]))
    back = decode(SensorPacket, encode(packet, 1), 1)
    assert (back.seq, back.hw_time, back.drive_mode, back.last_command_seq) == (12, 0.024, 1, 10)
    assert np.array_equal(back.joint_position, packet.joint_position)
    assert np.array_equal(back.imu_quat_xyzw, packet.imu_quat_xyzw)


def _reason(kind, data, robot_id=None):
    with pytest.raises(MessageError) as err:
        decode(kind, data, robot_id)
    return err.value.reason


def _resealed(frame: bytes) -> bytes:
    """`frame` with its checksum recomputed after an edit (a forged frame, not a corrupted one)."""
    return seal(frame[:-CHECKSUM.size])


def test_malformed_packets_are_refused_with_their_reason():
    good = encode(JointCommand(seq=3), robot_id=1)
    wrong_version = good[:4] + (SCHEMA_VERSION + 1).to_bytes(2, "little") + good[6:]
    nan = bytearray(good)
    nan[HEADER.size:HEADER.size + 8] = np.float64(np.nan).tobytes()  # tau_ff[0]
    assert _reason(JointCommand, wrong_version) == "version"
    assert _reason(JointCommand, _resealed(good[:-8])) == "size"
    assert _reason(JointCommand, good[:10]) == "size"
    assert _reason(JointCommand, bytes(nan)) == "checksum"
    assert _reason(JointCommand, _resealed(bytes(nan))) == "non_finite"
    assert _reason(JointCommand, b"XXXX" + good[4:]) == "magic"
    assert _reason(JointCommand, good, robot_id=2) == "robot_id"
    assert _reason(SensorPacket, good) == "kind"
    assert issubclass(MessageError, ValueError)


def test_every_single_bit_flip_is_caught_by_the_checksum():
    # The defect: a payload bit flip went through (a seq's high bit locked the controller out).
    good = encode(JointCommand(seq=3), robot_id=1)
    for bit in range(8 * len(good)):
        flipped = bytearray(good)
        flipped[bit // 8] ^= 1 << (bit % 8)
        assert _reason(JointCommand, bytes(flipped), robot_id=1) in ("magic", "version", "checksum")


def test_seeded_fuzz_over_every_kind_never_yields_anything_but_a_message_or_a_refusal():
    # Bounded (a fixed number of frames per kind, one seed): corrupted frames, and re-sealed ones
    # (a valid checksum: forged, not corrupted) with random bytes in the header after the version
    # or in the payload. A frame decodes to its kind with finite values or is refused with a
    # MessageError, no other exception; a forged one is checked past the checksum.
    rng = np.random.default_rng(2026)
    reasons = set()
    for kind in KINDS:
        good = encode(kind(seq=7), robot_id=3)
        for _ in range(400):
            forged = bool(rng.integers(2))
            if forged:
                body = bytearray(good[:-CHECKSUM.size])
                start = 6 if rng.integers(2) else HEADER.size
                for index in rng.integers(start, len(body), size=int(rng.integers(1, 4))):
                    body[index] = int(rng.integers(256))
                data = seal(bytes(body))
            else:
                data = corrupted_frame(rng, good)
            try:
                msg = decode(kind, data, robot_id=3)
            except MessageError as err:
                reasons.add(err.reason)
                assert not forged or err.reason not in ("magic", "version", "checksum")
                continue
            assert isinstance(msg, kind) and forged  # only a forged frame can be well-formed
            for value in vars(msg).values():
                assert np.all(np.isfinite(value))
    assert {"magic", "checksum", "kind", "robot_id", "size", "non_finite"} <= reasons


def test_estimate_and_plan_fields_survive():
    from stepmpc.messages import EstimateAndPlan

    msg = EstimateAndPlan(seq=40, hw_time=0.08, base_position=np.array([0.1, -0.02, 0.93]),
                          base_quat_xyzw=np.array([0.0, 0.0, 0.1, 0.995]), joint_position=np.linspace(-0.5, 0.5, 18),
                          com_position=np.array([0.12, 0.0, 0.88]), com_velocity=np.array([0.3, -0.05, 0.0]),
                          capture_point=np.array([0.21, -0.015, 0.0]), stance_side=1, has_step_target=True,
                          step_target=np.array([0.35, 0.09, 0.0]), has_plan=True, plan_time=0.06,
                          plan_steps=np.array([[0.35, 0.09, 0.0], [0.6, -0.09, 0.0]]))
    back = decode(EstimateAndPlan, encode(msg, 2), 2)
    for name in ("seq", "hw_time", "stance_side", "has_step_target", "has_plan", "plan_time"):
        assert getattr(back, name) == getattr(msg, name), name
    assert isinstance(back.has_plan, bool) and back.plan_steps.shape == (2, 3)
    for name in ("base_position", "base_quat_xyzw", "joint_position", "com_position", "com_velocity", "capture_point",
                 "step_target", "plan_steps"):
        assert np.array_equal(getattr(back, name), getattr(msg, name)), name
    msg.plan_steps[1, 0] = np.nan  # a plan that went wrong is refused, never drawn
    assert _reason(EstimateAndPlan, encode(msg, 2)) == "non_finite"


def _random_message(kind, rng):
    """A message of `kind` with every payload field random (arrays, ints, bools, floats)."""
    import dataclasses

    values = {}
    for f in dataclasses.fields(kind):
        default = getattr(kind(), f.name)
        if isinstance(default, np.ndarray):
            values[f.name] = rng.normal(size=default.shape)
        elif isinstance(default, bool):
            values[f.name] = bool(rng.integers(2))
        elif isinstance(default, int):
            values[f.name] = int(rng.integers(-10**6, 10**6))
        else:
            values[f.name] = float(rng.normal())
    return kind(**values)


def test_every_field_of_every_kind_survives_with_its_type():
    # decode reads each kind's payload from a precomputed layout (runs of float64 values):
    # every field comes back with its value, its Python type, and arrays writable and owned by
    # the message (not a view of the frame's bytes).
    rng = np.random.default_rng(12)
    for kind in KINDS:
        msg = _random_message(kind, rng)
        data = bytearray(encode(msg, 5))
        back = decode(kind, bytes(data), 5)
        for name, value in vars(msg).items():
            got = getattr(back, name)
            assert type(got) is type(value) or isinstance(value, np.ndarray), (kind.__name__, name)
            if isinstance(value, np.ndarray):
                assert got.shape == value.shape and got.flags.writeable and np.array_equal(got, value)
            else:
                assert got == value, (kind.__name__, name)


def test_a_non_finite_value_is_refused_naming_its_field():
    rng = np.random.default_rng(13)
    for kind in KINDS:
        for name, value in vars(kind()).items():
            if name in ("seq", "hw_time") or isinstance(value, (bool, int)):
                continue
            msg = _random_message(kind, rng)
            if isinstance(value, np.ndarray):
                getattr(msg, name).flat[-1] = np.inf
            else:
                setattr(msg, name, float("nan"))
            with pytest.raises(MessageError, match=rf"{kind.__name__}\.{name} contains NaN or infinity"):
                decode(kind, encode(msg, 1), 1)
