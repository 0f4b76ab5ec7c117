"""Assessment of one recorded execution against an exercise model (the paper's multi-level
analysis): global score, body-part scores, temporal segments, recognised error and advice.

The recording is trimmed by start detection, aligned to the ideal movement by open-end DTW,
scored on the pairs (frame, ideal step) of the alignment (log-likelihood under the GMM,
calibrated to percent; ideal steps never reached score 0: ``calibration.Calibration``). Segments
are the key-frame segments of the ideal movement (both strategies), mapped onto the
recording's frames through the alignment (each frame in one segment), each scored on its
own pairs and steps; a segment the execution never reached scores 0 on an empty frame range
at the recording's end. ``to_json`` gives the schema documented in docs/analysis.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from poppy_coach.analysis.advice import AdviceBook, default_advice
from poppy_coach.analysis.classifier import CORRECT, UNKNOWN, split_label
from poppy_coach.analysis.features import BODY_PART_NAMES
from poppy_coach.analysis.model import ExerciseModel
from poppy_coach.analysis.scoring import LEVELS, Scored
from poppy_coach.analysis.segmentation import STRATEGIES
from poppy_coach.skeleton.recording import Recording

_GLOBAL = LEVELS.index("global")


@dataclass(frozen=True)
class SegmentScore:
    """Frames [start, end) of the recording, matched to one segment of the ideal movement
    (start == end: the execution stopped before it)."""

    start: int
    end: int
    score: float
    strategy: str
    kind: str


@dataclass(frozen=True)
class ErrorReport:
    """The recognised error. ``label`` "unknown" (low confidence) has no body part/advice."""

    label: str
    body_part: str | None
    confidence: float
    advice: str | None


@dataclass(frozen=True)
class Assessment:
    source: str
    exercise: str
    global_score: float
    body_parts: dict[str, float]
    segments: list[SegmentScore]
    error: ErrorReport | None
    start: int
    n_frames: int
    recognised: bool = True  # False: another movement than this exercise (no advice)
    motion_agreement: float = 1.0  # scoring.motion_agreement

    def to_json(self) -> dict:
        """A JSON-able dict (schema in docs/analysis.md)."""
        return {
            "file": self.source,
            "exercise": self.exercise,
            "global": round(self.global_score, 2),
            "body_parts": {p: round(v, 2) for p, v in self.body_parts.items()},
            "segments": [{"start": s.start, "end": s.end, "score": round(s.score, 2),
                          "strategy": s.strategy, "kind": s.kind} for s in self.segments],
            "error": None if self.error is None else {
                "label": self.error.label, "body_part": self.error.body_part,
                "confidence": round(self.error.confidence, 3), "advice": self.error.advice},
            "start": self.start,
            "frames": self.n_frames,
            "recognised": self.recognised,
            "motion_agreement": round(self.motion_agreement, 3),
        }


def segment_scores(model: ExerciseModel, scored: Scored) -> list[SegmentScore]:
    """Score each ideal-movement segment on the alignment's pairs in it and its steps never
    reached (scoring 0), over the recording frames aligned to it."""
    j = scored.alignment.path[:, 1]
    pairs = scored.pair_scores[:, _GLOBAL]
    calibration = model.calibration_for(scored)
    # A frame at a segment boundary is paired with steps on both sides: it belongs to the
    # segment of its first step (``ideal_index``, non-decreasing), so that the segments'
    # frame ranges follow each other without overlapping.
    step = np.asarray(scored.ideal_index)
    out = []
    for strategy in STRATEGIES:
        for seg in model.segments[strategy]:
            inside = (j >= seg.start) & (j < seg.end)
            missing = seg.end - max(seg.start, scored.reached)
            score = calibration.percent("global", pairs[inside], max(missing, 0))
            first, last = (int(np.searchsorted(step, b)) + scored.start
                           for b in (seg.start, seg.end))
            out.append(SegmentScore(first, last, score, strategy, seg.kind))
    return out


_OTHER_ARM = {"left_arm": "right_arm", "right_arm": "left_arm"}


def advice_matches_scores(body_part: str, percents: dict[str, float]) -> bool:
    """Advice on one arm agrees with the body-part scores the therapist reads: that arm
    scores no better than the other (on KERAAL the faulty arm scores lower in every
    single-arm error, docs/table1.md). Other body parts are not checked."""
    other = _OTHER_ARM.get(body_part)
    return other is None or percents[body_part] <= percents[other]


def label_the_scores_allow(label: str, percents: dict[str, float]) -> str:
    """The classifier's ``label``, or "unknown" when it names an error on an arm that
    ``percents`` contradict (``advice_matches_scores``)."""
    if label in (CORRECT, UNKNOWN) or advice_matches_scores(split_label(label)[1], percents):
        return label
    return UNKNOWN


def recognise_error(model: ExerciseModel, poses: np.ndarray, scored: Scored,
                    advice: AdviceBook, language: str,
                    percents: dict[str, float] | None = None) -> ErrorReport | None:
    """The classifier's verdict: None when it sees a correct execution, when the execution
    is another movement than the exercise (``Scored.recognised``), when the execution
    scores as well as the worst held-out expert demo (``calibration.pass_score``: no advice
    for an expert-like execution), when the model has no classifier, or when the recording
    was scored on positions only (derived orientations). An error on an arm that scores
    better than the other arm is "unknown" (``advice_matches_scores``): no advice that the
    scores contradict. ``percents``: the caller's ``model.percent(scored)``, if it has it
    already."""
    if model.classifier is None or scored.positions_only or not scored.recognised:
        # The classifier reads orientations too (none for derived ones), and knows only
        # this exercise's errors (none for another movement).
        return None
    if percents is None:
        percents = model.percent(scored)
    if percents["global"] >= model.calibration_for(scored).pass_score:
        return None
    prediction = model.classifier.predict(model.deviation_features(poses, scored))
    label = label_the_scores_allow(prediction.label, percents)
    if label == CORRECT:
        return None
    if label == UNKNOWN:
        return ErrorReport(UNKNOWN, None, prediction.confidence, None)
    error, part = split_label(label)
    return ErrorReport(error, part, prediction.confidence,
                       advice.sentence(model.exercise, error, part, language))


def assess(model: ExerciseModel, recording: Recording, language: str = "en",
           advice: AdviceBook | None = None) -> Assessment:
    """Assess one recording; ``advice`` defaults to the package's dictionary."""
    poses, scored = model.score(recording)
    percent = model.percent(scored)
    error = recognise_error(model, poses, scored, advice or default_advice(), language,
                            percent)
    return Assessment(recording.source, model.exercise, percent["global"],
                      {p: percent[p] for p in BODY_PART_NAMES}, segment_scores(model, scored),
                      error, scored.start, recording.n_frames, scored.recognised,
                      scored.motion_agreement)

