"""Open any supported recording file, recognising its format from its name and content."""

from __future__ import annotations

from pathlib import Path

from poppy_coach.recordings.blazepose import is_blazepose, read_blazepose
from poppy_coach.recordings.keraal import read_keraal
from poppy_coach.recordings.kimore import is_kimore, read_kimore
from poppy_coach.recordings.native import is_native, read_native
from poppy_coach.recordings.table import read_text
from poppy_coach.skeleton.recording import Recording


def read_recording(path: str | Path, text: str | None = None) -> Recording:
    """KERAAL .txt, KERAAL's BlazePose JSON, KIMORE JointPosition*.csv[.gz] (with its
    siblings), or the native format.

    ``text``: the file's text when the caller has already read it (it is read once).
    """
    path = Path(path)
    if is_kimore(path):
        return read_kimore(path)
    text = read_text(path) if text is None else text
    if is_native(text):
        return read_native(path, text)
    if is_blazepose(text):
        return read_blazepose(path, text=text)
    return read_keraal(path, text=text)
