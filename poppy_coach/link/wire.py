"""The skeleton frame on the wire, version 1 (byte layout in docs/link.md).

Little-endian throughout. A frame is a 32-byte header followed by ``n_bodies`` fixed-size
body records, so a receiver can check the length before reading anything and decode the
bodies as one numpy structured array over the received bytes (no copy):

    header  magic b"PCSK" | version u8 | joint_set u8 | n_joints u8 | n_bodies u8
            | seq u64 | capture_time f64 | send_time f64
    body    id u64 | positions f32 (25, 3) | orientations f32 (25, 4) w,x,y,z
            | tracking u8 (25,) | flags u8 | 2 zero bytes (keeps records 8-byte aligned)

``flags`` bit 0: the orientations were derived from the positions (a sensor without joint
orientations); the other bits stay zero and are ignored. The byte was padding at first:
frames without the flag are byte for byte what they were.

Hand-written rather than a serialisation library: the layout is fixed, a few lines of
struct + numpy decode it without copies, and every field can be checked with a clear reason.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from poppy_coach.errors import InputError
from poppy_coach.skeleton.frame import Frame
from poppy_coach.skeleton.joints import N_JOINTS, Tracking

MAGIC = b"PCSK"
VERSION = 1
JOINT_SET_KINECT_V2 = 1
MAX_BODIES = 6  # Kinect v2 and Azure Kinect track at most 6 people
MAX_COORDINATE = 100.0  # metres: far beyond any sensor's range, catches garbage values
QUATERNION_NORM_TOLERANCE = 1e-3  # float32 keeps unit norms to ~1e-7
# Compared with every frame's states: numpy comparing with an IntEnum member looks up
# array attributes on the enum class, 5 us a frame; a plain int costs nothing.
_MAX_TRACKING_STATE = int(Tracking.TRACKED)

_HEADER = struct.Struct("<4sBBBBQdd")
HEADER_SIZE = _HEADER.size  # 32
BODY_DTYPE = np.dtype([("id", "<u8"), ("positions", "<f4", (N_JOINTS, 3)),
                       ("orientations", "<f4", (N_JOINTS, 4)), ("tracking", "u1", (N_JOINTS,)),
                       ("flags", "u1"), ("pad", "V2")])
BODY_SIZE = BODY_DTYPE.itemsize  # 736
FLAG_ORIENTATIONS_DERIVED = 1
_SEND_TIME = struct.Struct("<d")
SEND_TIME_OFFSET = 24


class FrameError(InputError):
    """A received frame that cannot be used; ``reason`` is one of ``REASONS``."""

    REASONS = ("short", "magic", "version", "joint_set", "joint_count", "body_count", "length",
               "not_finite", "range", "quaternion", "tracking", "body_id")

    def __init__(self, reason: str, message: str, *, source: str | None = "frame",
                 seq: int | None = None):
        self.reason = reason
        super().__init__(source, message, where=None if seq is None else f"seq {seq}")


@dataclass(frozen=True, eq=False)
class WireFrame:
    """One wire frame as received: sequence number, times (seconds) and the ``Frame`` of
    each person in view (none, or up to MAX_BODIES: the robot chooses whom to follow).

    capture_time is on the source's clock (sensor or recording time; every body's ``t``),
    send_time on the host's wall clock (UNIX seconds) when it was published.
    """

    seq: int
    capture_time: float
    send_time: float
    bodies: tuple[Frame, ...] = field(default_factory=tuple)


def encode(seq: int, capture_time: float, send_time: float, bodies: Sequence[Frame]) -> bytes:
    """The bytes of one wire frame (the bodies' ``t`` is ``capture_time``). Raises
    FrameError for anything ``decode`` would reject."""
    if len(bodies) > MAX_BODIES:
        raise FrameError("body_count", f"{len(bodies)} bodies, at most {MAX_BODIES}", seq=seq)
    if not (math.isfinite(capture_time) and math.isfinite(send_time)):
        raise FrameError("not_finite", "capture or send time not finite", seq=seq)
    records = np.zeros(len(bodies), dtype=BODY_DTYPE)
    if bodies:
        records["id"] = [body.body_id for body in bodies]
        with np.errstate(over="ignore"):  # a value beyond float32 becomes inf, rejected below
            records["positions"] = [body.positions for body in bodies]
            records["orientations"] = [body.orientations for body in bodies]
        records["tracking"] = [body.tracking for body in bodies]
        records["flags"] = [FLAG_ORIENTATIONS_DERIVED if body.orientations_derived else 0
                            for body in bodies]
    _check_bodies(records, seq)
    return _HEADER.pack(MAGIC, VERSION, JOINT_SET_KINECT_V2, N_JOINTS, len(bodies), seq,
                        capture_time, send_time) + records.tobytes()


def decode(data: bytes | bytearray | memoryview, source: str | None = "frame") -> WireFrame:
    """Parse and check one wire frame; the bodies' arrays are views of ``data``.

    Raises FrameError (and nothing else) for anything malformed: wrong length, magic,
    version, joint set or count, NaN/infinite or out-of-range values, non-unit quaternions,
    unknown tracking states, repeated body ids.
    """
    n = len(data)
    if n < HEADER_SIZE:
        raise FrameError("short", f"{n} bytes, a header needs {HEADER_SIZE}", source=source)
    magic, version, joint_set, n_joints, n_bodies, seq, capture, send = _HEADER.unpack_from(data)
    if magic != MAGIC:
        raise FrameError("magic", f"magic {magic!r}, expected {MAGIC!r}", source=source)
    if version != VERSION:
        raise FrameError("version", f"version {version} not supported (this program reads "
                                    f"{VERSION})", source=source, seq=seq)
    if joint_set != JOINT_SET_KINECT_V2:
        raise FrameError("joint_set", f"joint set {joint_set}, expected "
                                      f"{JOINT_SET_KINECT_V2} (Kinect v2)", source=source, seq=seq)
    if n_joints != N_JOINTS:
        raise FrameError("joint_count", f"{n_joints} joints, expected {N_JOINTS}",
                         source=source, seq=seq)
    if n_bodies > MAX_BODIES:
        raise FrameError("body_count", f"{n_bodies} bodies, at most {MAX_BODIES}",
                         source=source, seq=seq)
    expected = HEADER_SIZE + n_bodies * BODY_SIZE
    if n != expected:
        raise FrameError("length", f"{n} bytes, {expected} expected for {n_bodies} bodies",
                         source=source, seq=seq)
    if not (math.isfinite(capture) and math.isfinite(send)):
        raise FrameError("not_finite", "capture or send time not finite", source=source, seq=seq)
    records = np.frombuffer(data, dtype=BODY_DTYPE, count=n_bodies, offset=HEADER_SIZE)
    _check_bodies(records, seq, source)
    bodies = tuple(Frame(capture, r["positions"], r["orientations"], r["tracking"],
                         bool(int(r["flags"]) & FLAG_ORIENTATIONS_DERIVED), int(r["id"]))
                   for r in records)
    return WireFrame(seq, capture, send, bodies)


def stamp_send_time(data: bytearray, send_time: float) -> None:
    """Set the send time of an encoded frame in place, just before it is published (so
    that the time spent encoding does not count as time on the link)."""
    _SEND_TIME.pack_into(data, SEND_TIME_OFFSET, send_time)


def _check_bodies(records: np.ndarray, seq: int, source: str | None = "frame") -> None:
    # Few numpy calls on the good path (the receiver decodes every frame); the exact reason
    # is worked out only for a bad frame. NaN fails every comparison, so the range and
    # norm checks also catch it.
    if not len(records):
        return
    p, q = records["positions"], records["orientations"]
    with np.errstate(over="ignore", invalid="ignore"):
        squared = np.einsum("...i,...i->...", q, q, dtype=np.float64)
        unit_or_zero = (squared == 0) | (np.abs(squared - 1.0) < 2 * QUATERNION_NORM_TOLERANCE)
        good = (np.abs(p) <= MAX_COORDINATE).all() and unit_or_zero.all()
    if not good:
        if not (np.isfinite(p).all() and np.isfinite(q).all()):
            raise FrameError("not_finite", "NaN or infinite position or quaternion",
                             source=source, seq=seq)
        if (np.abs(p) > MAX_COORDINATE).any():
            raise FrameError("range", f"position beyond {MAX_COORDINATE:g} m",
                             source=source, seq=seq)
        raise FrameError("quaternion", "quaternion neither unit nor zero", source=source, seq=seq)
    if records["tracking"].max() > _MAX_TRACKING_STATE:
        raise FrameError("tracking", "unknown tracking state", source=source, seq=seq)
    if len(records) > 1 and len(set(records["id"].tolist())) != len(records):
        raise FrameError("body_id", "the same body id twice", source=source, seq=seq)
