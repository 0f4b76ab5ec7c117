"""How a person sits or stands, taken out of the pose: the trunk's posture at rest, and
that of an arm the exercise does not move.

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

An arm that moves keeps its place: its resting place (hands on the lap, here or there)
does not say where the arm goes when it is raised straight, so taking the arms' rest out
moved every later pose by the rest's own variation (KERAAL ELK, one person: detection AUC
0.96 -> 0.67, `scripts/compare_rest_variants.py`). An arm the exercise leaves still (the
other arm of a one-arm movement, ``still_arm_joints``) is posture like the trunk: how it
hangs differs between people (UI-PRMD: one person's still arm scored 4 % in every correct
execution) and only its moving during the exercise is a fault, so it is taken relative to
its rest too. The joints a model takes relative to their rest are the model's
(``ExerciseModel.rest_joints``): the same for its demos, its recordings and the live path.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from poppy_coach.analysis.features import FEATURE_JOINTS, JOINT_DIM, POSE_DIM
from poppy_coach.analysis.segmentation import START_MARGIN
from poppy_coach.skeleton.joints import BODY_PARTS, Joint

# The trunk's joints whose position moves with posture (SpineShoulder is the origin),
# shoulders included: how they are held (raised, drawn forward) is posture too. Without
# them, shoulder extension (UI-PRMD m08) was misordered more often (AUC 0.77 against 0.83,
# `scripts/compare_rest_variants.py`).
TRUNK_JOINTS: tuple[Joint, ...] = (Joint.SpineMid, Joint.Neck, Joint.ShoulderLeft,
                                   Joint.ShoulderRight)
# Each arm's joints below the shoulder (the shoulder is the trunk's, above), by body part.
ARM_PARTS: tuple[str, ...] = ("left_arm", "right_arm")
ARM_JOINTS: tuple[tuple[Joint, ...], ...] = tuple(
    tuple(j for j in BODY_PARTS[part] if j not in TRUNK_JOINTS) for part in ARM_PARTS)
# How far (spine lengths) an arm's joints go from where they start, in the demos' mean
# movement, for the arm to count as moved: three times the Kinect's noise (about 1 cm on a
# 20 cm spine, 0.05; the positions' covariance floor, ``model.DEFAULT_REG_COVAR``, is its
# square). `scripts/still_arms.py`: the other arm of UI-PRMD's one-arm movements reaches
# 0.03-0.08 (still), that of its shoulder extension 0.21-0.27 (some people swing it), the
# arms that move 1.2-4.1, every arm of KERAAL 3.1-3.8 and of KIMORE's experts 2.2-2.9.
STILL_ARM_RANGE = 3 * 0.05
# Half the start margin: the motion value lags the movement by about half its window, so
# the first half of the margin is still.
REST_FRAMES = START_MARGIN // 2


@lru_cache(maxsize=None)
def position_columns(joints: tuple[Joint, ...] = TRUNK_JOINTS) -> np.ndarray:
    """Columns of a flat pose holding ``joints``' positions (read-only: it is cached)."""
    columns = np.array([FEATURE_JOINTS.index(j) * JOINT_DIM + 4 + c
                        for j in joints for c in range(3)], dtype=int)
    columns.flags.writeable = False
    return columns


def arm_reaches(movements: list[np.ndarray]) -> list[float]:
    """Per arm of ``ARM_JOINTS``, how far (spine lengths) its joints go from where they
    start in the demos' mean movement (``movements``: (T_i, POSE_DIM) each, from their
    start), each demo laid on a common time line linearly: an arm that does not move needs
    no alignment, and one that moves goes far on any time line. (Demos swinging the arm
    opposite ways would cancel in the mean; none here do: `scripts/still_arms.py`.)"""
    steps = int(np.median([len(m) for m in movements]))
    line = np.linspace(0.0, 1.0, steps)
    reaches = []
    for arm in ARM_JOINTS:
        columns = position_columns(arm)
        mean = np.mean([np.stack([np.interp(line, np.linspace(0.0, 1.0, len(m)), m[:, c])
                                  for c in columns], axis=1) for m in movements], axis=0)
        joints = mean.reshape(steps, len(arm), 3)
        reaches.append(float(np.linalg.norm(joints - joints[:1], axis=2).max(axis=0).mean()))
    return reaches


def still_arm_joints(movements: list[np.ndarray]) -> tuple[Joint, ...]:
    """The joints of the arms the demos leave still (``arm_reaches`` below
    ``STILL_ARM_RANGE``)."""
    return tuple(j for arm, reach in zip(ARM_JOINTS, arm_reaches(movements))
                 if reach < STILL_ARM_RANGE for j in arm)


def rest_offset(movement: np.ndarray, joints: tuple[Joint, ...] = TRUNK_JOINTS
                ) -> np.ndarray:
    """(POSE_DIM,) what to subtract from every pose of a movement ((T, POSE_DIM) from its
    start): ``joints``' rest positions, zero elsewhere."""
    offset = np.zeros(POSE_DIM)
    columns = position_columns(joints)
    offset[columns] = np.median(np.asarray(movement)[:REST_FRAMES, columns], axis=0)
    return offset


def from_rest(poses: np.ndarray, start: int = 0,
              joints: tuple[Joint, ...] = TRUNK_JOINTS) -> np.ndarray:
    """``poses`` (T, POSE_DIM) with ``joints`` taken relative to their rest at ``start``."""
    return poses - rest_offset(poses[start:], joints)
