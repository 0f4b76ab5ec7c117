"""The project's own recording format, version 1 (documented in docs/formats.md).

JSON Lines, UTF-8. The first line is a header:
    {"format": "poppy-coach-recording", "version": 1, "joints": [25 Kinect v2 names],
     "source": "...", "orientations_derived": false, "meta": {...}}
then one line per frame:
    {"t": seconds, "p": [[x, y, z] x 25], "q": [[w, x, y, z] x 25], "s": [state x 25]}
It can be appended frame by frame (``RecordingWriter``, each line fsynced), so a recording
made from a live stream survives a power cut up to its last frame. A torn last line is
ignored with a warning; any other bad line is an error naming the line.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np

from poppy_coach.errors import RecordingError
from poppy_coach.fileio import DurableAppender, atomic_write_text
from poppy_coach.recordings.table import read_text
from poppy_coach.skeleton.joints import JOINT_NAMES, N_JOINTS
from poppy_coach.skeleton.orientation import fill_missing_orientations
from poppy_coach.skeleton.recording import Recording

FORMAT = "poppy-coach-recording"
VERSION = 1
log = logging.getLogger(__name__)


def _header(source: str, meta: dict, orientations_derived: bool) -> str:
    return json.dumps({"format": FORMAT, "version": VERSION, "joints": list(JOINT_NAMES),
                       "source": source, "orientations_derived": orientations_derived,
                       "meta": meta})


def _frame_line(t: float, positions: np.ndarray, orientations: np.ndarray,
                tracking: np.ndarray) -> str:
    return json.dumps({"t": round(float(t), 6),
                       "p": np.round(positions, 6).tolist(),
                       "q": np.round(orientations, 6).tolist(),
                       "s": [int(s) for s in tracking]}, separators=(",", ":"))


def write_recording(path: str | Path, recording: Recording) -> None:
    """Write a whole recording atomically."""
    lines = [_header(recording.source, recording.meta, recording.orientations_derived)]
    lines += [_frame_line(*frame) for frame in zip(recording.timestamps, recording.positions,
                                                   recording.orientations, recording.tracking)]
    atomic_write_text(path, "\n".join(lines) + "\n")


class RecordingWriter:
    """Appends frames to a new recording file as they arrive, durably."""

    def __init__(self, path: str | Path, source: str = "", meta: dict | None = None, *,
                 orientations_derived: bool = False):
        path = Path(path)
        if path.exists():
            raise FileExistsError(f"{path}: already exists, not overwritten")
        self._out = DurableAppender(path)
        self._out.append(_header(source, meta or {}, orientations_derived))
        self.frames = 0

    def add(self, t: float, positions: np.ndarray, orientations: np.ndarray,
            tracking: np.ndarray) -> None:
        self._out.append(_frame_line(t, positions, orientations, tracking))
        self.frames += 1

    def close(self) -> None:
        self._out.close()

    def __enter__(self) -> "RecordingWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def is_native(text: str) -> bool:
    """Whether a file's text (or its start) is a native recording: its header names FORMAT."""
    head = text[:4096].lstrip()
    return head.startswith("{") and FORMAT in head.split("\n", 1)[0]


def read_native(path: str | Path, text: str | None = None) -> Recording:
    """A native recording (``text``: its content, if already read)."""
    lines = (read_text(path) if text is None else text).splitlines()
    try:
        header = json.loads(lines[0]) if lines else None
    except json.JSONDecodeError:
        header = None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise RecordingError(path, f"not a {FORMAT} file (bad header)", where="line 1")
    if header.get("version") != VERSION:
        raise RecordingError(path, f"version {header.get('version')!r} not supported "
                                   f"(this program reads version {VERSION})", where="line 1")
    if header.get("joints") != list(JOINT_NAMES):
        missing = sorted(set(JOINT_NAMES) - set(header.get("joints") or []))
        raise RecordingError(path, f"joints must be the 25 Kinect v2 joints in order"
                                   f"{'; missing ' + ', '.join(missing) if missing else ''}",
                             where="line 1, key 'joints'")
    t, p, q, s = [], [], [], []
    body = [(n, line) for n, line in enumerate(lines[1:], start=2) if line.strip()]
    for n, line in body:
        try:
            frame = json.loads(line)
        except json.JSONDecodeError:
            if n == body[-1][0]:
                log.warning("%s: line %d is torn (power cut while recording?), ignored", path, n)
                break
            raise RecordingError(path, "not valid JSON", where=f"line {n}") from None
        try:
            values = (float(frame["t"]), np.asarray(frame["p"], dtype=float),
                      np.asarray(frame["q"], dtype=float), np.asarray(frame["s"], dtype=np.uint8))
        except KeyError as e:
            raise RecordingError(path, f"missing key {e.args[0]!r}", where=f"line {n}") from None
        except (TypeError, ValueError) as e:
            raise RecordingError(path, f"bad value: {e}", where=f"line {n}") from None
        for key, arr, shape in (("p", values[1], (N_JOINTS, 3)), ("q", values[2], (N_JOINTS, 4)),
                                ("s", values[3], (N_JOINTS,))):
            if arr.shape != shape:
                raise RecordingError(path, f"key {key!r} has shape {arr.shape}, expected {shape}",
                                     where=f"line {n}")
        for arr, name in ((values[1], "p"), (values[2], "q")):
            if not np.isfinite(arr).all() or not np.isfinite(values[0]):
                raise RecordingError(path, f"NaN or infinite value in {name!r}", where=f"line {n}")
        for lst, v in zip((t, p, q, s), values):
            lst.append(v)
    if not t:
        raise RecordingError(path, "no frames")
    timestamps, positions = np.array(t), np.array(p)
    # Zero quaternions where the source had none are derived, as the other readers do.
    orientations, filled = fill_missing_orientations(positions, np.array(q))
    return Recording(timestamps - timestamps[0], positions, orientations, np.array(s),
                     source=str(path), meta=dict(header.get("meta") or {}),
                     orientations_derived=filled or header.get("orientations_derived") is True)
