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
from dataclasses import dataclass, field, replace

import numpy as np

from poppy_coach.analysis.calibration import Calibration, level_percents
from poppy_coach.analysis.features import BODY_PART_NAMES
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

    def _values(self, correct: bool, subject: str | None = None) -> np.ndarray:
        return np.array([s.global_score for s in self.scores if s.correct == correct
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
        for e in executions:
            if e.subject != held_out:
                continue
            _, scored = model.score(e.recording)
            percent = model.percent(scored)
            result.scores.append(HeldOutScore(
                e.name, e.subject, e.correct, percent["global"],
                {p: percent[p] for p in BODY_PART_NAMES}, scored.coverage))
        log.info("%s without %s: correct %s, erroneous %s", exercise, held_out,
                 np.round(result._values(True, held_out), 0),
                 np.round(result._values(False, held_out), 0))
    return result


def one_person_judgements(exercise: str, executions: list[Execution],
                          allowance_spreads: float | None = None) -> MovementResult:
    """Learn from each person with at least two correct executions alone, as ``learn`` does
    for a therapist teaching alone (the one-person allowance, or ``allowance_spreads``), and
    score every other person's executions, correct and erroneous: how a one-person model
    judges people it never saw. Each score's ``subject`` is the person scored."""
    result = MovementResult(exercise)
    for teacher in sorted({e.subject for e in executions}):
        own = [e.recording for e in executions if e.correct and e.subject == teacher]
        if len(own) < 2:
            continue
        model = ExerciseModel.fit(exercise, own, allowance_spreads=allowance_spreads)
        for e in (e for e in executions if e.subject != teacher):
            _, scored = model.score(e.recording)
            percent = model.percent(scored)
            result.scores.append(HeldOutScore(
                e.name, e.subject, e.correct, percent["global"],
                {p: percent[p] for p in BODY_PART_NAMES}, scored.coverage))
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


def one_person_shifts(exercise: str, executions: list[Execution]) -> list[OnePersonShift]:
    """For each person with at least two correct executions, learn from them alone (without
    any allowance) and measure the between-person shift: the measurement behind
    ``calibration.ONE_PERSON_ALLOWANCE``."""
    out = []
    for subject in sorted({e.subject for e in executions}):
        own = [e.recording for e in executions if e.correct and e.subject == subject]
        others = [e.recording for e in executions if e.correct and e.subject != subject]
        if len(own) < 2 or not others:
            continue
        model, report = ExerciseModel.fit_report(exercise, own, allowance_spreads=0.0)
        scored = [model.score(r)[1] for r in others]
        calibration = model.calibration_for(scored[0])
        unseen = np.concatenate([s.pair_scores for s in scored])
        # Per body part (the global score is their mean), then their median.
        parts = [LEVELS.index(p) for p in BODY_PART_NAMES]
        shift = (np.median(calibration.loo_pairs[:, parts], axis=0)
                 - np.median(unseen[:, parts], axis=0)) / calibration.spread[parts]
        held_out = report.loo_positions if scored[0].positions_only else report.loo
        target = float(np.median([level_percents(calibration, s)["global"] for s in held_out]))
        out.append(OnePersonShift(exercise, subject, float(np.median(shift)),
                                  matching_allowance(calibration, scored, target),
                                  dict(zip(BODY_PART_NAMES, shift.tolist()))))
        log.info("%s learned from %s alone: others' correct executions %.1f spreads lower",
                 exercise, subject, out[-1].spreads)
    return out


def matching_allowance(calibration: Calibration, scored: list[Scored], target: float,
                       most: float = 30.0) -> float:
    """The allowance, in ``calibration``'s spreads, at which the median global score of
    ``scored`` is ``target`` (bisection: the scores grow with the allowance); ``most`` if
    even that leaves them below."""
    def median_at(spreads: float) -> float:
        shifted = replace(calibration, allowance=spreads * calibration.spread)
        return float(np.median([level_percents(shifted, s)["global"] for s in scored]))

    low, high = 0.0, most
    if median_at(low) >= target:
        return low
    if median_at(high) < target:
        return high
    while high - low > 0.01:
        middle = (low + high) / 2
        low, high = (middle, high) if median_at(middle) < target else (low, middle)
    return (low + high) / 2
