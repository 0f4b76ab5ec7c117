"""Leave-one-subject-out evaluation: how a model learned from some people judges another.

For each person in turn, a model is learned from the correct executions of everyone else
(calibrated leave-one-subject-out inside, as ``ExerciseModel.fit`` does when it is given
the subjects), then scores that person's correct and erroneous executions. The figures are
those a clinic would see on a new patient: the detection AUC (a correct execution scoring
above an erroneous one) and the scores of unseen people's correct executions.

Pure computation: the caller reads the recordings (``poppy-coach cross-subject``).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path

import numpy as np

from poppy_coach.analysis.calibration import ONE_PERSON_ALLOWANCE, Calibration, level_percents
from poppy_coach.analysis.features import BODY_PART_NAMES
from poppy_coach.analysis.fitting import FitReport
from poppy_coach.analysis.model import ExerciseModel
from poppy_coach.analysis.scoring import LEVELS, Scored
from poppy_coach.skeleton.recording import Recording

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Execution:
    """One recorded repetition of a movement by a known person."""

    name: str
    recording: Recording
    subject: str
    correct: bool


@dataclass(frozen=True)
class HeldOutScore:
    name: str
    subject: str
    correct: bool
    global_score: float
    body_parts: dict[str, float]
    coverage: float


def executions_of(items: list[tuple[dict, Recording]]) -> list[Execution]:
    """Index rows with their recordings (``cli.options.read_rows``) -> executions."""
    return [Execution(Path(row["file"]).name, recording, row["subject"],
                      row["label"] == "correct") for row, recording in items]


def held_out_score(execution: Execution, scored: Scored,
                   percent: Callable[[Scored], dict[str, float]]) -> HeldOutScore:
    """``execution`` scored (``scored``, turned into percents by ``percent``)."""
    levels = percent(scored)
    return HeldOutScore(execution.name, execution.subject, execution.correct,
                        levels["global"], {p: levels[p] for p in BODY_PART_NAMES},
                        scored.coverage)


def detection_auc(correct: np.ndarray, erroneous: np.ndarray) -> float:
    """P(a correct execution scores above an erroneous one), ties counting half."""
    c = np.asarray(correct, dtype=float)[:, None]
    e = np.asarray(erroneous, dtype=float)[None, :]
    return float(np.mean((c > e) + 0.5 * (c == e))) if c.size and e.size else float("nan")


@dataclass
class MovementResult:
    exercise: str
    scores: list[HeldOutScore] = field(default_factory=list)

    @property
    def subjects(self) -> list[str]:
        return sorted({s.subject for s in self.scores})

    def _values(self, correct: bool, subject: str | None = None,
                part: str | None = None) -> np.ndarray:
        return np.array([s.global_score if part is None else s.body_parts[part]
                         for s in self.scores if s.correct == correct
                         and (subject is None or s.subject == subject)])

    @property
    def auc(self) -> float:
        """Detection AUC over all held-out executions (each scored by a model that never
        saw its person)."""
        return detection_auc(self._values(True), self._values(False))

    @property
    def median_correct(self) -> float:
        return float(np.median(self._values(True)))

    @property
    def median_error(self) -> float:
        return float(np.median(self._values(False)))

    def part_auc(self, part: str) -> float:
        """Detection AUC of one body part's score alone, over all held-out executions."""
        return detection_auc(self._values(True, part=part), self._values(False, part=part))

    def subject_auc(self, subject: str) -> float:
        """AUC within one held-out person (their correct against their erroneous ones)."""
        return detection_auc(self._values(True, subject), self._values(False, subject))


def leave_one_subject_out(exercise: str, executions: list[Execution],
                          **hyper) -> MovementResult:
    """Score every execution by a model learned from the correct executions of the other
    people. ``hyper``: ``ExerciseModel.fit_report``'s hyper-parameters."""
    subjects = sorted({e.subject for e in executions})
    if len(subjects) < 3:
        raise ValueError(f"{exercise}: {len(subjects)} subjects; leaving one out needs at "
                         f"least three (two to learn and calibrate from, one to judge)")
    result = MovementResult(exercise)
    for held_out in subjects:
        train = [e for e in executions if e.correct and e.subject != held_out]
        model = ExerciseModel.fit(exercise, [e.recording for e in train],
                                  subjects=[e.subject for e in train], **hyper)
        result.scores += [held_out_score(e, model.score(e.recording)[1], model.percent)
                          for e in executions if e.subject == held_out]
        log.info("%s without %s: correct %s, erroneous %s", exercise, held_out,
                 np.round(result._values(True, held_out), 0),
                 np.round(result._values(False, held_out), 0))
    return result


@dataclass(frozen=True)
class OnePersonShift:
    """A model learned from one person, ``subject``: how much lower other people's correct
    executions score than that person's held-out repetitions (``spreads``: median pair
    log-likelihood of each body part, in the calibration's spreads, the median over the
    parts), and the allowance that would make their median global score that of the
    person's own held-out repetitions (``matching_spreads``, ``matching_allowance``)."""

    exercise: str
    subject: str
    spreads: float
    matching_spreads: float
    part_spreads: dict[str, float]  # the shift of each body part (``spreads``: their median)


@dataclass
class OnePersonStudy:
    """Models learned from one person each: their between-person shifts (the measurement
    behind ``calibration.ONE_PERSON_ALLOWANCE``) and how they judge the others (``judged``:
    every other person's executions, correct and erroneous, scored with the allowance, as
    ``learn`` does for a therapist teaching alone; each score's ``subject`` is the person
    scored)."""

    shifts: list[OnePersonShift]
    judged: MovementResult


def one_person_study(exercise: str, executions: list[Execution],
                     allowance_spreads: float | None = None) -> OnePersonStudy:
    """For each person with at least two correct executions, learn from them alone and
    score everyone else once: the shift is measured without any allowance, the judgement
    made with ``allowance_spreads`` (default ``ONE_PERSON_ALLOWANCE``, as ``learn``)."""
    allowance = ONE_PERSON_ALLOWANCE if allowance_spreads is None else allowance_spreads
    study = OnePersonStudy([], MovementResult(exercise))
    for subject in sorted({e.subject for e in executions}):
        own = [e.recording for e in executions if e.correct and e.subject == subject]
        others = [e for e in executions if e.subject != subject]
        if len(own) < 2 or not others:
            continue
        model, report = ExerciseModel.fit_report(exercise, own, allowance_spreads=0.0)
        scored = [model.score(e.recording)[1] for e in others]
        calibration = model.calibration_for(scored[0])
        # The allowance is the only difference between this model and ``learn``'s.
        allowed = replace(calibration, allowance=allowance * calibration.spread)
        study.judged.scores += [held_out_score(e, s, partial(level_percents, allowed))
                                for e, s in zip(others, scored)]
        correct = [s for e, s in zip(others, scored) if e.correct]
        if correct:
            study.shifts.append(_shift(exercise, subject, calibration, report, correct))
    return study


def _shift(exercise: str, subject: str, calibration: Calibration, report: FitReport,
           correct: list[Scored]) -> OnePersonShift:
    """The shift of the others' ``correct`` executions under a one-person model."""
    unseen = np.concatenate([s.pair_scores for s in correct])
    # Per body part (the global score is their mean), then their median.
    parts = [LEVELS.index(p) for p in BODY_PART_NAMES]
    shift = (np.median(calibration.loo_pairs[:, parts], axis=0)
             - np.median(unseen[:, parts], axis=0)) / calibration.spread[parts]
    held_out = report.loo_positions if correct[0].positions_only else report.loo
    target = float(np.median([level_percents(calibration, s)["global"] for s in held_out]))
    log.info("%s learned from %s alone: others' correct executions %.1f spreads lower",
             exercise, subject, float(np.median(shift)))
    return OnePersonShift(exercise, subject, float(np.median(shift)),
                          matching_allowance(calibration, correct, target),
                          dict(zip(BODY_PART_NAMES, shift.tolist())))


def matching_allowance(calibration: Calibration, scored: list[Scored], target: float,
                       most: float = 30.0) -> float:
    """The allowance, in ``calibration``'s spreads, at which the median global score of
    ``scored`` is ``target`` (bisection: the scores grow with the allowance); ``most`` if
    even that leaves them below."""
    from scipy.optimize import bisect

    def shortfall(spreads: float) -> float:
        shifted = replace(calibration, allowance=spreads * calibration.spread)
        return float(np.median([level_percents(shifted, s)["global"] for s in scored])) - target

    if shortfall(0.0) >= 0:
        return 0.0
    if shortfall(most) < 0:
        return most
    return bisect(shortfall, 0.0, most, xtol=0.01)
