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
from dataclasses import dataclass, field

import numpy as np

from poppy_coach.analysis.features import BODY_PART_NAMES
from poppy_coach.analysis.model import ExerciseModel
from poppy_coach.analysis.scoring import LEVELS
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


@dataclass(frozen=True)
class OnePersonShift:
    """A model learned from one person, ``subject``: how much lower other people's correct
    executions score than that person's held-out repetitions (median pair log-likelihood of
    each body part, in the calibration's spreads; the median over the parts)."""

    exercise: str
    subject: str
    spreads: float


def one_person_shifts(exercise: str, executions: list[Execution]) -> list[OnePersonShift]:
    """For each person with at least two correct executions, learn from them alone and
    measure the between-person shift (the measurement behind
    ``calibration.ONE_PERSON_ALLOWANCE``; the model is learned without any allowance)."""
    out = []
    for subject in sorted({e.subject for e in executions}):
        own = [e.recording for e in executions if e.correct and e.subject == subject]
        others = [e.recording for e in executions if e.correct and e.subject != subject]
        if len(own) < 2 or not others:
            continue
        model = ExerciseModel.fit(exercise, own, allowance_spreads=0.0)
        scored = [model.score(r)[1] for r in others]
        calibration = model.calibration_for(scored[0])
        unseen = np.concatenate([s.pair_scores for s in scored])
        # Per body part (the global score is their mean), then their median.
        parts = [LEVELS.index(p) for p in BODY_PART_NAMES]
        shift = (np.median(calibration.loo_pairs[:, parts], axis=0)
                 - np.median(unseen[:, parts], axis=0)) / calibration.spread[parts]
        out.append(OnePersonShift(exercise, subject, float(np.median(shift))))
        log.info("%s learned from %s alone: others' correct executions %.1f spreads lower",
                 exercise, subject, out[-1].spreads)
    return out
