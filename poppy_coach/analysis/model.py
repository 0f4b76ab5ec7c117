"""The model of one exercise, learned from expert recordings (KERAAL, IRC 2018), and its file.

Learning (``ExerciseModel.fit``):
 1. pose features of each demonstration (``features``), trimmed to start ``START_MARGIN``
    frames before the motion value first crosses its threshold (Otsu on the demos), the
    trunk taken relative to its posture at rest (``rest_posture``; so is every recording
    scored, from its own start);
 2. DTW alignment of every demonstration to the medoid one (geodesic cost, band): the demos
    share one time line t in [0, 1];
 3. a Riemannian GMM over (t, pose) on R x (S^3 x R^3)^11 (``gmm``);
 4. GMR: the ideal movement, the mean pose and its covariance at each time step
    (``ideal_times``, ``ideal_means``, ``ideal_covariances``);
 5. calibration of log-likelihood -> percent from leave-one-out scores, and the score of
    the worst held-out demo, above which no error is reported (``Calibration``);
 6. the key frames of the ideal movement for both segmentations (``segments``);
 7. the error classifier on tangent-space deviations (``classifier``), when erroneous
    recordings are given.

Scoring a pose sequence: align it to the ideal movement (open-end DTW: the execution may
stop before the end of the movement), give each frame the time of its ideal pose, take the
GMM log-likelihood of (t, pose) per frame (all joints, or the marginal over one body part's
joints). The scoring unit is the pair (frame, ideal step) of the alignment path, not the
frame: a frame stretched over a long part of the ideal movement counts for each of its
steps, a run of extra frames piled on one step for each frame, and each ideal step never
reached counts as one pair scoring 0 %; so a recording's percent is the share of the whole
ideal movement done as well as the experts (``Calibration.percent``). The per-frame functions
(``frame_log_likelihood``, ``deviation``) take one frame as well as a sequence.

File: one ``.npz`` per exercise (``save``/``load``), no pickle: numeric arrays plus a
``metadata`` array holding UTF-8 JSON (format name, version, exercise, labels, shapes).
Loading checks all of it and raises ``ModelError`` naming the file and the key at fault.
"""

from __future__ import annotations

import io
import json
import logging
import zipfile
import zlib
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from poppy_coach.analysis import dtw, segmentation
from poppy_coach.analysis.classifier import CORRECT, ErrorClassifier, make_label
from poppy_coach.analysis.features import (BODY_PART_NAMES, FEATURE_JOINTS, POSE_DIM,
                                           body_part_factors, pose_manifold, position_factors,
                                           recording_features, time_pose_manifold, with_time)
from poppy_coach.analysis.gmm import RiemannianGMM
from poppy_coach.analysis.gmr import gmr
from poppy_coach.analysis.rest_posture import from_rest
from poppy_coach.analysis.skeleton import BODY_PARTS, Recording
from poppy_coach.errors import ModelError
from poppy_coach.fileio import atomic_write_bytes

MODEL_FORMAT = "poppy-coach-exercise-model"
# 4: the trunk relative to its rest posture (``rest_posture``); 3: calibration folds by
# subject, motion agreement (another movement); 2: calibration over alignment pairs,
# open-end alignment.
MODEL_VERSION = 4
LEVELS: tuple[str, ...] = ("global",) + BODY_PART_NAMES
DEFAULT_COMPONENTS = 6
# Covariance regularisation, in the features' units (radians, spine lengths): about the
# Kinect's noise (1 cm on a 20 cm spine = 0.05; 0.05^2 = 2.5e-3), so that no direction of
# the pose space is trusted more precisely than the sensor can measure it.
DEFAULT_REG_COVAR = 2.5e-3
TAIL_QUANTILE = 0.05  # below the experts' 5th percentile frame, the score decays smoothly
DEFAULT_WINDOW_SECONDS = 0.5  # motion-value window W (10 frames of KERAAL's 20 Hz, 15 at 30 Hz)
log = logging.getLogger(__name__)


def level_factors(level: str, positions_only: bool = False) -> tuple[int, ...] | None:
    """Factors of the time-pose manifold scored at a level (None: all of them); with
    ``positions_only``, time and the level's joint positions."""
    if positions_only:
        return position_factors(FEATURE_JOINTS if level == "global" else BODY_PARTS[level])
    return None if level == "global" else body_part_factors(level)


@dataclass
class Calibration:
    """Log-likelihood -> percent, learned from held-out expert demonstrations.

    The unit is the pair (frame, ideal step) of the alignment path (``Scored.pair_scores``:
    the frame's log-likelihood at that step's time), so that every part of the ideal
    movement counts at least by its length in the experts' time (a frame matched to many
    steps counts for each) and every frame of the execution at least once. Each expert demo
    is scored by a model fitted without it (leave-one-out), exactly as any recording is;
    its pairs' log-likelihoods at each level form ``loo_pairs``: how an unseen correct
    execution scores. A pair scores 100 * min(1, 2 F), F being the fraction of those
    held-out expert pairs that scored lower: 100 % from the experts' median up, 10 % at
    their 5th percentile. Below it the score keeps falling, never reaching 0 (so that two
    poor executions are still told apart): 10 % / (1 + d / s), with d the distance below
    the 5th percentile and s the experts' own spread (median - 5th percentile): 5 % one
    spread below, 1 % nine spreads below. A recording or a segment scores the mean over its
    pairs and its ideal steps never reached (open-end alignment), which score 0: the share
    of the movement done as well as the experts. No constant in log-likelihood units is set
    by hand; only the experts' own scores are used.
    """

    loo_pairs: np.ndarray  # (n_pairs, len(LEVELS)) held-out expert pair log-likelihoods
    loo_scores: np.ndarray  # (n_demos, len(LEVELS)) their means per demo
    train_scores: np.ndarray  # (n_demos, len(LEVELS)) in-sample means per demo
    # Global percent of the worst held-out expert demo: an execution scoring at least this
    # is as good as an expert's, and gets no error advice (see assessment.recognise_error).
    pass_score: float = float("inf")
    # (len(LEVELS),) log-likelihood granted to every pair before it is compared with the
    # experts': zero when the experts are several people (their held-out scores already are
    # those of unseen people); for one person, ``ONE_PERSON_ALLOWANCE`` of their spread.
    allowance: np.ndarray | None = None

    def __post_init__(self) -> None:
        self._sorted = np.sort(np.asarray(self.loo_pairs, dtype=float), axis=0)
        self._q05, self._median = np.quantile(self._sorted, [TAIL_QUANTILE, 0.5], axis=0)
        if self.allowance is None:
            self.allowance = np.zeros(len(LEVELS))

    @property
    def spread(self) -> np.ndarray:
        """(len(LEVELS),) median - 5th percentile of the held-out pairs: their own scale."""
        return np.maximum(self._median - self._q05, 1e-9)

    def pair_percent(self, level: str, pair_scores: float | np.ndarray) -> np.ndarray:
        """Pair log-likelihood(s) at a level -> percent(s), same shape."""
        k = LEVELS.index(level)
        x = np.asarray(pair_scores, dtype=float) + self.allowance[k]
        fraction = np.searchsorted(self._sorted[:, k], x) / len(self._sorted)
        body = 100.0 * np.minimum(1.0, 2.0 * fraction)
        spread = self.spread[k]
        tail = 200.0 * TAIL_QUANTILE / (1.0 + np.maximum(self._q05[k] - x, 0.0) / spread)
        return np.where(x >= self._q05[k], np.maximum(body, 200.0 * TAIL_QUANTILE), tail)

    def percent(self, level: str, pair_scores: np.ndarray, missing: int = 0) -> float:
        """Log-likelihoods of the pairs of a movement (or segment) at a level (NaN: unknown,
        left out), and its number of ideal steps never reached (scoring 0) -> percent."""
        x = np.asarray(pair_scores, dtype=float)
        x = x[~np.isnan(x)]
        total = len(x) + missing
        return float(np.sum(self.pair_percent(level, x)) / total) if total > 0 else 0.0


@dataclass
class CoreFit:
    """What one GMM fit gives: used for the model and for its leave-one-out copies."""

    gmm: RiemannianGMM
    ideal_times: np.ndarray
    ideal_means: np.ndarray
    ideal_covariances: np.ndarray


@dataclass
class Scored:
    """One pose sequence scored against a model.

    Attributes:
        start: first frame used (start detection), in the sequence given.
        alignment: open-end DTW of the frames [start:] (x) to the ideal movement (y).
        ideal_index: (T',) ideal time step of each frame from ``start``.
        times: (T',) the time (0..1) of those steps.
        frame_scores: (T', len(LEVELS)) per-frame log-likelihoods.
        n_steps: number of steps of the ideal movement.
        positions_only: scored on the joint positions only (orientations derived).
    motion_agreement: how much the execution's motion follows the ideal movement's.
    The percent's unit (``Calibration``): ``pair_scores``, and ``missing`` steps.
    """

    start: int
    alignment: dtw.Alignment
    ideal_index: np.ndarray
    times: np.ndarray
    frame_scores: np.ndarray
    n_steps: int
    positions_only: bool = False
    motion_agreement: float = float("nan")  # see ``motion_agreement``

    @property
    def recognised(self) -> bool:
        """The execution follows the ideal movement's course at all (``motion_agreement``);
        False: another movement than this exercise."""
        return not self.motion_agreement < MIN_MOTION_AGREEMENT

    @property
    def pair_scores(self) -> np.ndarray:
        """(L, len(LEVELS)) log-likelihoods of the path's pairs (frame, ideal step): the
        frame's, scored at the time of the first step it is matched to (``ideal_index``)."""
        return self.frame_scores[self.alignment.path[:, 0]]

    @property
    def reached(self) -> int:
        """Ideal steps reached: 0 .. reached - 1 (the open-end path visits every one)."""
        return int(self.alignment.path[-1, 1]) + 1

    @property
    def missing(self) -> int:
        return self.n_steps - self.reached

    @property
    def coverage(self) -> float:
        """Share of the ideal movement's steps the execution reached."""
        return self.reached / self.n_steps

    @property
    def scores(self) -> np.ndarray:
        """(len(LEVELS),) mean pair log-likelihoods."""
        return self.pair_scores.mean(axis=0)


@dataclass
class FitReport:
    """By-products of a fit: ``loo[k]`` the k-th demo scored by the model of its calibration
    fold ``fold_of[k]`` (``fold_cores[f]``, fitted without fold f's demos),
    ``loo_features[k]`` its classifier features; the erroneous recordings' classifier
    features and labels (by the full model)."""

    loo: list[Scored]
    fold_cores: list[CoreFit]
    fold_of: list[int]
    loo_features: list[np.ndarray]
    error_features: list[np.ndarray]
    error_labels: list[str]

    @property
    def loo_cores(self) -> list[CoreFit]:
        """The fit that scored each demo (that of its fold)."""
        return [self.fold_cores[f] for f in self.fold_of]


def features(recording: Recording) -> np.ndarray:
    """(T, POSE_DIM) pose features of a recording (the model's feature function)."""
    return recording_features(recording)


MEDOID_CANDIDATES = 8  # demos tried as the common time line (those of most typical length)
MAX_FOLDS = 5  # calibration folds: held-out subjects (or recordings) grouped into at most 5
MAX_EM_POINTS = 2000  # (t, pose) points EM sees at most: the demos' steps, evenly thinned


class DemoAligner:
    """DTW alignments of demos to a few candidate references, each computed once per fit and
    reused by every calibration fold.

    The reference (the demos' common time line) is the candidate with the least total DTW
    cost to the demos of a fold: a medoid over at most ``MEDOID_CANDIDATES`` demos, the
    ones whose lengths are nearest the median, so the cost is linear in the number of demos
    (all-pairs DTW, then redone in every fold, made learning grow as N^2.4). A fold that
    holds out every candidate takes its own demo of most typical length."""

    def __init__(self, demos: list[np.ndarray], band: float):
        self.demos, self.band = demos, band
        self._alignments: dict[tuple[int, int], dtw.Alignment] = {}
        self.candidates = self._typical(list(range(len(demos))))[:MEDOID_CANDIDATES]

    def _typical(self, members: list[int]) -> list[int]:
        """``members`` ordered by how near their length is to the median length."""
        lengths = np.array([len(self.demos[i]) for i in members])
        order = np.argsort(np.abs(lengths - np.median(lengths)), kind="stable")
        return [members[k] for k in order]

    def _alignment(self, ref: int, i: int) -> dtw.Alignment:
        if (ref, i) not in self._alignments:
            self._alignments[ref, i] = dtw.align(self.demos[i], self.demos[ref],
                                                 pose_manifold(), self.band)
        return self._alignments[ref, i]

    def warp(self, members: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """(points (N, 1 + POSE_DIM), reference times (M,)): the demos ``members`` on the
        time line of their best candidate reference."""
        pool = [c for c in self.candidates if c in members] or self._typical(members)[:1]
        ref = min(pool, key=lambda c: sum(self._alignment(c, i).cost for i in members))
        n_steps = len(self.demos[ref])
        times = np.linspace(0.0, 1.0, n_steps)
        points = np.concatenate([
            with_time(times, self.demos[i][self._alignment(ref, i).index_of_y(n_steps)])
            for i in members])
        # EM's cost grows with its points: beyond MAX_EM_POINTS, evenly spaced ones of the
        # demos laid end to end (each demo keeps its share, spread over its steps, and the
        # demos' kept steps fall at different offsets, so every part of the movement stays).
        if len(points) > MAX_EM_POINTS:
            points = points[np.linspace(0, len(points) - 1, MAX_EM_POINTS).round().astype(int)]
        return points, times


def _fit_core(aligner: DemoAligner, members: list[int], n_components: int | None,
              reg_covar: float, init: RiemannianGMM | None = None) -> CoreFit:
    """The GMM and GMR of the demos ``members``; ``init``: a GMM to warm-start EM from (the
    model of all demos, for a calibration fold that leaves a few out)."""
    points, times = aligner.warp(members)
    k = None if n_components is None else min(n_components, len(points))
    if init is not None:
        k = init.n_components_
    gmm = RiemannianGMM(n_components=k, reg_covar=reg_covar).fit(points, time_pose_manifold(),
                                                                 init)
    means, covariances = gmr(gmm, times)
    return CoreFit(gmm, times, means, covariances)


def calibration_folds(n: int, subjects: list[str] | None = None) -> list[list[int]]:
    """Groups of demo indices held out together for the calibration.

    With demos of several people: leave one subject out (subjects grouped round-robin into
    ``MAX_FOLDS`` folds when there are more), so that the held-out scores say how an unseen
    *person* scores; a held-out repetition of a person the model saw says how that person
    scores. With one person (or none given): the recordings, round-robin into at most
    ``MAX_FOLDS`` folds (leave-one-out up to five demos)."""
    if subjects is not None and len(set(subjects)) >= 2:
        people = sorted(set(subjects))
        k = min(len(people), MAX_FOLDS)
        fold_of_person = {p: i % k for i, p in enumerate(people)}
        return [[i for i, s in enumerate(subjects) if fold_of_person[s] == f] for f in range(k)]
    k = min(n, MAX_FOLDS)
    return [list(range(f, n, k)) for f in range(k)]


def frame_log_likelihood(gmm: RiemannianGMM, times: np.ndarray, poses: np.ndarray,
                         level: str = "global", positions_only: bool = False) -> np.ndarray:
    """log p(t, pose) of one frame ((), (POSE_DIM,)) or of frames ((T,), (T, POSE_DIM)),
    over all joints or marginally over one body part's (``level``); with
    ``positions_only``, marginally over time and the positions."""
    points = with_time(times, poses)
    factors = level_factors(level, positions_only)
    if factors is not None:
        points = points[..., time_pose_manifold().sub_manifold(factors)[1]]
    return gmm.score_samples(points, factors)


def deviation(poses: np.ndarray, ideal_poses: np.ndarray) -> np.ndarray:
    """Tangent-space deviation of pose(s) from the ideal pose(s) of their time step:
    Log_ideal(pose), (..., 66). One frame or a sequence."""
    return pose_manifold().log(poses, ideal_poses)


# Below this, less than a quarter (0.5^2) of the execution's motion follows the ideal
# movement: it is another movement, not a poor execution of this one. Measured on KERAAL
# (`pytest -s -q tests/test_model.py -k another_exercise` prints it): each exercise's
# correct and erroneous recordings agree with their own model at 0.62-0.94, with the two
# other exercises' models at -0.06 to 0.44.
MIN_MOTION_AGREEMENT = 0.5


def motion_agreement(poses: np.ndarray, ideal_means: np.ndarray,
                     path: np.ndarray) -> float:
    """Correlation of an execution's joint positions with the ideal movement's, pair by pair
    along their alignment ``path`` (both centred on their mean over the path): 1 when the
    execution moves as the ideal movement does, whatever its amplitude (an arm raised too
    little still agrees), about 0 for a movement that has nothing in common with it. The
    log-likelihood cannot tell these apart: a wrong exercise and a poor execution both
    score low."""
    columns = _position_columns()
    x = poses[path[:, 0]][:, columns]
    y = ideal_means[path[:, 1]][:, columns]
    x, y = x - x.mean(axis=0), y - y.mean(axis=0)
    norm = np.sqrt(np.sum(x * x) * np.sum(y * y))
    return float(np.sum(x * y) / norm) if norm > 0 else 0.0


@lru_cache(maxsize=None)
def _position_manifold() -> tuple:
    """(sub-manifold, ambient columns) of the joint positions in a pose: the part of a pose
    every source measures."""
    manifold, columns, _ = pose_manifold().sub_manifold(position_factors(with_time=False))
    return manifold, columns


def _position_columns() -> np.ndarray:
    return _position_manifold()[1]


def _score(core: CoreFit, poses: np.ndarray, start: int, band: float,
           positions_only: bool = False) -> Scored:
    x = poses[start:]
    if positions_only:
        manifold, amb = _position_manifold()
        alignment = dtw.align(x[:, amb], core.ideal_means[:, amb], manifold, band,
                              open_end=True)
    else:
        alignment = dtw.align(x, core.ideal_means, pose_manifold(), band, open_end=True)
    j = alignment.index_of_x(len(x))
    t = core.ideal_times[j]
    frame = np.stack([frame_log_likelihood(core.gmm, t, x, lv, positions_only)
                      for lv in LEVELS], axis=1)
    return Scored(start, alignment, j, t, frame, len(core.ideal_times), positions_only,
                  motion_agreement(x, core.ideal_means, alignment.path))


def with_global_of_parts(percents: dict[str, float]) -> dict[str, float]:
    """{level: percent} with the global score set to the mean of the body parts' scores, so
    that the therapist reads one number the parts explain (never above them all, nor below
    them all). Each part is calibrated on its own marginal log-likelihood, so a part done as
    well as the experts scores high whatever the others did. Measured on UI-PRMD, leave one
    subject out (`scripts/compare_global_scores.py`; docs/analysis.md), this told unseen
    people's correct executions from erroneous ones better than the joint log-likelihood of
    all joints (detection AUC mean 0.81 against 0.77 over m07-m10) and better than the
    lowest part (0.73), whose correct scores also fell to 44-65 %. The joint log-likelihood
    (``LEVELS[0]``'s pairs) still scores the temporal segments."""
    out = dict(percents)
    out["global"] = float(np.mean([percents[p] for p in BODY_PART_NAMES]))
    return out


def level_percents(calibration: Calibration, scored: Scored) -> dict[str, float]:
    """{level: percent} of a scored sequence under a calibration (``with_global_of_parts``)."""
    return with_global_of_parts({lv: calibration.percent(lv, scored.pair_scores[:, k],
                                                         scored.missing)
                                 for k, lv in enumerate(LEVELS)})


# How much lower, in the experts' own spreads (``Calibration.spread``), a correct execution
# by someone else scores than a held-out repetition of the one person a model was learned
# from: the median over UI-PRMD's movements and people, printed by
# `poppy-coach cross-subject --one-person --index ../shared/data/uiprmd/index.csv`
# (docs/analysis.md). A model learned from one person grants it to every pair, so that its
# tolerance is that of a new person, not of the demonstrator repeating himself.
ONE_PERSON_ALLOWANCE = 2.3


def calibration_from(loo: list[Scored], train: np.ndarray | None = None,
                     allowance_spreads: float = 0.0) -> Calibration:
    """The calibration of held-out expert demos ``loo`` (each scored by a model fitted
    without it): their pairs, and the worst one's global percent as the pass score;
    ``allowance_spreads``: the between-person allowance, in spreads (one-person models)."""
    empty = np.zeros((0, len(LEVELS)))
    calibration = Calibration(np.concatenate([s.pair_scores for s in loo]),
                              np.array([s.scores for s in loo]),
                              empty if train is None else train)
    calibration.allowance = allowance_spreads * calibration.spread
    calibration.pass_score = min(level_percents(calibration, s)["global"] for s in loo)
    return calibration


CLASSIFIER_PHASES = 4  # the deviation is averaged over each quarter of the ideal movement


def _classifier_features(core: CoreFit, poses: np.ndarray, scored: Scored) -> np.ndarray:
    """A recording's summary for the classifier: its mean deviation from the ideal movement
    in each phase (equal parts of the ideal time line), so that an error of one phase (the
    left arm lifted while the right one is up) is not averaged away; (PHASES * 66,)."""
    x = poses[scored.start:]
    dev = deviation(x, core.ideal_means[scored.ideal_index])
    phase = np.minimum((scored.times * CLASSIFIER_PHASES).astype(int), CLASSIFIER_PHASES - 1)
    return np.concatenate([dev[phase == p].mean(axis=0) if (phase == p).any()
                           else np.zeros(dev.shape[1]) for p in range(CLASSIFIER_PHASES)])


@dataclass
class ExerciseModel:
    """A learned exercise. Public attributes (all a live assessor needs):

    exercise: exercise code (e.g. "CTK").
    gmm: RiemannianGMM over (t, pose) on ``time_pose_manifold()``; t in [0, 1].
    ideal_times: (M,) time of each ideal step, 0..1.
    ideal_means: (M, POSE_DIM) ideal pose at each step (GMR mean).
    ideal_covariances: (M, 66, 66) its covariance, in the tangent space at the mean.
    calibration: Calibration (log-likelihood -> percent per level).
    classifier: ErrorClassifier or None (no erroneous recordings given).
    motion_threshold: motion value separating still from moving (Otsu on the demos).
    window_seconds: motion-value window W, in seconds.
    segments: {strategy: [Segment]} key frames of the ideal movement, in ideal steps.
    band: DTW band (fraction of the longer sequence).
    meta: facts of the training (files, components, hyper-parameters), JSON-able.
    position_calibration: Calibration of the position-only scores, for recordings whose
        orientations were derived from positions (their twist about the bone is unknown).
    Feature function: ``features(recording)``; per frame ``pose_features``.
    """

    exercise: str
    gmm: RiemannianGMM
    ideal_times: np.ndarray
    ideal_means: np.ndarray
    ideal_covariances: np.ndarray
    calibration: Calibration
    classifier: ErrorClassifier | None
    motion_threshold: float
    window_seconds: float
    segments: dict[str, list[segmentation.Segment]]
    band: float = dtw.DEFAULT_BAND
    meta: dict = field(default_factory=dict)
    position_calibration: Calibration | None = None

    # -- learning -----------------------------------------------------------------------------

    @classmethod
    def fit(cls, exercise: str, correct: list[Recording],
            errors: list[tuple[Recording, str, str]] = (), **hyper) -> "ExerciseModel":
        """Learn from expert recordings ``correct`` (two at least, for the calibration) and,
        for the classifier, erroneous ones as (recording, error code, body part).
        Hyper-parameters: see ``fit_report``."""
        return cls.fit_report(exercise, correct, errors, **hyper)[0]

    @classmethod
    def fit_report(cls, exercise: str, correct: list[Recording],
                   errors: list[tuple[Recording, str, str]] = (),
                   n_components: int | None = DEFAULT_COMPONENTS,
                   reg_covar: float = DEFAULT_REG_COVAR,
                   window_seconds: float = DEFAULT_WINDOW_SECONDS,
                   band: float = dtw.DEFAULT_BAND,
                   subjects: list[str] | None = None,
                   allowance_spreads: float | None = None
                   ) -> tuple["ExerciseModel", "FitReport"]:
        """``fit``, also returning what the evaluation needs (held-out scores, features).

        n_components: GMM components (None: chosen by BIC, slower); reg_covar: covariance
        regularisation; window_seconds: motion-value window; band: DTW band; subjects: the
        person of each correct recording (None: one person), which sets the calibration's
        folds (``calibration_folds``); allowance_spreads: the calibration's between-person
        allowance (None: none for several people, ``ONE_PERSON_ALLOWANCE`` for one).
        """
        if len(correct) < 2:
            raise ValueError("at least two correct recordings are needed (calibration on "
                             "held-out demos)")
        if subjects is not None and len(subjects) != len(correct):
            raise ValueError(f"{len(subjects)} subjects for {len(correct)} correct recordings")
        demos = [features(r) for r in correct]
        values = [segmentation.motion_values(x, pose_manifold(), _window(window_seconds, r))
                  for x, r in zip(demos, correct)]
        threshold = segmentation.otsu_threshold(np.concatenate(values))
        starts = [segmentation.start_frame(v, threshold) for v in values]
        trimmed = [from_rest(x[s:]) for x, s in zip(demos, starts)]
        aligner = DemoAligner(trimmed, band)
        everyone = list(range(len(trimmed)))
        core = _fit_core(aligner, everyone, n_components, reg_covar)
        train = np.array([_score(core, x, 0, band).scores for x in trimmed])
        train_positions = np.array([_score(core, x, 0, band, True).scores for x in trimmed])
        folds = calibration_folds(len(trimmed), subjects)
        n_people = len(set(subjects)) if subjects is not None else 1
        if n_people < 2:
            # `learn` says it to the user; a therapist's own demonstrations always are.
            log.info("%s: all %d demonstrations are of one person: the calibration says how "
                     "that person scores, with the between-person allowance",
                     exercise, len(trimmed))
        loo: list = [None] * len(trimmed)
        loo_positions: list = [None] * len(trimmed)
        loo_features: list = [None] * len(trimmed)
        fold_of = [0] * len(trimmed)
        fold_cores = []
        for f, held in enumerate(folds):
            held_out = _fit_core(aligner, [i for i in everyone if i not in held],
                                 n_components, reg_covar, init=core.gmm)
            fold_cores.append(held_out)
            for k in held:
                loo[k], fold_of[k] = _score(held_out, trimmed[k], 0, band), f
                loo_positions[k] = _score(held_out, trimmed[k], 0, band, True)
                loo_features[k] = _classifier_features(held_out, trimmed[k], loo[k])
        allowance = allowance_spreads if allowance_spreads is not None else (
            0.0 if n_people >= 2 else ONE_PERSON_ALLOWANCE)
        calibration = calibration_from(loo, train, allowance)
        # The ideal movement is smoother than any recording (no sensor jitter), so its key
        # frames come from its own Otsu threshold.
        window = _window(window_seconds, correct[0])
        ideal_values = segmentation.motion_values(core.ideal_means, pose_manifold(), window)
        ideal_threshold = segmentation.otsu_threshold(ideal_values)
        segments = {s: segmentation.segments(ideal_values, ideal_threshold, s, window)
                    for s in segmentation.STRATEGIES}
        model = cls(exercise, core.gmm, core.ideal_times, core.ideal_means,
                    core.ideal_covariances, calibration, None, threshold, window_seconds,
                    segments, band,
                    meta={"n_components": int(core.gmm.n_components_), "reg_covar": reg_covar,
                          "correct": [r.source for r in correct],
                          "subjects": sorted(set(subjects)) if subjects else [],
                          "calibration": ("leave one subject out" if n_people >= 2
                                          else "held-out recordings of one person"),
                          "allowance_spreads": allowance,
                          "errors": [r.source for r, _, _ in errors]},
                    position_calibration=calibration_from(loo_positions, train_positions,
                                                          allowance))
        error_features = [model.classifier_features(r) for r, _, _ in errors]
        error_labels = [make_label(e, p) for _, e, p in errors]
        if errors:
            model.classifier = ErrorClassifier().fit(
                np.array(error_features + loo_features),
                error_labels + [CORRECT] * len(loo_features))
        log.debug("%s: %d components, held-out demo scores %s", exercise,
                  core.gmm.n_components_, np.round(calibration.loo_scores[:, 0], 1))
        return model, FitReport(loo, fold_cores, fold_of, loo_features, error_features,
                                error_labels)

    # -- scoring ------------------------------------------------------------------------------

    @property
    def core(self) -> CoreFit:
        return CoreFit(self.gmm, self.ideal_times, self.ideal_means, self.ideal_covariances)

    def start_frame(self, recording: Recording, poses: np.ndarray | None = None) -> int:
        """Start detection: ``START_MARGIN`` frames before the first threshold crossing."""
        poses = features(recording) if poses is None else poses
        window = _window(self.window_seconds, recording)
        # Only the first upward crossing matters: the motion values of a growing prefix, not
        # of the whole recording (most of an assess's time when it was). Each frame's window
        # is its own past, so a prefix has the same windows (values equal to the Karcher
        # iteration's tolerance: the batch iterates as long as its slowest window).
        n = 4 * window
        while True:
            values = segmentation.motion_values(poses[:n], pose_manifold(), window)
            if len(segmentation.crossings(values, self.motion_threshold)[0]) or n >= len(poses):
                break
            n *= 2
        start = segmentation.start_frame(values, self.motion_threshold)
        # A recording must keep enough frames to be aligned to the whole ideal movement.
        return min(start, max(0, len(poses) - len(self.ideal_times) // 4))

    def score(self, recording: Recording) -> tuple[np.ndarray, Scored]:
        """(poses, Scored) of a recording: start detection, alignment, log-likelihoods."""
        return self.score_with(self.core, recording)

    def score_with(self, core: CoreFit, recording: Recording) -> tuple[np.ndarray, Scored]:
        """``score`` with another fit's GMM and ideal movement (the evaluation's folds).
        A recording with derived orientations is scored on its positions only."""
        poses = features(recording)
        start = self.start_frame(recording, poses)
        poses = from_rest(poses, start)
        return poses, _score(core, poses, start, self.band, recording.orientations_derived)

    def calibration_for(self, scored: Scored) -> Calibration:
        """The calibration of the kind of scores (all factors, or positions only)."""
        return self.position_calibration if scored.positions_only else self.calibration

    def percent(self, scored: Scored) -> dict[str, float]:
        """A scored sequence -> {level: percent}, with the calibration of its kind."""
        return level_percents(self.calibration_for(scored), scored)

    def deviation_features(self, poses: np.ndarray, scored: Scored) -> np.ndarray:
        """The classifier's input for a scored pose sequence: its mean tangent deviation."""
        return _classifier_features(self.core, poses, scored)

    def classifier_features(self, recording: Recording) -> np.ndarray:
        return self.deviation_features(*self.score(recording))

    # -- file -----------------------------------------------------------------------------------

    def save(self, path: str | Path) -> None:
        """Write the model atomically as one .npz (no pickle)."""
        arrays = {f"gmm_{k}": v for k, v in self.gmm.to_arrays().items()}
        arrays.update(ideal_times=self.ideal_times, ideal_means=self.ideal_means,
                      ideal_covariances=self.ideal_covariances,
                      calibration_pairs=self.calibration.loo_pairs,
                      calibration_loo=self.calibration.loo_scores,
                      calibration_train=self.calibration.train_scores,
                      position_calibration_pairs=self.position_calibration.loo_pairs,
                      position_calibration_loo=self.position_calibration.loo_scores,
                      position_calibration_train=self.position_calibration.train_scores,
                      calibration_allowance=self.calibration.allowance,
                      position_calibration_allowance=self.position_calibration.allowance)
        meta = {"format": MODEL_FORMAT, "version": MODEL_VERSION, "exercise": self.exercise,
                "levels": list(LEVELS), "pose_dim": POSE_DIM,
                "pass_score": self.calibration.pass_score,
                "position_pass_score": self.position_calibration.pass_score,
                "motion_threshold": self.motion_threshold, "window_seconds": self.window_seconds,
                "band": self.band,
                "segments": {s: [[g.start, g.end, g.kind] for g in segs]
                             for s, segs in self.segments.items()},
                "classifier": None, "training": self.meta}
        if self.classifier is not None:
            clf_arrays, clf_meta = self.classifier.to_arrays()
            arrays.update({f"clf_{k}": v for k, v in clf_arrays.items()})
            meta["classifier"] = clf_meta
        arrays["metadata"] = np.frombuffer(json.dumps(meta).encode("utf-8"), dtype=np.uint8)
        buffer = io.BytesIO()
        np.savez_compressed(buffer, **arrays)
        atomic_write_bytes(path, buffer.getvalue())

    @classmethod
    def load(cls, path: str | Path, exercise: str | None = None) -> "ExerciseModel":
        """Read and check a model file; ``exercise``, when given, must match its exercise."""
        source = str(path)
        arrays = _read_npz(path, source)
        if "metadata" not in arrays:
            raise ModelError(source, "not a poppy-coach model (no metadata)")
        try:
            meta = json.loads(arrays["metadata"].tobytes().decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError):
            raise ModelError(source, "metadata is not JSON", where="key 'metadata'") from None
        if not isinstance(meta, dict) or meta.get("format") != MODEL_FORMAT:
            raise ModelError(source, f"not a {MODEL_FORMAT} file", where="key 'metadata'")
        if meta.get("version") != MODEL_VERSION:
            older = isinstance(meta.get("version"), int) and meta["version"] < MODEL_VERSION
            raise ModelError(source, f"model version {meta.get('version')!r} not supported "
                                     f"(this program reads version {MODEL_VERSION}"
                                     + ("; the file was made by an earlier poppy-coach, "
                                        "whose scores do not carry over" if older else "")
                                     + "): learn it again from its recordings with "
                                       "`poppy-coach learn`", where="key 'metadata'")
        _check_metadata(meta, source)
        if exercise is not None and meta.get("exercise") != exercise:
            raise ModelError(source, f"model of exercise {meta.get('exercise')!r}, "
                                     f"not {exercise!r}", where="key 'metadata'")
        try:
            return cls._from_parts(arrays, meta, source)
        except ModelError:
            raise
        except (KeyError, TypeError, ValueError, IndexError) as e:
            raise ModelError(source, f"inconsistent model: {e!r}") from None

    @classmethod
    def _from_parts(cls, arrays: dict[str, np.ndarray], meta: dict, source: str
                    ) -> "ExerciseModel":
        def get(key: str, shape: tuple) -> np.ndarray:
            if key not in arrays:
                raise ModelError(source, "missing array", where=f"key '{key}'")
            a = arrays[key]
            if not np.issubdtype(a.dtype, np.number) or a.shape != shape \
                    or not np.isfinite(a).all():
                raise ModelError(source, f"expected finite numbers of shape {shape}, got "
                                         f"{a.dtype} {a.shape}", where=f"key '{key}'")
            return a.astype(float)

        if meta.get("levels") != list(LEVELS) or meta.get("pose_dim") != POSE_DIM:
            raise ModelError(source, "pose layout differs from this program's",
                             where="key 'metadata'")
        try:
            gmm = RiemannianGMM.from_arrays({k[4:]: v for k, v in arrays.items()
                                             if k.startswith("gmm_")}, time_pose_manifold(),
                                            source)
        except ModelError as e:  # name the key as it is in the file
            raise ModelError(source, e.message, where=(e.where or "").replace(
                "key '", "key 'gmm_")) from None
        n_steps = arrays.get("ideal_times", np.zeros(0)).shape[0]
        tangent = pose_manifold().tangent_dim
        times = get("ideal_times", (n_steps,))
        means = get("ideal_means", (n_steps, POSE_DIM))
        covs = get("ideal_covariances", (n_steps, tangent, tangent))

        def calibration(prefix: str, pass_key: str) -> Calibration:
            n_demos = arrays.get(f"{prefix}_loo", np.zeros((0, 0))).shape[0]
            n_pairs = arrays.get(f"{prefix}_pairs", np.zeros((0, 0))).shape[0]
            if n_pairs == 0:
                raise ModelError(source, "no calibration pairs", where=f"key '{prefix}_pairs'")
            return Calibration(get(f"{prefix}_pairs", (n_pairs, len(LEVELS))),
                               get(f"{prefix}_loo", (n_demos, len(LEVELS))),
                               get(f"{prefix}_train", (n_demos, len(LEVELS))),
                               float(meta[pass_key]),
                               get(f"{prefix}_allowance", (len(LEVELS),)))
        classifier = None
        if meta.get("classifier") is not None:
            try:
                classifier = ErrorClassifier.from_arrays(
                    {k[4:]: v for k, v in arrays.items() if k.startswith("clf_")},
                    meta["classifier"])
            except (KeyError, ValueError) as e:
                raise ModelError(source, f"classifier: {e}", where="keys 'clf_*'") from None
        segments = {s: [segmentation.Segment(int(a), int(b), str(k)) for a, b, k in
                        meta["segments"][s]] for s in segmentation.STRATEGIES}
        return cls(str(meta["exercise"]), gmm, times, means, covs,
                   calibration("calibration", "pass_score"), classifier,
                   float(meta["motion_threshold"]), float(meta["window_seconds"]), segments,
                   float(meta["band"]), dict(meta.get("training") or {}),
                   calibration("position_calibration", "position_pass_score"))


MAX_ARRAY_BYTES = 256 * 2**20  # a model holds ~4 MB; a header promising more is corrupt
MAX_MODEL_BYTES = 512 * 2**20


def _read_npz(path: str | Path, source: str) -> dict[str, np.ndarray]:
    """The arrays of a model file, each header checked before its data is read, so that a
    corrupt or hostile file is refused by name and never allocates what it claims."""
    if not Path(path).is_file():
        raise ModelError(source, "no such file")
    if not zipfile.is_zipfile(path):
        raise ModelError(source, "not a model file (not an .npz archive)")
    arrays = {}
    try:
        with zipfile.ZipFile(path) as z:
            members = z.infolist()
            if sum(m.file_size for m in members) > MAX_MODEL_BYTES:
                raise ModelError(source, f"archive unpacks to more than "
                                         f"{MAX_MODEL_BYTES // 2**20} MiB")
            for member in members:
                key = member.filename.removesuffix(".npy")
                with z.open(member) as f:
                    version = np.lib.format.read_magic(f)
                    read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                                   else np.lib.format.read_array_header_2_0)
                    shape, fortran, dtype = read_header(f)
                    if dtype.hasobject:
                        raise ModelError(source, "object array (refused: no pickle)",
                                         where=f"key '{key}'")
                    nbytes = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
                    if nbytes > MAX_ARRAY_BYTES or nbytes > member.file_size:
                        raise ModelError(source, f"array header claims {nbytes} bytes, the "
                                                 f"file holds {member.file_size}",
                                         where=f"key '{key}'")
                    data = f.read(nbytes)
                if len(data) != nbytes:
                    raise ModelError(source, "array data cut short", where=f"key '{key}'")
                a = np.frombuffer(data, dtype=dtype)
                a = a.reshape(shape[::-1]).T if fortran else a.reshape(shape)
                arrays[key] = a.copy()
    except ModelError:
        raise
    except (OSError, ValueError, zipfile.BadZipFile, zlib.error, EOFError, KeyError) as e:
        raise ModelError(source, f"not a model file (unreadable npz: {e})") from None
    return arrays


def _check_metadata(meta: dict, source: str) -> None:
    """Ranges of the metadata's numbers: a value out of range is a corrupt file, named,
    not a model that misbehaves later."""
    checks = {
        "pass_score": lambda v: 0.0 <= v <= 100.0,
        "position_pass_score": lambda v: 0.0 <= v <= 100.0,
        "window_seconds": lambda v: 0.0 < v <= 10.0,
        "band": lambda v: 0.0 < v <= 1.0,
        "motion_threshold": lambda v: 0.0 <= v < 1e3,
    }
    for key, ok in checks.items():
        value = meta.get(key)
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not np.isfinite(value) or not ok(value):
            raise ModelError(source, f"metadata {key} = {value!r} is out of range",
                             where="key 'metadata'")


def _window(window_seconds: float, recording: Recording) -> int:
    return max(2, int(round(window_seconds * recording.frame_rate)))
