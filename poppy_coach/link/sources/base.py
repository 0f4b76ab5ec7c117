"""What every skeleton source gives the host: captures, the ``Frame`` of each person in view."""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from types import ModuleType
from typing import Iterator, Protocol

import numpy as np

from poppy_coach.errors import InputError
from poppy_coach.skeleton.frame import Frame
from poppy_coach.skeleton.orientation import fill_missing_orientations


@dataclass(frozen=True, eq=False)
class Capture:
    """The people seen at one instant, a ``Frame`` each (their ``t`` is ``time``), or
    nobody: the host sends an empty instant too, so the stream keeps its pace. ``time`` in
    seconds on the source's clock."""

    time: float
    bodies: tuple[Frame, ...]


class Source(Protocol):
    """A skeleton source. ``live`` sources deliver at the sensor's pace; the host paces the
    others (recordings) by their capture times."""

    name: str
    live: bool

    def captures(self) -> Iterator[Capture]: ...

    def close(self) -> None: ...


def frame_from_positions(t: float, body_id: int, positions: np.ndarray, tracking: np.ndarray,
                         orientations: np.ndarray | None = None) -> Frame:
    """A Frame whose missing quaternions (zero, or all of them when None) are derived from
    the positions with Kinect v2's convention, and flagged so."""
    positions = np.asarray(positions, dtype=float)
    if orientations is None:
        orientations = np.zeros(positions.shape[:-1] + (4,))
    filled, derived = fill_missing_orientations(positions[None], np.asarray(orientations)[None])
    return Frame(t, positions, filled[0], np.asarray(tracking, dtype=np.uint8), derived, body_id)


def import_extra(source: str, extra: str, *modules: str, note: str = ""
                 ) -> tuple[ModuleType, ...]:
    """The modules a sensor needs, imported when it is opened, or an InputError naming the
    source and the optional extra that installs them (``note``: e.g. its platform)."""
    try:
        return tuple(importlib.import_module(name) for name in modules)
    except ImportError as e:
        raise InputError(source, f"{e.name or 'a package'} is not installed ({e}); "
                                 f"pip install 'poppy-coach[{extra}]'{note}") from None
