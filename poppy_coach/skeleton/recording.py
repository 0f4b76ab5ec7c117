"""``Recording``: a checked sequence of skeleton frames of one person, from any source."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from poppy_coach.errors import RecordingError
from poppy_coach.skeleton.joints import N_JOINTS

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
        t, p, q = self.timestamps, self.positions, self.orientations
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
