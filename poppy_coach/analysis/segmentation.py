"""Temporal segmentation of a movement (KERAAL, IRC 2018): motion value, key frames, start.

The motion value of frame t is the standard deviation of the geodesic distances of the poses
in the window of W frames ending at t to their Karcher mean: near zero while a posture is
held, large during a transition. The window ends at t (it is causal) so that a live assessor
computes the same value frame by frame; the value lags the movement by about W/2 frames.

Key frames are where the motion value crosses a threshold. The threshold is learned from data
(Otsu's split of the motion values of the expert demonstrations into "still" and "moving"),
never set by hand. Two segmentations, as in the paper:
  - ``TRANSITIONS``: the moving phases only (from an upward to the next downward crossing);
  - ``TRANSITIONS_AND_HOLDS``: every interval between consecutive key frames, so the holding
    postures between transitions are segments too.
The exercise starts ``START_MARGIN`` frames before the first upward crossing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from poppy_coach.analysis.manifold import ProductManifold

TRANSITIONS = "transitions"
TRANSITIONS_AND_HOLDS = "transitions_and_holds"
STRATEGIES = (TRANSITIONS, TRANSITIONS_AND_HOLDS)
START_MARGIN = 10  # frames before the first crossing (the paper's choice)
_KARCHER_STEPS = 10
_KARCHER_TOL = 1e-8


@dataclass(frozen=True)
class Segment:
    """Frames [start, end) of a sequence; ``kind`` is "transition" or "hold"."""

    start: int
    end: int
    kind: str


def motion_value(window: np.ndarray, manifold: ProductManifold) -> float:
    """(W, ambient) poses of one window -> std of their geodesic distances to their mean."""
    return float(_window_values(np.asarray(window, dtype=float)[None], manifold)[0])


def _window_values(windows: np.ndarray, manifold: ProductManifold) -> np.ndarray:
    """(K, W, ambient) -> (K,) motion values. The Karcher means of all windows iterate
    together (a batched ``manifold.karcher_mean`` on its log/exp), each from the window's
    middle pose: noisy hand quaternions can make the mean non-unique, and one fixed start
    makes the value the same frame by frame as on a whole sequence."""
    mean = windows[:, windows.shape[1] // 2]
    for _ in range(_KARCHER_STEPS):
        step = manifold.log(windows, mean[:, None, :]).mean(axis=1)
        mean = manifold.exp(step, mean)
        if np.max(np.sum(step ** 2, axis=-1)) < _KARCHER_TOL:
            break
    return np.std(manifold.dist(windows, mean[:, None, :]), axis=1)


def motion_values(poses: np.ndarray, manifold: ProductManifold, window: int) -> np.ndarray:
    """(T, ambient) poses -> (T,) motion value of each frame's trailing window.

    The first frames use the frames available so far (frame 0: zero).
    """
    poses = np.asarray(poses, dtype=float)
    n = len(poses)
    w = max(2, min(int(window), n))
    idx = np.arange(n - w + 1)[:, None] + np.arange(w)[None, :]
    values = np.zeros(n)
    values[w - 1:] = _window_values(poses[idx], manifold)
    for t in range(1, w - 1):
        values[t] = motion_value(poses[:t + 1], manifold)
    return values


def otsu_threshold(values: np.ndarray, bins: int = 128) -> float:
    """Threshold splitting ``values`` into two classes of least within-class variance.

    Otsu's method on a histogram; written here because the library that has it (scikit-image)
    is not otherwise a dependency and the method is ten lines.
    """
    values = np.asarray(values, dtype=float).ravel()
    hist, edges = np.histogram(values, bins=bins)
    centres = (edges[:-1] + edges[1:]) / 2
    w0 = np.cumsum(hist)[:-1].astype(float)
    w1 = w0[-1] + hist[-1] - w0
    s0 = np.cumsum(hist * centres)[:-1]
    m0 = s0 / np.maximum(w0, 1)
    m1 = (np.sum(hist * centres) - s0) / np.maximum(w1, 1)
    between = w0 * w1 * (m0 - m1) ** 2
    # Every split inside an empty gap is as good: take the middle of the best ones.
    best = np.flatnonzero(between >= between.max() * (1 - 1e-9))
    return float(np.mean(edges[1:-1][best]))


def crossings(values: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """Frames where ``values`` goes above (up) and below (down) ``threshold``."""
    above = np.asarray(values) > threshold
    change = np.flatnonzero(above[1:] != above[:-1]) + 1
    return change[above[change]], change[~above[change]]


def start_frame(values: np.ndarray, threshold: float, margin: int = START_MARGIN) -> int:
    """First frame of the exercise: ``margin`` frames before the first upward crossing."""
    up, _ = crossings(values, threshold)
    return max(0, int(up[0]) - margin) if len(up) else 0


def _runs(above: np.ndarray) -> list[tuple[int, int]]:
    bounds = np.concatenate([[0], np.flatnonzero(above[1:] != above[:-1]) + 1, [len(above)]])
    return list(zip(bounds[:-1].tolist(), bounds[1:].tolist()))


def _merge_short_runs(above: np.ndarray, min_length: int) -> np.ndarray:
    """Flip the shortest run shorter than ``min_length`` into its neighbours, until none is
    left (a run shorter than the motion window is below the motion value's resolution)."""
    above = above.copy()
    while True:
        runs = _runs(above)
        if len(runs) < 2:
            return above
        a, b = min(runs, key=lambda r: r[1] - r[0])
        if b - a >= min_length:
            return above
        above[a:b] = ~above[a]


def segments(values: np.ndarray, threshold: float, strategy: str,
             min_length: int = 1) -> list[Segment]:
    """Segments of a sequence from its motion values, by one of ``STRATEGIES``; segments
    shorter than ``min_length`` frames are merged into their neighbours."""
    if strategy not in STRATEGIES:
        raise ValueError(f"unknown segmentation strategy {strategy!r}")
    above = _merge_short_runs(np.asarray(values) > threshold, min_length)
    out = [Segment(a, b, "transition" if above[a] else "hold") for a, b in _runs(above)]
    if strategy == TRANSITIONS:
        out = [s for s in out if s.kind == "transition"]
    return out
