"""Replay of recording files (any format ``recordings.read_recording`` reads)."""

from __future__ import annotations

from pathlib import Path
from typing import Iterator, Sequence

from poppy_coach.link.sources.base import Capture
from poppy_coach.recordings import read_recording
from poppy_coach.skeleton.frame import Frame
from poppy_coach.skeleton.recording import Recording

RECORDED_BODY_ID = 1  # the recordings hold one person


class RecordingSource:
    """The frames of one or more recordings in a row, optionally looped.

    Capture times continue across files and loops (one median frame period between them),
    so the stream's times always increase, as a live sensor's do.
    """

    live = False

    def __init__(self, recordings: Sequence[Recording], *, loop: bool = False):
        if not recordings:
            raise ValueError("no recording to replay")
        self.recordings = list(recordings)
        self.loop = loop
        self.name = ", ".join(r.source for r in self.recordings)

    @classmethod
    def from_files(cls, paths: Sequence[str | Path], *, loop: bool = False) -> "RecordingSource":
        return cls([read_recording(p) for p in paths], loop=loop)

    def captures(self) -> Iterator[Capture]:
        offset = 0.0
        while True:
            for rec in self.recordings:
                derived = rec.orientations_derived
                for t, p, q, s in zip(rec.timestamps, rec.positions, rec.orientations,
                                      rec.tracking):
                    t = offset + float(t)
                    yield Capture(t, (Frame(t, p, q, s, derived, RECORDED_BODY_ID),))
                offset += rec.duration + 1.0 / rec.frame_rate
            if not self.loop:
                return

    def close(self) -> None:
        pass
