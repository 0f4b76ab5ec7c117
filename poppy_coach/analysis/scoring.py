"""Scoring a pose sequence against one fit of the model (its GMM and ideal movement).

Align the sequence to the ideal movement (open-end DTW: the execution may stop before the
end of the movement), give each frame the time of its ideal pose, take the GMM
log-likelihood of (t, pose) per frame at each level (all joints, or the marginal over one
body part's joints). The scoring unit is the pair (frame, ideal step) of the alignment path,
not the frame: a frame stretched over a long part of the ideal movement counts for each of
its steps, a run of extra frames piled on one step for each frame, and each ideal step never
reached counts as one pair scoring 0 % (``calibration.Calibration.percent``). The per-frame
function ``frame_log_likelihood`` takes one frame as well as a sequence.

Motion agreement (``motion_agreement``) tells another movement from a poor execution of this
one, which the log-likelihood cannot: both score low.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from poppy_coach.analysis import dtw
from poppy_coach.analysis.features import (BODY_PART_NAMES, FEATURE_JOINTS, body_part_factors,
                                           pose_manifold, position_factors, time_pose_manifold,
                                           with_time)
from poppy_coach.analysis.gmm import RiemannianGMM
from poppy_coach.analysis.manifold import ProductManifold
from poppy_coach.skeleton.joints import BODY_PARTS

LEVELS: tuple[str, ...] = ("global",) + BODY_PART_NAMES

# Below this, less than a quarter (0.5^2) of the execution's motion follows the ideal
# movement: it is another movement, not a poor execution of this one. Measured on KERAAL
# (`pytest -s -q tests/test_model.py -k another_exercise` prints it): each exercise's
# correct and erroneous recordings agree with their own model at 0.62-0.94, with the two
# other exercises' models at -0.06 to 0.44.
MIN_MOTION_AGREEMENT = 0.5


def level_factors(level: str, positions_only: bool = False) -> tuple[int, ...] | None:
    """Factors of the time-pose manifold scored at a level (None: all of them); with
    ``positions_only``, time and the level's joint positions."""
    if positions_only:
        return position_factors(FEATURE_JOINTS if level == "global" else BODY_PARTS[level])
    return None if level == "global" else body_part_factors(level)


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


def motion_agreement(poses: np.ndarray, ideal_means: np.ndarray,
                     path: np.ndarray) -> float:
    """Correlation of an execution's joint positions with the ideal movement's, pair by pair
    along their alignment ``path`` (both centred on their mean over the path): 1 when the
    execution moves as the ideal movement does, whatever its amplitude (an arm raised too
    little still agrees), about 0 for a movement that has nothing in common with it. The
    log-likelihood cannot tell these apart: a wrong exercise and a poor execution both
    score low."""
    columns = _position_manifold()[1]
    x = poses[path[:, 0]][:, columns]
    y = ideal_means[path[:, 1]][:, columns]
    x, y = x - x.mean(axis=0), y - y.mean(axis=0)
    norm = np.sqrt(np.sum(x * x) * np.sum(y * y))
    return float(np.sum(x * y) / norm) if norm > 0 else 0.0


@lru_cache(maxsize=None)
def _position_manifold() -> tuple[ProductManifold, np.ndarray]:
    """(sub-manifold, ambient columns) of the joint positions in a pose: the part of a pose
    every source measures."""
    manifold, columns, _ = pose_manifold().sub_manifold(position_factors(with_time=False))
    return manifold, columns


def score_poses(core: CoreFit, poses: np.ndarray, start: int, band: float,
                positions_only: bool = False) -> Scored:
    """The frames ``poses[start:]`` aligned to ``core``'s ideal movement (DTW band ``band``)
    and scored at every level; with ``positions_only``, on the joint positions alone."""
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
