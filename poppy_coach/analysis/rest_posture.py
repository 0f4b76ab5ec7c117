"""How a person sits or stands, taken out of the pose: the trunk's posture at rest.

People hold their trunk differently: one sits leaning a little forward, another stands
with the neck ahead of the shoulders. That posture is there before the movement starts and
stays through it, and a model learned from other people reads it as an error of the whole
movement (UI-PRMD, leave one subject out: unseen people's correct executions misordered
against erroneous ones one time in five, docs/analysis.md). So the trunk joints' positions
are taken relative to their own rest: the median of the first ``REST_FRAMES`` frames of
the movement, which the start detection finds still (``segmentation.START_MARGIN`` frames
before the motion first crosses its threshold). A trunk that leans *during* the movement
(the compensation UI-PRMD's incorrect executions show, KERAAL's "body leaned to the side")
still moves away from its rest and still scores low.

Only the trunk and the shoulders: an arm's resting place (hands on the lap, here or
there) does not say where the arm goes when it is raised straight, so taking the arms'
rest out too moved every later pose by the rest's own variation (KERAAL ELK, one person:
detection AUC 0.96 -> 0.67, `scripts/compare_rest_variants.py`).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from poppy_coach.analysis.features import FEATURE_JOINTS, JOINT_DIM, POSE_DIM
from poppy_coach.analysis.segmentation import START_MARGIN
from poppy_coach.skeleton.joints import Joint

# The trunk's joints whose position moves with posture (SpineShoulder is the origin),
# shoulders included: how they are held (raised, drawn forward) is posture too. Without
# them, shoulder extension (UI-PRMD m08) was misordered more often (AUC 0.77 against 0.83,
# `scripts/compare_rest_variants.py`).
TRUNK_JOINTS: tuple[Joint, ...] = (Joint.SpineMid, Joint.Neck, Joint.ShoulderLeft,
                                   Joint.ShoulderRight)
# Half the start margin: the motion value lags the movement by about half its window, so
# the first half of the margin is still.
REST_FRAMES = START_MARGIN // 2


@lru_cache(maxsize=None)
def trunk_columns() -> np.ndarray:
    """Columns of a flat pose holding the trunk joints' positions."""
    return np.array([FEATURE_JOINTS.index(j) * JOINT_DIM + 4 + c
                     for j in TRUNK_JOINTS for c in range(3)])


def rest_offset(movement: np.ndarray) -> np.ndarray:
    """(POSE_DIM,) what to subtract from every pose of a movement ((T, POSE_DIM) from its
    start): the trunk joints' rest positions, zero elsewhere."""
    offset = np.zeros(POSE_DIM)
    columns = trunk_columns()
    offset[columns] = np.median(np.asarray(movement)[:REST_FRAMES, columns], axis=0)
    return offset


def from_rest(poses: np.ndarray, start: int = 0) -> np.ndarray:
    """``poses`` (T, POSE_DIM) with the trunk taken relative to its rest at ``start``."""
    return poses - rest_offset(poses[start:])
