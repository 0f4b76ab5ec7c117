"""Online DTW of a live stream against a fixed reference (the model's ideal movement).

In the style of Dixon's OLTW (2005): only a band of ``width`` reference frames around the
current best match is kept, and the band follows the stream; each new frame costs
``width`` local distances and one O(width) column update, whatever the stream's length.

Written by hand because no maintained library aligns one frame at a time with a custom
(geodesic) cost: dtaidistance and tslearn align whole sequences, dtaidistance falls back
to pure Python for a custom distance, fastdtw averages samples (invalid for quaternions).

Step pattern "symmetric2": a diagonal step weighs the local cost twice, a horizontal or a
vertical step once. Every path from (0, 0) to (i, j) then has total weight i + j + 2, so
dividing the accumulated cost by i + j + 2 compares cells of different j fairly (the
normalisation Dixon uses to choose the current position).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from poppy_coach.analysis.manifold import ProductManifold

# cost(frame, lo, hi) -> (hi - lo,) local distances of one frame to reference frames lo..hi-1.
Cost = Callable[[np.ndarray, int, int], np.ndarray]


class OnlineDTW:
    """Align frames pushed one by one to a reference of M frames, from its frame 0.

    Args:
        n_reference: M, the reference's length (e.g. the ideal movement's steps).
        cost: local distances of one frame to reference frames lo..hi-1 (geodesic, see
            ``geodesic_cost``).
        width: number of reference frames in the band (the cost per frame).
        lag: how many of them lie behind the current best match (the rest lie ahead: the
            movement goes forward).

    After each ``push``: ``position`` is the reference frame the stream is at now (the
    lowest normalised accumulated cost in the band), ``path_cost`` that cost (mean local
    distance along the best path).
    """

    def __init__(self, n_reference: int, cost: Cost, width: int = 40, lag: int | None = None):
        if n_reference < 2:
            raise ValueError(f"the reference needs at least 2 frames, got {n_reference}")
        if width < 2:
            raise ValueError(f"band width must be at least 2, got {width}")
        self.n_reference = int(n_reference)
        self.cost = cost
        self.width = min(int(width), self.n_reference)
        self.lag = self.width // 4 if lag is None else int(np.clip(lag, 0, self.width - 1))
        # Per push, what depends only on the band's width: the path weights' offsets
        # (i + j + 2 at reference frame j) and the previous column's buffer.
        self._steps = np.arange(self.n_reference) + 2
        self._prev = np.empty(self.width + 1)
        self._shifted = np.zeros(self.width)  # [0, cumsum[:-1]]: its 0 set once here
        self.reset()

    @property
    def progress(self) -> float:
        """Fraction of the reference reached, 0 at its first frame, 1 at its last."""
        return self.position / (self.n_reference - 1)

    def reset(self) -> None:
        """Start a new alignment at reference frame 0."""
        self.n_frames = 0
        self.position = 0
        self.path_cost = 0.0
        self._lo = 0
        self._column = np.empty(0)

    def push(self, frame: np.ndarray) -> int:
        """Add one stream frame; returns the reference frame it is aligned to."""
        m, w = self.n_reference, self.width
        lo = min(max(self.position - self.lag, self._lo), m - w)  # np.clip's, on ints
        local = np.asarray(self.cost(frame, lo, lo + w), dtype=float)
        if self.n_frames == 0:
            # First column: the path starts at (0, 0) and can only go up (vertical steps).
            column = np.cumsum(local) + local[0] if lo == 0 else np.full(w, np.inf)
        else:
            column = self._next_column(lo, local)
        self._lo, self._column = lo, column
        i = self.n_frames
        normalised = column / (i + self._steps[lo:lo + w])
        best = int(normalised.argmin())
        self.position = lo + best
        self.path_cost = float(normalised[best])
        self.n_frames += 1
        return self.position

    def _next_column(self, lo: int, local: np.ndarray) -> np.ndarray:
        """The band's column for a new frame, from the previous column (inf outside its band)."""
        w = self.width
        prev = self._prev  # prev[k] = previous column at reference frame lo + k - 1
        prev.fill(np.inf)
        plo, pcol = self._lo, self._column
        # Overlap of the previous band [plo, plo + w) with [lo - 1, lo + w).
        a, b = max(plo, lo - 1), min(plo + w, lo + w)
        if b > a:
            prev[a - lo + 1:b - lo + 1] = pcol[a - plo:b - plo]
        horizontal = prev[1:]              # from (i-1, j): weight 1
        diagonal = prev[:-1] + local       # from (i-1, j-1): weight 2 (one here, one below)
        entry = np.minimum(horizontal, diagonal)
        # Vertical steps inside the column, D[j] = local[j] + min(entry[j], D[j-1]), as a
        # min-plus prefix scan: D[j] = C[j] + min_{k <= j} (entry[k] - C[k-1]), C = cumsum.
        c = np.add.accumulate(local)  # np.cumsum's
        shifted = self._shifted
        shifted[1:] = c[:-1]
        entry -= shifted
        return c + np.minimum.accumulate(entry)


def geodesic_cost(manifold: ProductManifold, reference: np.ndarray) -> Cost:
    """Local cost: geodesic distance on ``manifold`` (anything with ``dist(x, y)`` that
    broadcasts, e.g. the pose ProductManifold) to the frames of ``reference`` (M, ambient).
    The live assessor uses the faster equivalent ``frame_geometry.PoseDistances.row``."""
    reference = np.asarray(reference, dtype=float)

    def cost(frame: np.ndarray, lo: int, hi: int) -> np.ndarray:
        return manifold.dist(np.asarray(frame, dtype=float)[None, :], reference[lo:hi])

    return cost
