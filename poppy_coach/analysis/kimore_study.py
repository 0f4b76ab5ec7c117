"""KIMORE study: learn each exercise from the Expert subjects, score everyone else, and
relate the scores to the clinicians' total scores (TS_EsN, 0-50) by Spearman correlation.

KIMORE recordings hold about five repetitions each and no annotation of where they are, so
the experts' recordings are cut into repetitions before learning: all experts' poses of an
exercise are projected (tangent space at their Karcher mean) on their first principal
direction, a 1-D phase signal whose prominent minima separate the cycles
(``repetitions.split_cycles``). The direction and its sign come from the experts' pooled
data, so every subject is cut at the same phase of the movement.

Each other subject is then scored two ways:
  - offline: its recording cut the same way, each repetition assessed by the model
    (``model.score``), the subject's score the mean of its repetitions' global scores;
  - live: its whole recording streamed frame by frame through ``LiveAssessor``, which finds
    the repetitions itself; the subject's score the mean of the repetitions it ended and
    recognised as the exercise, those a session counts.

Pure computation: the caller reads the recordings (``poppy-coach kimore-study``).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import uniform_filter1d
from scipy.stats import spearmanr

from poppy_coach.analysis.features import pose_manifold, recording_features
from poppy_coach.analysis.live import LiveAssessor, RepetitionEnded
from poppy_coach.analysis.live_agreement import stream_recording
from poppy_coach.analysis.model import ExerciseModel
from poppy_coach.analysis.repetitions import split_cycles
from poppy_coach.skeleton.orientation import with_derived_orientations
from poppy_coach.skeleton.recording import Recording

log = logging.getLogger(__name__)

EXPERT = "Expert"
SMOOTH_SECONDS = 0.3  # moving average of the phase signal (sensor jitter)
MIN_CYCLE_SECONDS = 1.0  # no exercise repetition is shorter


@dataclass
class PhaseSignal:
    """Projection of poses on the experts' main direction of motion."""

    base: np.ndarray  # (POSE_DIM,) Karcher mean of the experts' poses
    offset: np.ndarray  # (66,) mean tangent vector at base
    direction: np.ndarray  # (66,) unit principal direction, sign fixed (see fit)

    @classmethod
    def fit(cls, expert_poses: list[np.ndarray]) -> "PhaseSignal":
        m = pose_manifold()
        pooled = np.concatenate(expert_poses)
        base = m.karcher_mean(pooled[::5])
        tangents = m.log(pooled, base)
        offset = tangents.mean(axis=0)
        direction = np.linalg.svd(tangents - offset, full_matrices=False)[2][0]
        signal = cls(base, offset, direction)
        # Sign: the experts' starting posture (their first frames) is on the low side, so
        # that cycles are cut in that posture.
        starts = np.concatenate([signal.raw(p[:10]) for p in expert_poses])
        if np.median(starts) > np.median(signal.raw(pooled)):
            signal.direction = -direction
        return signal

    def raw(self, poses: np.ndarray) -> np.ndarray:
        return (pose_manifold().log(poses, self.base) - self.offset) @ self.direction

    def __call__(self, poses: np.ndarray, frame_rate: float) -> np.ndarray:
        return uniform_filter1d(self.raw(poses), max(1, int(round(SMOOTH_SECONDS * frame_rate))))


def split_repetitions(recording: Recording, signal: PhaseSignal) -> list[Recording]:
    """The recording cut into cycles of the phase signal."""
    rate = recording.frame_rate
    s = signal(recording_features(recording), rate)
    return [recording.slice(a, b) for a, b in
            split_cycles(s, min_frames=int(MIN_CYCLE_SECONDS * rate)) if b - a >= 15]


@dataclass
class SubjectResult:
    subject: str
    group: str
    clinical: float  # TS_EsN
    offline: float  # mean global score of the repetitions cut offline
    live: float  # mean global score of the repetitions the live assessor found (NaN: none)
    offline_repetitions: int
    live_repetitions: int


@dataclass
class ExerciseResult:
    exercise: str
    expert_repetitions: int
    subjects: list[SubjectResult] = field(default_factory=list)

    def spearman(self, which: str) -> tuple[float, float, int]:
        """(rho, p-value, n) of the subjects' ``which`` ("offline"/"live") scores vs TS."""
        pairs = [(getattr(s, which), s.clinical) for s in self.subjects
                 if np.isfinite(getattr(s, which)) and np.isfinite(s.clinical)]
        if len(pairs) < 3:
            return float("nan"), float("nan"), len(pairs)
        x, y = np.array(pairs).T
        res = spearmanr(x, y)
        return float(res.statistic), float(res.pvalue), len(pairs)


def live_scores(model: ExerciseModel, recording: Recording) -> list[float]:
    """Global scores of the repetitions the live assessor finds in a whole recording (on
    positions only when its orientations are derived, as the coach does) and recognises as
    the exercise: the coach counts no other (it asks the patient to try again)."""
    assessor = LiveAssessor(model, positions_only=recording.orientations_derived)
    return [e.global_score for e in stream_recording(assessor, recording)
            if isinstance(e, RepetitionEnded) and e.recognised]


def middle(items: list, n: int) -> list:
    """The ``n`` middle items: the first and last cycles of a recording also hold getting
    into and out of the starting posture."""
    if len(items) <= n:
        return items
    a = (len(items) - n) // 2
    return items[a:a + n]


def study_exercise(exercise: str, recordings: dict[str, Recording], groups: dict[str, str],
                   clinical: dict[str, float], per_expert: int = 3,
                   positions_only: bool = False, live: bool = True,
                   **hyper) -> tuple[ExerciseResult, ExerciseModel]:
    """One exercise: ``recordings`` and ``groups`` by subject, ``clinical`` TS by subject;
    the model learns from ``per_expert`` middle repetitions of each expert. With
    ``positions_only``, the other subjects are scored on their joint positions only (their
    orientations derived, as from a camera), cut into the same repetitions; ``live``: also
    streamed through the live assessor (NaN otherwise); ``hyper``:
    ``ExerciseModel.fit_report``'s hyper-parameters."""
    experts = [s for s in recordings if groups[s] == EXPERT]
    if len(experts) < 2:
        raise ValueError(f"{exercise}: {len(experts)} Expert recordings, at least 2 needed")
    signal = PhaseSignal.fit([recording_features(recordings[s]) for s in experts])
    demos, who = [], []
    for s in experts:
        reps = middle(split_repetitions(recordings[s], signal), per_expert)
        demos += reps
        who += [s] * len(reps)
    # Calibrated leave one expert out: the held-out scores are those of a person unseen.
    model = ExerciseModel.fit(exercise, demos, subjects=who, **hyper)
    result = ExerciseResult(exercise, len(demos))
    for subject, recording in recordings.items():
        if groups[subject] == EXPERT:
            continue
        reps = split_repetitions(recording, signal)
        if positions_only:
            reps = [with_derived_orientations(r) for r in reps]
            recording = with_derived_orientations(recording)
        offline = [model.percent(model.score(r)[1])["global"] for r in reps]
        found = live_scores(model, recording) if live else []
        result.subjects.append(SubjectResult(
            subject, groups[subject], clinical.get(subject, float("nan")),
            float(np.mean(offline)) if offline else float("nan"),
            float(np.mean(found)) if found else float("nan"), len(reps), len(found)))
        log.info("%s %s: offline %.1f (%d reps), live %.1f (%d reps), TS %.1f", exercise,
                 subject, result.subjects[-1].offline, len(reps), result.subjects[-1].live,
                 len(found), result.subjects[-1].clinical)
    return result, model
