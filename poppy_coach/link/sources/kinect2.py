"""Kinect v2 through pykinect2 (Windows, Kinect for Windows SDK 2.0; the ``kinect2`` extra).

Kinect v2 is the project's joint set: joints, quaternions (w, x, y, z) and tracking states
pass through unchanged; only the end joints' orientations, which the SDK leaves empty, stay
zero as in the recordings.
"""

from __future__ import annotations

import time
from typing import Any, Iterator

import numpy as np

from poppy_coach.link.sources.base import Capture, import_extra
from poppy_coach.skeleton.frame import Frame
from poppy_coach.skeleton.joints import N_JOINTS

TICKS_PER_SECOND = 10_000_000  # the SDK's relative_time is in 100 ns ticks


def kinect2_frame(t: float, body: Any) -> Frame:
    """A pykinect2 body (``.tracking_id``, ``.joints[j].Position`` / ``.TrackingState``,
    ``.joint_orientations[j].Orientation``) at time t as a Frame."""
    positions = np.empty((N_JOINTS, 3))
    orientations = np.empty((N_JOINTS, 4))
    tracking = np.empty(N_JOINTS, dtype=np.uint8)
    for j in range(N_JOINTS):
        p, q = body.joints[j].Position, body.joint_orientations[j].Orientation
        positions[j] = p.x, p.y, p.z
        orientations[j] = q.w, q.x, q.y, q.z
        tracking[j] = body.joints[j].TrackingState
    return Frame(t, positions, orientations, tracking, body_id=int(body.tracking_id))


class Kinect2Source:
    """Bodies tracked by a Kinect v2, as the SDK delivers them (30 fps)."""

    live = True
    name = "kinect2"

    def __init__(self) -> None:
        PyKinectRuntime, PyKinectV2 = import_extra(
            "kinect2", "kinect2", "pykinect2.PyKinectRuntime", "pykinect2.PyKinectV2",
            note=" (Windows)")
        self._runtime = PyKinectRuntime.PyKinectRuntime(PyKinectV2.FrameSourceTypes_Body)

    def captures(self) -> Iterator[Capture]:
        while True:
            if not self._runtime.has_new_body_frame():
                time.sleep(0.002)
                continue
            frame = self._runtime.get_last_body_frame()
            t = frame.relative_time / TICKS_PER_SECOND
            yield Capture(t, tuple(kinect2_frame(t, b) for b in frame.bodies if b.is_tracked))

    def close(self) -> None:
        self._runtime.close()
