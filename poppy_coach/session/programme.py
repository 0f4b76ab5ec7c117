"""The programme: the exercises of a session, in order, as state the service owns.

Kept in ``<data_dir>/programme.json``::

    {"format": "poppy-coach-programme", "version": 1,
     "exercises": [{"exercise": "CTK", "repetitions": 3}, {"exercise": "EX4", ...}]}

Until the file exists, the programme is the configuration's ([[session.programme]]), its
initial default. Changes (``poppy-coach programme add / remove / order``, an exercise
learned on the robot) are read-modify-writes under a lock file, so the command line and the
service never lose each other's change; each write is atomic and keeps the version it
replaces in ``previous/programme.json``. The coach reads it at the start of each session.
"""

from __future__ import annotations

import fcntl
import json
import logging
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from poppy_coach.errors import InputError
from poppy_coach.fileio import atomic_write_json
from poppy_coach.robot.moves import keep_previous
from poppy_coach.session.coach import ExercisePlan

log = logging.getLogger(__name__)

FORMAT = "poppy-coach-programme"
VERSION = 1
FILE = "programme.json"
MAX_REPETITIONS = 50


class ProgrammeError(InputError):
    """A programme file, or a change to the programme, that cannot be used."""


class Programme:
    """The programme file of ``data_dir``; ``default`` until it is first written."""

    def __init__(self, data_dir: str | Path, default: Sequence[ExercisePlan]):
        self.path = Path(data_dir) / FILE
        self.default = tuple(default)

    def entries(self) -> tuple[ExercisePlan, ...]:
        """The programme now (raises ProgrammeError naming the file and key if it is bad)."""
        if not self.path.exists():
            return self.default
        try:
            doc = json.loads(self.path.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            raise ProgrammeError(self.path, f"invalid JSON: {e}") from None
        return _parse(doc, self.path)

    def entries_or_default(self) -> tuple[ExercisePlan, ...]:
        """The programme now; a bad file (hand-edited) is logged and ``default`` used, so
        that the robot still coaches."""
        try:
            return self.entries()
        except ProgrammeError as e:
            log.error("%s; the configured programme is used", e)
            return self.default

    def add(self, exercise: str, repetitions: int = 3) -> tuple[ExercisePlan, ...]:
        """Add ``exercise`` at the end (or change its repetitions if it is there already)."""
        _check_repetitions(repetitions)

        def change(plans: list[ExercisePlan]) -> list[ExercisePlan]:
            if any(p.exercise == exercise for p in plans):
                return [ExercisePlan(p.exercise, repetitions) if p.exercise == exercise else p
                        for p in plans]
            return plans + [ExercisePlan(exercise, repetitions)]

        return self._update(change)

    def remove(self, exercise: str) -> tuple[ExercisePlan, ...]:
        def change(plans: list[ExercisePlan]) -> list[ExercisePlan]:
            if not any(p.exercise == exercise for p in plans):
                raise ProgrammeError(self.path, f"{exercise} is not in the programme "
                                                f"({_names(plans)})")
            return [p for p in plans if p.exercise != exercise]

        return self._update(change)

    def order(self, exercises: Sequence[str]) -> tuple[ExercisePlan, ...]:
        """Put the programme's exercises in this order (each of them, once)."""
        def change(plans: list[ExercisePlan]) -> list[ExercisePlan]:
            by_name = {p.exercise: p for p in plans}
            if sorted(exercises) != sorted(by_name):
                raise ProgrammeError(self.path, f"give each exercise of the programme once "
                                                f"({_names(plans)}), not {' '.join(exercises)}")
            return [by_name[e] for e in exercises]

        return self._update(change)

    def _update(self, change: Callable[[list[ExercisePlan]], list[ExercisePlan]]
                ) -> tuple[ExercisePlan, ...]:
        with self._locked():
            plans = change(list(self.entries()))
            if not plans:
                raise ProgrammeError(self.path, "a programme needs at least one exercise")
            keep_previous(self.path)
            atomic_write_json(self.path, {"format": FORMAT, "version": VERSION, "exercises": [
                {"exercise": p.exercise, "repetitions": p.repetitions} for p in plans]})
        log.info("programme: %s", _names(plans))
        return tuple(plans)

    @contextmanager
    def _locked(self) -> Iterator[None]:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path.with_suffix(".lock"), "a") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(lock, fcntl.LOCK_UN)


def _parse(doc: object, path: Path) -> tuple[ExercisePlan, ...]:
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ProgrammeError(path, f"not a programme file (needs \"format\": \"{FORMAT}\")")
    if doc.get("version") != VERSION:
        raise ProgrammeError(path, f"unsupported version {doc.get('version')!r} (this "
                                   f"program reads {VERSION})", where="key 'version'")
    raw = doc.get("exercises")
    if not isinstance(raw, list) or not raw:
        raise ProgrammeError(path, "must be a non-empty list", where="key 'exercises'")
    plans = []
    for i, entry in enumerate(raw):
        where = f"exercises[{i}]"
        if not isinstance(entry, dict) or not isinstance(entry.get("exercise"), str):
            raise ProgrammeError(path, "must be {\"exercise\": name, \"repetitions\": n}",
                                 where=where)
        _check_repetitions(entry.get("repetitions"), path, f"{where}.repetitions")
        plans.append(ExercisePlan(entry["exercise"], entry["repetitions"]))
    return tuple(plans)


def _check_repetitions(n: object, path: Path | None = None, where: str | None = None) -> None:
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_REPETITIONS:
        raise ProgrammeError(path, f"repetitions must be a whole number from 1 to "
                                   f"{MAX_REPETITIONS}, not {n!r}", where=where)


def _names(plans: Sequence[ExercisePlan]) -> str:
    return ", ".join(f"{p.exercise} x{p.repetitions}" for p in plans) or "empty"
