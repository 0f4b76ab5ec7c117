"""The pieces of learning that ``ExerciseModel.fit_report`` puts together: the demos on one
time line (``DemoAligner``: DTW to a medoid demo), a GMM and its GMR on them (``fit_core``),
and the calibration's folds of held-out demos (``calibration_folds``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from poppy_coach.analysis import dtw
from poppy_coach.analysis.features import pose_manifold, time_pose_manifold, with_time
from poppy_coach.analysis.gmm import RiemannianGMM
from poppy_coach.analysis.gmr import gmr
from poppy_coach.analysis.scoring import CoreFit, Scored

MEDOID_CANDIDATES = 8  # demos tried as the common time line (those of most typical length)
MAX_FOLDS = 5  # calibration folds: held-out subjects (or recordings) grouped into at most 5
MAX_EM_POINTS = 2000  # (t, pose) points EM sees at most: the demos' steps, evenly thinned


@dataclass
class FitReport:
    """By-products of a fit: ``loo[k]`` the k-th demo scored by the model of its calibration
    fold ``fold_of[k]`` (``fold_cores[f]``, fitted without fold f's demos), and on its
    positions only in ``loo_positions[k]``; ``loo_features[k]`` its classifier features; the
    erroneous recordings' classifier features and labels (by the full model)."""

    loo: list[Scored]
    loo_positions: list[Scored]
    fold_cores: list[CoreFit]
    fold_of: list[int]
    loo_features: list[np.ndarray]
    error_features: list[np.ndarray]
    error_labels: list[str]

    @property
    def loo_cores(self) -> list[CoreFit]:
        """The fit that scored each demo (that of its fold)."""
        return [self.fold_cores[f] for f in self.fold_of]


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


def fit_core(aligner: DemoAligner, members: list[int], n_components: int | None,
              regularisation: tuple[float, float],
              init: RiemannianGMM | None = None) -> CoreFit:
    """The GMM and GMR of the demos ``members``; ``init``: a GMM to warm-start EM from (the
    model of all demos, for a calibration fold that leaves a few out; its number of
    components is kept, ``n_components`` then unused); ``regularisation``: the covariance
    floors (positions and time, orientations)."""
    points, times = aligner.warp(members)
    if init is not None:
        k = init.n_components_
    else:
        k = None if n_components is None else min(n_components, len(points))
    reg_covar, reg_covar_sphere = regularisation
    gmm = RiemannianGMM(n_components=k, reg_covar=reg_covar, reg_covar_sphere=reg_covar_sphere
                        ).fit(points, time_pose_manifold(), init)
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
