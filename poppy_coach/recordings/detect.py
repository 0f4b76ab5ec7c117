"""Open any supported recording file, recognising its format from its name and content."""

from __future__ import annotations

from pathlib import Path

from poppy_coach.analysis.skeleton import Recording
from poppy_coach.recordings.keraal import read_keraal
from poppy_coach.recordings.kimore import read_kimore
from poppy_coach.recordings.native import is_native, read_native
from poppy_coach.recordings.table import read_text


def read_recording(path: str | Path) -> Recording:
    """KERAAL .txt, KIMORE JointPosition*.csv[.gz] (with its siblings), or the native format."""
    path = Path(path)
    if path.name.startswith("JointPosition"):
        return read_kimore(path)
    if is_native(read_text(path)[:4096]):
        return read_native(path)
    return read_keraal(path)
