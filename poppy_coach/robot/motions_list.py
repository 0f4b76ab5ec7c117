"""What is in a motions directory: moves and exercises with their durations."""

from __future__ import annotations

import logging
from pathlib import Path

from poppy_coach.robot.exercise import SUFFIX, load_exercise
from poppy_coach.robot.moves import MotionError, load_move

log = logging.getLogger(__name__)


def list_motions(directory: str | Path) -> list[tuple[str, str, float, str]]:
    """Rows ``(kind, name, duration in s, detail)``, exercises first, then moves.

    A file that does not load is listed with its error as detail (duration nan), so one bad
    file does not hide the others.
    """
    directory = Path(directory)
    rows: list[tuple[str, str, float, str]] = []
    for path in sorted(directory.glob(f"*{SUFFIX}")):
        name = path.name[: -len(SUFFIX)]
        try:
            ex = load_exercise(path)
            moves = sum(1 for s in ex.steps if s.move)
            rows.append(("exercise", name, ex.duration(directory),
                         f"{moves} moves, {len(ex.steps) - moves} pauses  {ex.title}"))
        except MotionError as e:
            rows.append(("exercise", name, float("nan"), f"unreadable: {e}"))
    for path in sorted(directory.glob("*.json")):
        if path.name.endswith(SUFFIX):
            continue
        try:
            move = load_move(path)
            rows.append(("move", path.stem, move.duration,
                         f"{len(move.times)} samples, {', '.join(move.motors)}"))
        except MotionError as e:
            rows.append(("move", path.stem, float("nan"), f"unreadable: {e}"))
    return rows
