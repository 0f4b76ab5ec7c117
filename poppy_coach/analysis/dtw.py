"""Dynamic time warping of pose sequences with a geodesic cost and a band.

Written here rather than taken from a library: the libraries fall short for poses on a
manifold. dtaidistance's fast C path takes only Euclidean vectors (a custom distance falls
back to pure Python), tslearn needs numba, fastdtw coarsens by averaging samples (invalid for
quaternions). Here the cost matrix comes from the manifold's geodesic distance (positions and
orientations), cells outside a Sakoe-Chiba band cost infinity (not a constant), and each row
of the recurrence is computed with numpy in one pass (the min-plus prefix trick below), so
aligning two 200-frame sequences takes milliseconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from poppy_coach.analysis.manifold import ProductManifold, Sphere3

DEFAULT_BAND = 0.25  # fraction of the longer sequence a frame may drift from the diagonal


@dataclass(frozen=True)
class Alignment:
    """Result of a DTW alignment of x (N frames) to y (M frames).

    Attributes:
        path: (L, 2) int pairs (i, j), monotone, from (0, 0) to (N-1, M-1), or to
            (N-1, J) with J <= M-1 for an open-end alignment.
        cost: total cost along the path (sum of the matched cells' costs).
    """

    path: np.ndarray
    cost: float

    def index_of_x(self, n_x: int) -> np.ndarray:
        """(N,) for each frame of x, the first frame of y it is matched to."""
        out = np.full(n_x, np.iinfo(int).max)
        np.minimum.at(out, self.path[:, 0], self.path[:, 1])
        return out

    def index_of_y(self, n_y: int) -> np.ndarray:
        """(M,) for each frame of y, the middle frame of x matched to it."""
        i, j = self.path[:, 0], self.path[:, 1]
        first = np.full(n_y, np.iinfo(int).max)
        last = np.full(n_y, -1)
        np.minimum.at(first, j, i)
        np.maximum.at(last, j, i)
        return (first + last) // 2


def cost_matrix(x: np.ndarray, y: np.ndarray, manifold: ProductManifold) -> np.ndarray:
    """(N, ambient), (M, ambient) -> (N, M) geodesic distances between all pairs.

    The same distance as ``manifold.dist`` (sqrt of the sum of squared factor distances),
    computed from Gram matrices instead of N x M Log maps (50 times faster): Euclidean
    factors from |a|^2 + |b|^2 - 2 a.b, each S^3 factor as the angle atan2(sqrt(1 - d^2), |d|)
    of the dot d (|d|: q ~ -q). The cancellation in 1 - d^2 costs ~1e-8 rad near zero,
    irrelevant to an alignment.
    """
    x = np.atleast_2d(np.asarray(x, dtype=float))
    y = np.atleast_2d(np.asarray(y, dtype=float))
    total = np.zeros((len(x), len(y)))
    for factor, sl in zip(manifold.factors, manifold.ambient_slices):
        a, b = x[:, sl], y[:, sl]
        if isinstance(factor, Sphere3):
            a = a / np.linalg.norm(a, axis=1, keepdims=True)
            b = b / np.linalg.norm(b, axis=1, keepdims=True)
            d = np.minimum(np.abs(a @ b.T), 1.0)
            total += np.arctan2(np.sqrt(1.0 - d * d), d) ** 2
        else:
            total += np.maximum(np.sum(a * a, 1)[:, None] + np.sum(b * b, 1)[None] - 2 * a @ b.T,
                                0.0)
    return np.sqrt(total)


def band_limits(n: int, m: int, band: float = DEFAULT_BAND, open_end: bool = False
                ) -> tuple[np.ndarray, np.ndarray]:
    """Columns [lo[i], hi[i]) allowed in row i: a band of half-width ``band * max(n, m)``
    around the diagonal from (0, 0) to (n-1, m-1); always wide enough to join the corners.
    With ``open_end`` x may lag the diagonal without limit (it may stop before the end of
    y: an incomplete execution), but still not run ahead of it by more than the band."""
    radius = max(1, int(np.ceil(band * max(n, m))))
    centre = np.arange(n) * (m - 1) / max(n - 1, 1)
    lo = np.clip(np.floor(centre - radius).astype(int), 0, m - 1)
    hi = np.clip(np.ceil(centre + radius).astype(int) + 1, 1, m)
    lo[0], hi[-1] = 0, m
    if open_end:
        lo[:] = 0
    # Monotone limits keep every row reachable from the previous one.
    return np.minimum.accumulate(lo[::-1])[::-1], np.maximum.accumulate(hi)


def accumulate(cost: np.ndarray, band: float = DEFAULT_BAND, open_end: bool = False
               ) -> np.ndarray:
    """(N, M) cost -> (N, M) accumulated cost D, infinite outside the band.

    D[i, j] = c[i, j] + min(D[i-1, j], D[i-1, j-1], D[i, j-1]). Within row i the dependency
    on D[i, j-1] is a min-plus prefix: with a[j] = c[i, j] + min(D[i-1, j], D[i-1, j-1]) and
    S the running sum of c[i, :], D[i, j] = min_k<=j (a[k] + S[j] - S[k]), that is
    S + minimum.accumulate(a - S): one vectorised pass per row. ``open_end``: the band of
    ``band_limits(..., open_end=True)``.
    """
    n, m = cost.shape
    lo, hi = band_limits(n, m, band, open_end)
    d = np.full((n, m), np.inf)
    prev = np.full(m + 1, np.inf)  # prev[j + 1] = D[i-1, j]; prev[0] = D[i-1, -1] = inf
    # Plain ints and ufunc methods in this loop, once per row: on such short rows numpy's
    # wrappers and slicing by numpy ints cost more than the arithmetic.
    for i, a_, b_ in zip(range(n), lo.tolist(), hi.tolist()):
        c = cost[i, a_:b_]
        a = c + np.minimum(prev[a_ + 1:b_ + 1], prev[a_:b_])
        if i == 0:
            a[0] = c[0]  # the path starts at (0, 0)
        s = np.add.accumulate(c)  # np.cumsum's
        d[i, a_:b_] = s + np.minimum.accumulate(a - s)
        prev[1:] = d[i]
    return d


def open_end_column(d: np.ndarray) -> int:
    """The column where an open-end path (``accumulate(..., open_end=True)``) leaves the last
    row: the least cost normalised by the lengths of the two sequences aligned,
    D[n-1, j] / (n + j + 1) (a path to (n-1, j) crosses at most n + j cells). Going on
    along y then pays only where y is matched clearly better than the path so far (below
    about half its mean cell cost, for a path near the diagonal): a part of the movement
    that is not in x, a held posture included, is not claimed for a slightly lower
    unnormalised cost per cell. (The mean cost per cell, or the symmetric pattern weighing
    diagonals twice, claimed most of the held posture of a KERAAL CTK demo cut to its first
    quarter.)"""
    n, m = d.shape
    return int(np.argmin(d[-1] / (n + np.arange(m) + 1)))


def backtrack(d: np.ndarray, end: int | None = None) -> np.ndarray:
    """(L, 2) optimal path through an accumulated cost matrix, from (0, 0) to the last row
    at column ``end`` (None: the last column)."""
    i, j = d.shape[0] - 1, d.shape[1] - 1 if end is None else int(end)
    rows = d.tolist()  # Python floats: a step's three comparisons cost less than one argmin
    path = [(i, j)]
    while i > 0 or j > 0:
        if i == 0:
            j -= 1
        elif j == 0:
            i -= 1
        else:
            # The first least of (diagonal, up, left), as argmin picks it (no NaN in d).
            diagonal, up, left = rows[i - 1][j - 1], rows[i - 1][j], rows[i][j - 1]
            if diagonal <= up and diagonal <= left:
                i, j = i - 1, j - 1
            elif up <= left:
                i -= 1
            else:
                j -= 1
        path.append((i, j))
    return np.array(path[::-1])


def align_costs(cost: np.ndarray, band: float = DEFAULT_BAND, open_end: bool = False
                ) -> Alignment:
    """DTW from a cost matrix (N, M). ``open_end``: the path may end at any column of the
    last row (``open_end_column``): x may cover only the beginning of y."""
    d = accumulate(cost, band, open_end)
    end = open_end_column(d) if open_end else d.shape[1] - 1
    return Alignment(backtrack(d, end), float(d[-1, end]))


def align(x: np.ndarray, y: np.ndarray, manifold: ProductManifold,
          band: float = DEFAULT_BAND, open_end: bool = False) -> Alignment:
    """Align pose sequence x (N, ambient) to y (M, ambient) on ``manifold`` (``open_end``:
    see ``align_costs``)."""
    return align_costs(cost_matrix(x, y, manifold), band, open_end)


def warp_to(x: np.ndarray, y: np.ndarray, manifold: ProductManifold,
            band: float = DEFAULT_BAND) -> np.ndarray:
    """x resampled on y's time line: (M, ambient), frame j = the x frame matched to y[j]."""
    alignment = align(x, y, manifold, band)
    return np.asarray(x)[alignment.index_of_y(len(y))]
