"""KIMORE Kinect v2 CSV triples (JointPosition, JointOrientation, TimeStamp), gzip or not.

Positions: 25 joints x (x, y, z, tracking state); orientations: 25 joints x (w, x, y, z);
timestamps in 100 ns ticks. Rows with a second or third body carry 200 or 300 columns (and
2 or 3 timestamps): the first body is the exercising person.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from poppy_coach.errors import RecordingError
from poppy_coach.recordings.table import parse_rows, read_text
from poppy_coach.skeleton.joints import N_JOINTS
from poppy_coach.skeleton.orientation import fill_missing_orientations
from poppy_coach.skeleton.recording import Recording

_BODY = N_JOINTS * 4
_TICKS_PER_SECOND = 1e7


def is_kimore(path: str | Path) -> bool:
    """KIMORE files are told by their names (the triple's position file is given)."""
    return Path(path).name.startswith("JointPosition")


def kimore_siblings(position_path: str | Path) -> tuple[Path, Path]:
    """The orientation and timestamp files next to a JointPosition file."""
    position_path = Path(position_path)
    name = position_path.name
    if not is_kimore(position_path):
        raise RecordingError(position_path, "a KIMORE position file is named JointPosition*.csv")
    return (position_path.with_name(name.replace("JointPosition", "JointOrientation", 1)),
            position_path.with_name(name.replace("JointPosition", "TimeStamp", 1)))


def read_kimore(position_path: str | Path, orientation_path: str | Path | None = None,
                timestamp_path: str | Path | None = None) -> Recording:
    """A KIMORE triple; the orientation and timestamp files default to the siblings."""
    if orientation_path is None or timestamp_path is None:
        orientation_path, timestamp_path = kimore_siblings(position_path)
    bodies = (_BODY, 2 * _BODY, 3 * _BODY)
    pos, pos_rows = parse_rows(position_path, read_text(position_path), bodies)
    ori, _ = parse_rows(orientation_path, read_text(orientation_path), bodies)
    # A timestamp row repeats the value once per body in view.
    ticks, _ = parse_rows(timestamp_path, read_text(timestamp_path), (1, 2, 3))
    n = len(pos)
    for path, count in ((orientation_path, len(ori)), (timestamp_path, len(ticks))):
        if count != n:
            raise RecordingError(path, f"{count} frames, but {position_path} has {n}")
    pos = pos.reshape(n, N_JOINTS, 4)
    tracking = pos[..., 3]
    if not np.isin(tracking, (0, 1, 2)).all():
        frame = int(np.argmax(~np.isin(tracking, (0, 1, 2)).all(axis=1)))
        raise RecordingError(position_path, "tracking state not 0, 1 or 2",
                             where=f"row {pos_rows[frame]}")
    seconds = ticks[:, 0] / _TICKS_PER_SECOND
    steps = np.diff(seconds)
    if (steps <= 0).any():
        raise RecordingError(timestamp_path, "timestamps do not increase",
                             where=f"frame {int(np.argmax(steps <= 0)) + 1}")
    positions = pos[..., :3]
    orientations, derived = fill_missing_orientations(positions, ori.reshape(n, N_JOINTS, 4))
    return Recording(
        timestamps=seconds - seconds[0],
        positions=positions,
        orientations=orientations,
        tracking=tracking.astype(np.uint8),
        source=str(position_path),
        orientations_derived=derived,
        meta={"format": "kimore"},
    )
