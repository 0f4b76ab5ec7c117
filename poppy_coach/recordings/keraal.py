"""KERAAL Kinect v2 text files: one frame per row, 25 joints x (x, y, z, qw, qx, qy, qz).

The dataset's readme says the quaternions are (x, y, z, w), but the data is (w, x, y, z):
read that way each joint's y axis lies along its bone, as Kinect v2 defines it. The files
hold no timestamps; the videos of the same executions run at 20 fps with as many frames.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from poppy_coach.recordings.table import parse_rows, read_text
from poppy_coach.skeleton.joints import N_JOINTS, Tracking
from poppy_coach.skeleton.orientation import fill_missing_orientations
from poppy_coach.skeleton.recording import Recording

KERAAL_FRAME_RATE = 20.0
COLUMNS = N_JOINTS * 7


def read_keraal(path: str | Path, frame_rate: float = KERAAL_FRAME_RATE, *,
                text: str | None = None) -> Recording:
    """A KERAAL file (``text``: its content, if already read) at ``frame_rate``."""
    values, _ = parse_rows(path, read_text(path) if text is None else text, (COLUMNS,))
    joints = values.reshape(-1, N_JOINTS, 7)
    positions = joints[..., :3]
    orientations, derived = fill_missing_orientations(positions, joints[..., 3:])
    n = len(values)
    return Recording(
        timestamps=np.arange(n) / frame_rate,
        positions=positions,
        orientations=orientations,
        tracking=np.full((n, N_JOINTS), Tracking.TRACKED, dtype=np.uint8),
        source=str(path),
        orientations_derived=derived,
        meta={"format": "keraal"},
    )
