"""From a taught move to a coached exercise: the therapist's demonstrations and the learning.

After a move is taught (robot_adapter.CoachRobot.teach_stop saves it as a new exercise of
the library), the coach asks the therapist for demonstrations, one per window that its own
cues open ("go") and close ("thank you"); this module keeps them and learns from them:

- ``DemoWindow`` collects the frames of one window (its length from the exercise's own
  duration, in the frames' capture time, so a sped-up replay gives the same windows) and
  trims the still end (the therapist waiting for the robot's "thank you").
- ``Workshop`` saves each demonstration in the data directory (atomically; a discarded one
  is renamed, never deleted), and ``learn`` fits the model (``ExerciseModel.fit``), checks
  it by leave-one-out (each demo scored by the model of the others: a demo with a body
  part below ``unlike_below`` is one the robot would correct in a patient: not like the
  others, it is left out), saves it and adds the exercise to the programme. It takes
  seconds: the coach runs it in a thread.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from poppy_coach.analysis.features import BODY_PART_NAMES
from poppy_coach.errors import InputError
from poppy_coach.recordings import read_recording
from poppy_coach.recordings.native import write_recording
from poppy_coach.robot.moves import keep_previous
from poppy_coach.session.library import ExerciseLibrary
from poppy_coach.session.programme import Programme
from poppy_coach.skeleton.joints import UPPER_BODY
from poppy_coach.skeleton.recording import Recording

log = logging.getLogger(__name__)

DEMO_SUFFIX = ".jsonl"
MIN_DEMOS = 3  # the model's leave-one-out check needs two demos to score the third
MAX_DEMOS = 5
_UPPER = np.array([int(j) for j in UPPER_BODY])


class DemoWindow:
    """The frames of one demonstration, from the robot's "go" for ``seconds`` of capture
    time."""

    def __init__(self, seconds: float, source: str):
        self.seconds = seconds
        self.source = source
        self._t: list[float] = []
        self._p: list[np.ndarray] = []
        self._q: list[np.ndarray] = []
        self._s: list[np.ndarray] = []
        self.orientations_derived = False

    def push(self, t: float, positions: np.ndarray, orientations: np.ndarray,
             tracking: np.ndarray, orientations_derived: bool = False) -> bool:
        """Add a frame; True once the window is full (this frame not kept)."""
        if self._t and t <= self._t[-1]:
            return False  # a repeated or late frame
        if self._t and t - self._t[0] >= self.seconds:
            return True
        self._t.append(float(t))
        self._p.append(np.asarray(positions, dtype=float))
        self._q.append(np.asarray(orientations, dtype=float))
        self._s.append(np.asarray(tracking, dtype=np.uint8))
        self.orientations_derived = orientations_derived
        return False

    def recording(self) -> Recording:
        """The demonstration, its still end trimmed (raises InputError when too short)."""
        if len(self._t) < 10:
            raise InputError(self.source, f"only {len(self._t)} frames in the "
                                          f"demonstration window: the camera saw nobody")
        t = np.array(self._t)
        p = np.array(self._p)
        end = still_end(t, p)
        return Recording(t[:end] - t[0], p[:end], np.array(self._q[:end]),
                         np.array(self._s[:end]), self.source, self.orientations_derived,
                         {"window_seconds": self.seconds})


def still_end(times: np.ndarray, positions: np.ndarray, threshold: float = 0.05,
              margin: float = 0.5) -> int:
    """Frames to keep: up to ``margin`` s after the upper body last came within
    ``threshold`` metres (median joint) of its final posture and stayed there."""
    last = positions[-1, _UPPER]
    away = np.median(np.linalg.norm(positions[:, _UPPER] - last, axis=2), axis=1) > threshold
    if not away.any():
        return len(times)
    settled = int(len(away) - np.argmax(away[::-1]))  # first frame of the final stillness
    return int(np.searchsorted(times, times[min(settled, len(times) - 1)] + margin,
                               side="right"))


@dataclass
class Learned:
    """What learning from the demonstrations gave (the coach says it)."""
    exercise: str
    demos: int  # demonstrations recorded
    used: list[int] = field(default_factory=list)  # demo numbers (1-based) learned from
    unlike: list[int] = field(default_factory=list)  # demo numbers unlike the others
    scores: list[float] = field(default_factory=list)  # leave-one-out global score of each
    weakest: list[tuple[str, float]] = field(default_factory=list)  # ... its lowest part
    model: Path | None = None
    error: str = ""  # why nothing was learned, for the log
    seconds: float = 0.0  # the learning took (the leave-one-out check and the fit)

    @property
    def ok(self) -> bool:
        return self.model is not None


class Workshop:
    """Demonstrations and learning for the library's taught exercises.

    :param demos: demonstrations asked for (3 to 5).
    :param unlike_below: leave-one-out score (percent) of a body part under which a
        demonstration is not like the others (the coach's praise threshold: below it, a
        patient's body part is advised on a taught exercise).
    :param repetitions: of a learned exercise when it joins the programme.
    """

    def __init__(self, library: ExerciseLibrary, programme: Programme, *, demos: int = 4,
                 unlike_below: float = 80.0, repetitions: int = 3):
        if not MIN_DEMOS <= demos <= MAX_DEMOS:
            raise InputError(None, f"expert demonstrations: {demos}, not between "
                                   f"{MIN_DEMOS} and {MAX_DEMOS}")
        self.library = library
        self.programme = programme
        self.demos = demos
        self.unlike_below = unlike_below
        self.repetitions = repetitions

    def window_seconds(self, exercise_duration: float) -> float:
        """A demonstration window: the robot's own time for it, half as long again, and 3 s
        to get going (a person is slower than the robot; the still end is trimmed)."""
        return 1.5 * exercise_duration + 3.0

    def demo_path(self, exercise: str, number: int) -> Path:
        return self.library.demos_dir(exercise) / f"demo-{number}{DEMO_SUFFIX}"

    def save_demo(self, exercise: str, number: int, recording: Recording) -> Path:
        """Write demonstration ``number`` atomically (a previous one of that number is kept
        in previous/)."""
        path = self.demo_path(exercise, number)
        keep_previous(path)
        write_recording(path, recording)
        log.info("demonstration %d of %s saved: %s (%.1f s)", number, exercise, path,
                 recording.timestamps[-1])
        return path

    def discard_demo(self, exercise: str, number: int) -> None:
        """The therapist discarded it: renamed discarded-<n>, out of the learning."""
        path = self.demo_path(exercise, number)
        if path.exists():
            path.replace(path.with_name(f"discarded-{number}{DEMO_SUFFIX}"))

    def saved_demos(self, exercise: str) -> list[Recording]:
        """The demonstrations kept on disk, in order: the record of what the model was learned
        from (learning itself takes them from memory, as they come)."""
        paths = sorted(self.library.demos_dir(exercise).glob(f"demo-*{DEMO_SUFFIX}"),
                       key=lambda p: int(p.stem.split("-")[1]))
        return [read_recording(p) for p in paths]

    def learn(self, exercise: str, demos: list[Recording]) -> Learned:
        """Fit, check and save the model of ``exercise``; add it to the programme."""
        from poppy_coach.analysis.model import ExerciseModel

        result = Learned(exercise, len(demos))
        started = time.monotonic()
        if not self.library.is_taught(exercise):
            result.error = f"{exercise} is not an exercise taught on this robot"
            return result
        if len(demos) < MIN_DEMOS:
            result.error = f"{len(demos)} demonstrations, {MIN_DEMOS} needed"
            return result
        try:
            held_out = leave_one_out(exercise, demos)
            result.scores = [p["global"] for p in held_out]
            result.weakest = [min(((part, p[part]) for part in BODY_PART_NAMES),
                                  key=lambda item: item[1]) for p in held_out]
            result.unlike = [k + 1 for k, (_, s) in enumerate(result.weakest)
                             if s < self.unlike_below]
            result.used = [k + 1 for k in range(len(demos)) if k + 1 not in result.unlike]
            if len(result.used) < MIN_DEMOS:
                result.error = (f"demonstrations {result.unlike} unlike the others "
                                f"(leave-one-out scores {_rounded(result.scores)})")
                return result
            model = ExerciseModel.fit(exercise, [demos[k - 1] for k in result.used])
            path = self.library.taught_model_path(exercise)
            keep_previous(path)
            model.save(path)
            self.programme.add(exercise, self.repetitions)
        except (OSError, InputError, ValueError, np.linalg.LinAlgError) as e:
            log.error("learning %s failed: %s", exercise, e)
            result.error = str(e)
            return result
        result.model = path
        result.seconds = time.monotonic() - started
        log.info("learned %s from demonstrations %s in %.1f s (leave-one-out scores %s); "
                 "model %s", exercise, result.used, result.seconds, _rounded(result.scores),
                 path)
        return result


def leave_one_out(exercise: str, demos: list[Recording]) -> list[dict[str, float]]:
    """Each demo's scores (percent: global and per body part) under the model learned from
    the others."""
    from poppy_coach.analysis.model import ExerciseModel

    scores = []
    for k, demo in enumerate(demos):
        model = ExerciseModel.fit(exercise, demos[:k] + demos[k + 1:])
        scores.append({level: float(v)
                       for level, v in model.percent(model.score(demo)[1]).items()})
    return scores


def _rounded(scores: list[float]) -> list[int]:
    return [round(s) for s in scores]
