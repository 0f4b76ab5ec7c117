"""Tangent-space deviations from the ideal movement, and the error classifier's input.

A pose's deviation is Log_ideal(pose) at the ideal pose of its time step; the classifier
(``classifier``) reads a recording's mean deviation in each phase of the ideal movement.
"""

from __future__ import annotations

import numpy as np

from poppy_coach.analysis.features import pose_manifold
from poppy_coach.analysis.scoring import CoreFit, Scored

CLASSIFIER_PHASES = 4  # the deviation is averaged over each quarter of the ideal movement


def deviation(poses: np.ndarray, ideal_poses: np.ndarray) -> np.ndarray:
    """Tangent-space deviation of pose(s) from the ideal pose(s) of their time step:
    Log_ideal(pose), (..., 66). One frame or a sequence."""
    return pose_manifold().log(poses, ideal_poses)


def phase_deviations(core: CoreFit, poses: np.ndarray, scored: Scored) -> np.ndarray:
    """A recording's summary for the classifier: its mean deviation from the ideal movement
    in each phase (equal parts of the ideal time line), so that an error of one phase (the
    left arm lifted while the right one is up) is not averaged away; (PHASES * 66,)."""
    x = poses[scored.start:]
    dev = deviation(x, core.ideal_means[scored.ideal_index])
    phase = np.minimum((scored.times * CLASSIFIER_PHASES).astype(int), CLASSIFIER_PHASES - 1)
    return np.concatenate([dev[phase == p].mean(axis=0) if (phase == p).any()
                           else np.zeros(dev.shape[1]) for p in range(CLASSIFIER_PHASES)])
