"""Skeleton sources for the Kinect host; every one gives Kinect v2 frames (``Capture``).

Recordings need nothing more; the sensors need their optional extras (kinect2, azure,
mediapipe), imported only when such a source is opened.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

from poppy_coach.errors import InputError
from poppy_coach.link.sources.base import Capture, Source, frame_from_positions
from poppy_coach.link.sources.recording import RecordingSource

SENSORS = ("kinect2", "azure", "webcam")

__all__ = ["Capture", "Source", "RecordingSource", "frame_from_positions", "open_source",
           "SENSORS"]


def open_source(specs: Sequence[str], *, loop: bool = False,
                model: str | Path | None = None) -> Source:
    """``kinect2``, ``azure``, ``webcam[:INDEX]`` (``model``: MediaPipe's model file), or
    recording files replayed in a row (KERAAL, KIMORE, native, KERAAL BlazePose)."""
    sensors = [s for s in specs if s.split(":")[0] in SENSORS]
    if sensors:
        if len(specs) != 1:
            raise InputError(None, "a sensor source cannot be combined with others",
                             where=", ".join(specs))
        kind, _, arg = specs[0].partition(":")
        if kind == "kinect2":
            from poppy_coach.link.sources.kinect2 import Kinect2Source
            return Kinect2Source()
        if kind == "azure":
            from poppy_coach.link.sources.azure import AzureKinectSource
            return AzureKinectSource()
        from poppy_coach.link.sources.webcam import WebcamSource
        if model is None:
            raise InputError("webcam", "needs --model PATH (MediaPipe pose_landmarker .task)")
        if arg and not arg.isdigit():
            raise InputError(specs[0], "the camera index must be a number, e.g. webcam:1")
        return WebcamSource(model, int(arg or 0))
    for spec in specs:
        if not Path(spec).is_file():
            raise InputError(spec, "no such recording file (or sensor: "
                                   f"{', '.join(SENSORS)})")
    return RecordingSource.from_files(specs, loop=loop)
