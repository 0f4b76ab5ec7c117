"""The Kinect v2 skeleton (the joint set used everywhere in the project) and ``Recording``.

Every skeleton source (KERAAL and KIMORE files, the project's own recordings, live sensors)
is mapped to the 25 joints of Kinect v2, in Kinect's order, so that features, models and the
wire format share one joint numbering.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from poppy_coach.errors import RecordingError


class Joint(IntEnum):
    """Kinect v2 joints, numbered as the Kinect SDK (JointType) numbers them."""

    SpineBase = 0
    SpineMid = 1
    Neck = 2
    Head = 3
    ShoulderLeft = 4
    ElbowLeft = 5
    WristLeft = 6
    HandLeft = 7
    ShoulderRight = 8
    ElbowRight = 9
    WristRight = 10
    HandRight = 11
    HipLeft = 12
    KneeLeft = 13
    AnkleLeft = 14
    FootLeft = 15
    HipRight = 16
    KneeRight = 17
    AnkleRight = 18
    FootRight = 19
    SpineShoulder = 20
    HandTipLeft = 21
    ThumbLeft = 22
    HandTipRight = 23
    ThumbRight = 24


N_JOINTS = len(Joint)
JOINT_NAMES: tuple[str, ...] = tuple(j.name for j in Joint)

# Parent of each joint in Kinect v2's hierarchy (SpineBase is the root). A joint's
# orientation has its local y axis along the bone from its parent to it; the root's y axis
# points to its child SpineMid.
PARENT: dict[Joint, Joint] = {
    Joint.SpineMid: Joint.SpineBase,
    Joint.SpineShoulder: Joint.SpineMid,
    Joint.Neck: Joint.SpineShoulder,
    Joint.Head: Joint.Neck,
    Joint.ShoulderLeft: Joint.SpineShoulder,
    Joint.ElbowLeft: Joint.ShoulderLeft,
    Joint.WristLeft: Joint.ElbowLeft,
    Joint.HandLeft: Joint.WristLeft,
    Joint.HandTipLeft: Joint.HandLeft,
    Joint.ThumbLeft: Joint.WristLeft,
    Joint.ShoulderRight: Joint.SpineShoulder,
    Joint.ElbowRight: Joint.ShoulderRight,
    Joint.WristRight: Joint.ElbowRight,
    Joint.HandRight: Joint.WristRight,
    Joint.HandTipRight: Joint.HandRight,
    Joint.ThumbRight: Joint.WristRight,
    Joint.HipLeft: Joint.SpineBase,
    Joint.KneeLeft: Joint.HipLeft,
    Joint.AnkleLeft: Joint.KneeLeft,
    Joint.FootLeft: Joint.AnkleLeft,
    Joint.HipRight: Joint.SpineBase,
    Joint.KneeRight: Joint.HipRight,
    Joint.AnkleRight: Joint.KneeRight,
    Joint.FootRight: Joint.AnkleRight,
}

# Joints at the end of a chain: Kinect v2 reports no orientation for them (all-zero quaternion).
END_JOINTS: frozenset[Joint] = frozenset(
    {Joint.Head, Joint.FootLeft, Joint.FootRight, Joint.HandTipLeft, Joint.ThumbLeft,
     Joint.HandTipRight, Joint.ThumbRight}
)

# The 11 upper-body joints of the analysis (KERAAL, IRC 2018), grouped by body part.
BODY_PARTS: dict[str, tuple[Joint, ...]] = {
    "spine": (Joint.SpineMid, Joint.SpineShoulder, Joint.Neck),
    "left_arm": (Joint.ShoulderLeft, Joint.ElbowLeft, Joint.WristLeft, Joint.HandLeft),
    "right_arm": (Joint.ShoulderRight, Joint.ElbowRight, Joint.WristRight, Joint.HandRight),
}
UPPER_BODY: tuple[Joint, ...] = tuple(j for part in BODY_PARTS.values() for j in part)


class Tracking(IntEnum):
    """Kinect's tracking state of a joint in a frame."""

    NOT_TRACKED = 0
    INFERRED = 1
    TRACKED = 2


MIN_FRAMES = 15  # under a second of motion cannot hold an exercise repetition


@dataclass(frozen=True, eq=False)
class Recording:
    """A sequence of skeleton frames of one person.

    Attributes:
        timestamps: (T,) seconds, strictly increasing, starting at 0.
        positions: (T, 25, 3) metres, in the sensor's frame.
        orientations: (T, 25, 4) unit quaternions (w, x, y, z); all zero for END_JOINTS.
        tracking: (T, 25) uint8 Tracking states.
        source: where the frames come from (a file path or a stream name), for messages.
        orientations_derived: True when orientations were computed from positions.
        meta: free-form facts of the source (exercise, subject, ...).
    """

    timestamps: np.ndarray
    positions: np.ndarray
    orientations: np.ndarray
    tracking: np.ndarray
    source: str = ""
    orientations_derived: bool = False
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        t, p, q, s = self.timestamps, self.positions, self.orientations, self.tracking
        n = len(t)
        expected = {"timestamps": (n,), "positions": (n, N_JOINTS, 3),
                    "orientations": (n, N_JOINTS, 4), "tracking": (n, N_JOINTS)}
        for name, shape in expected.items():
            if getattr(self, name).shape != shape:
                raise RecordingError(self.source, f"{name} has shape {getattr(self, name).shape}, "
                                                  f"expected {shape}")
        if n < MIN_FRAMES:
            raise RecordingError(self.source, f"only {n} frames, at least {MIN_FRAMES} needed")
        for name, arr in (("timestamps", t), ("positions", p), ("orientations", q)):
            bad = ~np.isfinite(arr.reshape(n, -1)).all(axis=1)
            if bad.any():
                raise RecordingError(self.source, f"{name} not finite (NaN or infinite)",
                                     where=f"frame {int(np.argmax(bad))}")
        steps = np.diff(t)
        if (steps <= 0).any():
            raise RecordingError(self.source, "timestamps do not increase",
                                 where=f"frame {int(np.argmax(steps <= 0)) + 1}")

    @property
    def n_frames(self) -> int:
        return len(self.timestamps)

    @property
    def duration(self) -> float:
        return float(self.timestamps[-1] - self.timestamps[0])

    @property
    def frame_rate(self) -> float:
        """Median frames per second."""
        return float(1.0 / np.median(np.diff(self.timestamps)))

    def slice(self, start: int, stop: int) -> "Recording":
        """Frames [start, stop), timestamps shifted to start at 0."""
        t = self.timestamps[start:stop]
        return Recording(t - t[0], self.positions[start:stop], self.orientations[start:stop],
                         self.tracking[start:stop], self.source, self.orientations_derived,
                         dict(self.meta))
