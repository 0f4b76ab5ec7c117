"""The model of one exercise, learned from expert recordings (KERAAL, IRC 2018).

``ExerciseModel`` is the entry point; each step's code is in its own module.

Learning (``ExerciseModel.fit``):
 1. pose features of each demonstration (``features``), trimmed to start ``START_MARGIN``
    frames before the motion value first crosses its threshold (Otsu on the demos), the
    trunk, and an arm the demos leave still, taken relative to their posture at rest
    (``rest_posture``; so is every recording scored, from its own start);
 2. DTW alignment of every demonstration to the medoid one (geodesic cost, band): the demos
    share one time line t in [0, 1] (``fitting.DemoAligner``);
 3. a Riemannian GMM over (t, pose) on R x (S^3 x R^3)^11 (``gmm``);
 4. GMR: the ideal movement, the mean pose and its covariance at each time step
    (``ideal_times``, ``ideal_means``, ``ideal_covariances``);
 5. calibration of log-likelihood -> percent from the scores of held-out demos (by subject,
    or by recording for one person: ``fitting.calibration_folds``), and the score of the
    worst held-out demo, above which no error is reported (``calibration``);
 6. the key frames of the ideal movement for both segmentations (``segments``);
 7. the error classifier on tangent-space deviations (``classifier``, its input from
    ``deviation``), when erroneous recordings are given.

Scoring a pose sequence (``scoring``): align it to the ideal movement (open-end DTW), give
each frame the time of its ideal pose, take the GMM log-likelihood of (t, pose) per frame
(all joints, or the marginal over one body part's joints). The unit is the pair (frame,
ideal step) of the alignment path, each ideal step never reached scoring 0 %: a recording's
percent is the share of the whole ideal movement done as well as the experts
(``calibration.Calibration.percent``).

File: one ``.npz`` per exercise, no pickle (``model_file``).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from poppy_coach.analysis import dtw, segmentation
from poppy_coach.analysis.calibration import (ONE_PERSON_ALLOWANCE, Calibration,
                                              calibration_from, level_percents)
from poppy_coach.analysis.classifier import CORRECT, ErrorClassifier, make_label
from poppy_coach.analysis.deviation import phase_deviations
from poppy_coach.analysis.features import pose_manifold, recording_features
from poppy_coach.analysis.fitting import DemoAligner, FitReport, calibration_folds, fit_core
from poppy_coach.analysis.gmm import RiemannianGMM
from poppy_coach.analysis.model_file import read_model, write_model
from poppy_coach.analysis.rest_posture import TRUNK_JOINTS, from_rest, still_arm_joints
from poppy_coach.analysis.scoring import CoreFit, Scored, score_poses
from poppy_coach.skeleton.joints import Joint
from poppy_coach.skeleton.recording import Recording

DEFAULT_COMPONENTS = 6
# Covariance regularisation, in the features' units (radians, spine lengths): about the
# Kinect's noise (1 cm on a 20 cm spine = 0.05; 0.05^2 = 2.5e-3), so that no direction of
# the pose space is trusted more precisely than the sensor can measure it.
DEFAULT_REG_COVAR = 2.5e-3
# The joint orientations' floor (S^3 tangent coordinates, radians^2; 0.4^2), so that they
# weigh less than the positions in the likelihood. Kinect v2 measures a bone's direction well
# (the canonical positions carry it) but estimates the twist about the bone poorly, and
# differently from one person to the next. `scripts/compare_orientation_floor.py`
# (docs/analysis.md): with the positions' floor, KIMORE's 19 other people ranked against the
# clinicians' scores at rho +0.32 / +0.38 / +0.41; with this one +0.37 / +0.58 / +0.55, wider
# floors (up to 10) within 0.06 of it; KERAAL's Table I AUCs unchanged, but from 0.64 up
# CTK's weakest demo scores within 0.2 points of its strongest error. The orientations stay
# in the model: GMR gives the ideal movement's, the error classifier reads their deviations.
DEFAULT_ORIENTATION_REG_COVAR = 0.16
DEFAULT_WINDOW_SECONDS = 0.5  # motion-value window W (10 frames of KERAAL's 20 Hz, 15 at 30 Hz)
log = logging.getLogger(__name__)


def features(recording: Recording) -> np.ndarray:
    """(T, POSE_DIM) pose features of a recording (the model's feature function)."""
    return recording_features(recording)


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
    rest_joints: the joints whose positions are taken relative to their rest posture
        (``rest_posture``): the trunk's, and those of an arm the demos leave still.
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
    rest_joints: tuple[Joint, ...] = TRUNK_JOINTS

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
                   orientation_reg_covar: float = DEFAULT_ORIENTATION_REG_COVAR,
                   window_seconds: float = DEFAULT_WINDOW_SECONDS,
                   band: float = dtw.DEFAULT_BAND,
                   subjects: list[str] | None = None,
                   allowance_spreads: float | None = None
                   ) -> tuple["ExerciseModel", "FitReport"]:
        """``fit``, also returning what the evaluation needs (held-out scores, features).

        n_components: GMM components (None: chosen by BIC, slower); reg_covar: covariance
        floor of time and the positions; orientation_reg_covar: the orientations'
        (``DEFAULT_ORIENTATION_REG_COVAR``); window_seconds: motion-value window; band: DTW
        band; subjects: the person of each correct recording (None: one person), which sets
        the calibration's folds (``calibration_folds``); allowance_spreads: the
        calibration's between-person allowance (None: none for several people,
        ``ONE_PERSON_ALLOWANCE`` for one).
        """
        if len(correct) < 2:
            raise ValueError("at least two correct recordings are needed (calibration on "
                             "held-out demos)")
        if subjects is not None and len(subjects) != len(correct):
            raise ValueError(f"{len(subjects)} subjects for {len(correct)} correct recordings")
        trimmed, threshold = demo_movements(correct, window_seconds)
        # Chosen on all the demos, so each calibration fold's held-out person took part in
        # the choice: a choice of joints, not a fit of numbers to them.
        rest_joints = TRUNK_JOINTS + still_arm_joints(trimmed)
        trimmed = [from_rest(x, 0, rest_joints) for x in trimmed]
        aligner = DemoAligner(trimmed, band)
        everyone = list(range(len(trimmed)))
        regularisation = (reg_covar, orientation_reg_covar)
        core = fit_core(aligner, everyone, n_components, regularisation)
        train = np.array([score_poses(core, x, 0, band).scores for x in trimmed])
        train_positions = np.array([score_poses(core, x, 0, band, True).scores for x in trimmed])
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
            held_out = fit_core(aligner, [i for i in everyone if i not in held],
                                n_components, regularisation, init=core.gmm)
            fold_cores.append(held_out)
            for k in held:
                loo[k], fold_of[k] = score_poses(held_out, trimmed[k], 0, band), f
                loo_positions[k] = score_poses(held_out, trimmed[k], 0, band, True)
                loo_features[k] = phase_deviations(held_out, trimmed[k], loo[k])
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
                          "orientation_reg_covar": orientation_reg_covar,
                          "correct": [r.source for r in correct],
                          "subjects": sorted(set(subjects)) if subjects else [],
                          "calibration": ("leave one subject out" if n_people >= 2
                                          else "held-out recordings of one person"),
                          "allowance_spreads": allowance,
                          "errors": [r.source for r, _, _ in errors]},
                    position_calibration=calibration_from(loo_positions, train_positions,
                                                          allowance),
                    rest_joints=rest_joints)
        error_features = [model.classifier_features(r) for r, _, _ in errors]
        error_labels = [make_label(e, p) for _, e, p in errors]
        if errors:
            model.classifier = ErrorClassifier().fit(
                np.array(error_features + loo_features),
                error_labels + [CORRECT] * len(loo_features))
        log.debug("%s: %d components, held-out demo scores %s", exercise,
                  core.gmm.n_components_, np.round(calibration.loo_scores[:, 0], 1))
        return model, FitReport(loo, loo_positions, fold_cores, fold_of, loo_features,
                                error_features, error_labels)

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
        poses = from_rest(poses, start, self.rest_joints)
        return poses, score_poses(core, poses, start, self.band, recording.orientations_derived)

    def calibration_for(self, scored: Scored) -> Calibration:
        """The calibration of the kind of scores (all factors, or positions only)."""
        return self.position_calibration if scored.positions_only else self.calibration

    def percent(self, scored: Scored) -> dict[str, float]:
        """A scored sequence -> {level: percent}, with the calibration of its kind."""
        return level_percents(self.calibration_for(scored), scored)

    def deviation_features(self, poses: np.ndarray, scored: Scored) -> np.ndarray:
        """The classifier's input for a scored pose sequence: its mean tangent deviation."""
        return phase_deviations(self.core, poses, scored)

    def classifier_features(self, recording: Recording) -> np.ndarray:
        return self.deviation_features(*self.score(recording))

    # -- file -----------------------------------------------------------------------------------

    def save(self, path: str | Path) -> None:
        """Write the model atomically as one .npz (``model_file``; no pickle)."""
        write_model(self, path)

    @classmethod
    def load(cls, path: str | Path, exercise: str | None = None) -> "ExerciseModel":
        """Read and check a model file; ``exercise``, when given, must match its exercise."""
        return cls(**read_model(path, exercise))


def demo_movements(correct: list[Recording], window_seconds: float = DEFAULT_WINDOW_SECONDS
                   ) -> tuple[list[np.ndarray], float]:
    """(each demo's poses from its detected start, the motion threshold): Otsu's split of
    the demos' motion values, each demo starting ``START_MARGIN`` frames before its first
    crossing."""
    demos = [features(r) for r in correct]
    values = [segmentation.motion_values(x, pose_manifold(), _window(window_seconds, r))
              for x, r in zip(demos, correct)]
    threshold = segmentation.otsu_threshold(np.concatenate(values))
    return ([x[segmentation.start_frame(v, threshold):] for x, v in zip(demos, values)],
            threshold)


def _window(window_seconds: float, recording: Recording) -> int:
    return max(2, int(round(window_seconds * recording.frame_rate)))
