"""The wire codec: round trip on real frames, and nothing but FrameError for bad bytes."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from hypothesis import given, strategies as st

from poppy_coach.link import wire
from poppy_coach.link.wire import FrameError, decode, encode
from poppy_coach.paths import SHARED_DATA_DIR
from poppy_coach.recordings import read_recording
from poppy_coach.skeleton.frame import Frame
from poppy_coach.skeleton.joints import N_JOINTS, Tracking

KERAAL = SHARED_DATA_DIR / "keraal" / "kinect" / "ELK" / "G3-ELK-C-0.txt"


def _recorded_bodies() -> list[Frame]:
    if not KERAAL.exists():
        pytest.skip(f"{KERAAL} absent (shared data not installed)")
    rec = read_recording(KERAAL)
    return [Frame(rec.timestamps[i], rec.positions[i], rec.orientations[i], rec.tracking[i],
                  body_id=7 + i) for i in range(rec.n_frames)]


def _synthetic_body(body_id: int, rng: np.random.Generator) -> Frame:
    q = rng.normal(size=(N_JOINTS, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    q[3] = 0.0  # an end joint without orientation
    return Frame(1.25, rng.uniform(-4, 4, (N_JOINTS, 3)), q,
                 rng.integers(0, 3, N_JOINTS).astype(np.uint8), body_id=body_id)


def _valid_frame(n_bodies: int = 2, seq: int = 41) -> bytes:
    rng = np.random.default_rng(n_bodies)
    return encode(seq, 1.25, 1.7e9, [_synthetic_body(i + 1, rng) for i in range(n_bodies)])


def test_round_trip_real_frames_within_float32():
    bodies = _recorded_bodies()
    for seq, body in enumerate(bodies[::10]):
        frame = decode(encode(seq, seq / 20, 1.7e9 + seq, [body]))
        assert (frame.seq, frame.capture_time, frame.send_time) == (seq, seq / 20, 1.7e9 + seq)
        (got,) = frame.bodies
        assert (got.body_id, got.t) == (body.body_id, seq / 20)
        np.testing.assert_array_equal(got.positions, body.positions.astype(np.float32))
        np.testing.assert_array_equal(got.orientations, body.orientations.astype(np.float32))
        np.testing.assert_array_equal(got.tracking, body.tracking)


def test_sizes_and_zero_copy():
    data = _valid_frame(3)
    assert len(data) == wire.HEADER_SIZE + 3 * wire.BODY_SIZE == 32 + 3 * 736
    frame = decode(data)
    assert len(frame.bodies) == 3
    assert not frame.bodies[0].positions.flags.owndata
    assert np.shares_memory(frame.bodies[0].positions, np.frombuffer(data, np.uint8))
    assert decode(encode(0, 0.0, 0.0, [])).bodies == ()


@pytest.mark.parametrize("mutate, reason", [
    (lambda b: b[:20], "short"),
    (lambda b: b"XXXX" + b[4:], "magic"),
    (lambda b: b[:4] + bytes([2]) + b[5:], "version"),
    (lambda b: b[:5] + bytes([9]) + b[6:], "joint_set"),
    (lambda b: b[:6] + bytes([32]) + b[7:], "joint_count"),
    (lambda b: b[:7] + bytes([7]) + b[8:], "body_count"),
    (lambda b: b[:-1], "length"),
    (lambda b: b + b"\0", "length"),
    (lambda b: b[:16] + struct.pack("<d", float("nan")) + b[24:], "not_finite"),
    (lambda b: b[:48] + struct.pack("<f", float("inf")) + b[52:], "not_finite"),
    (lambda b: b[:40] + struct.pack("<f", 1e6) + b[44:], "range"),
    (lambda b: b[:340] + struct.pack("<f", 0.5) + b[344:], "quaternion"),
    (lambda b: b[:740] + bytes([3]) + b[741:], "tracking"),
    (lambda b: b[:32 + 736] + b[32:40] + b[32 + 744:], "body_id"),
])
def test_each_malformation_has_its_reason(mutate, reason):
    with pytest.raises(FrameError) as err:
        decode(mutate(_valid_frame(2)))
    assert err.value.reason == reason
    assert err.value.reason in FrameError.REASONS


def test_encode_refuses_what_decode_would_reject():
    rng = np.random.default_rng(0)
    body = _synthetic_body(1, rng)
    with pytest.raises(FrameError):
        encode(0, 0.0, 0.0, [body] * 2)  # repeated id
    bad = Frame(0.0, np.full((N_JOINTS, 3), np.nan), body.orientations, body.tracking)
    with pytest.raises(FrameError):
        encode(0, 0.0, 0.0, [bad])
    with pytest.raises(FrameError):
        encode(0, 0.0, 0.0, [_synthetic_body(i, rng) for i in range(wire.MAX_BODIES + 1)])
    for capture, send in ((float("nan"), 0.0), (0.0, float("inf"))):
        with pytest.raises(FrameError) as err:
            encode(0, capture, send, [body])
        assert err.value.reason == "not_finite"


def _decodes_cleanly(data: bytes) -> None:
    try:
        frame = decode(data)
    except FrameError as e:
        assert e.reason in FrameError.REASONS
        return
    for body in frame.bodies:  # what passes is usable
        assert body.positions.shape == (N_JOINTS, 3) and np.isfinite(body.positions).all()
        assert np.isfinite(body.orientations).all()
        assert (body.tracking <= Tracking.TRACKED).all()


@given(st.binary(max_size=3 * 736 + 64))
def test_random_bytes_only_raise_frame_error(data):
    _decodes_cleanly(data)


@given(st.integers(0, 3), st.data())
def test_mutated_frames_only_raise_frame_error(n_bodies, draw):
    data = bytearray(_valid_frame(n_bodies))
    n_changes = draw.draw(st.integers(1, 8))
    for _ in range(n_changes):
        kind = draw.draw(st.sampled_from(["flip", "truncate", "extend", "float"]))
        if kind == "flip" and data:
            i = draw.draw(st.integers(0, len(data) - 1))
            data[i] = draw.draw(st.integers(0, 255))
        elif kind == "truncate":
            del data[draw.draw(st.integers(0, len(data))):]
        elif kind == "extend":
            data += draw.draw(st.binary(max_size=800))
        elif kind == "float" and len(data) >= 4:
            i = draw.draw(st.integers(0, len(data) - 4))
            value = draw.draw(st.floats(width=32, allow_nan=True, allow_infinity=True))
            data[i:i + 4] = struct.pack("<f", value)
    _decodes_cleanly(bytes(data))


def test_send_time_is_stamped_in_place():
    data = bytearray(_valid_frame(1))
    wire.stamp_send_time(data, 1234.5)
    frame = decode(bytes(data))
    assert frame.send_time == 1234.5 and frame.capture_time == 1.25 and frame.seq == 41


_coordinate = st.floats(-wire.MAX_COORDINATE, wire.MAX_COORDINATE, width=32)
_time = st.floats(allow_nan=False, allow_infinity=False)


@st.composite
def _bodies(draw):
    ids = draw(st.lists(st.integers(0, 2**64 - 1), max_size=wire.MAX_BODIES, unique=True))
    bodies = []
    for body_id in ids:
        p = np.array(draw(st.lists(_coordinate, min_size=N_JOINTS * 3, max_size=N_JOINTS * 3)))
        seed = draw(st.integers(0, 2**32 - 1))
        q = np.random.default_rng(seed).normal(size=(N_JOINTS, 4))
        q /= np.linalg.norm(q, axis=-1, keepdims=True)
        q[draw(st.lists(st.integers(0, N_JOINTS - 1), max_size=7))] = 0.0
        s = np.array(draw(st.lists(st.integers(0, 2), min_size=N_JOINTS, max_size=N_JOINTS)))
        bodies.append(Frame(0.0, p.reshape(N_JOINTS, 3), q, s.astype(np.uint8), body_id=body_id))
    return bodies


@given(st.integers(0, 2**64 - 1), _time, _time, _bodies())
def test_round_trip_of_any_valid_frame(seq, capture_time, send_time, bodies):
    frame = decode(encode(seq, capture_time, send_time, bodies))
    assert (frame.seq, frame.capture_time, frame.send_time) == (seq, capture_time, send_time)
    assert [b.body_id for b in frame.bodies] == [b.body_id for b in bodies]
    assert all(b.t == capture_time for b in frame.bodies)
    for got, sent in zip(frame.bodies, bodies):
        np.testing.assert_array_equal(got.positions, sent.positions.astype(np.float32))
        np.testing.assert_array_equal(got.orientations, sent.orientations.astype(np.float32))
        np.testing.assert_array_equal(got.tracking, sent.tracking)


def test_the_derived_orientations_flag_travels_with_each_body():
    rng = np.random.default_rng(3)
    measured, derived = _synthetic_body(1, rng), _synthetic_body(2, rng)
    derived = Frame(0.0, derived.positions, derived.orientations, derived.tracking, True, 2)
    data = encode(0, 0.0, 0.0, [measured, derived])
    assert [b.orientations_derived for b in decode(data).bodies] == [False, True]
    flags = wire.HEADER_SIZE + wire.BODY_SIZE + wire.BODY_DTYPE.fields["flags"][1]
    assert data[flags] == wire.FLAG_ORIENTATIONS_DERIVED
    assert not decode(encode(0, 0.0, 0.0, [measured])).bodies[0].orientations_derived
