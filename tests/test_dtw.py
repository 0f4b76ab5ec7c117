"""Banded DTW: the vectorised recurrence equals the textbook one; alignments on real data."""

from pathlib import Path

import numpy as np
import pytest

from poppy_coach.analysis import dtw
from poppy_coach.analysis.features import pose_manifold, recording_features
from poppy_coach.recordings import read_recording

DATA = Path(__file__).parent / "data" / "keraal"


def _textbook(cost, band, open_end=False):
    n, m = cost.shape
    lo, hi = dtw.band_limits(n, m, band, open_end)
    d = np.full((n, m), np.inf)
    for i in range(n):
        for j in range(lo[i], hi[i]):
            if i == 0 and j == 0:
                d[i, j] = cost[0, 0]
                continue
            d[i, j] = min(d[i - 1, j] + cost[i, j] if i else np.inf,
                          d[i - 1, j - 1] + cost[i, j] if i and j else np.inf,
                          d[i, j - 1] + cost[i, j] if j else np.inf)
    return d


@pytest.mark.parametrize("n,m,band", [(5, 7, 0.3), (30, 20, 0.2), (40, 40, 0.05), (10, 60, 0.1),
                                      (1, 5, 0.2), (7, 1, 0.2)])
def test_vectorised_recurrence_equals_textbook(n, m, band):
    cost = np.random.default_rng(n * m).random((n, m))
    d = dtw.accumulate(cost, band)
    assert np.allclose(d, _textbook(cost, band))
    lo, hi = dtw.band_limits(n, m, band)
    for i in range(n):  # infinite outside the band
        assert np.isinf(d[i, :lo[i]]).all() and np.isinf(d[i, hi[i]:]).all()
    path = dtw.backtrack(d)
    assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (n - 1, m - 1)
    assert (np.diff(path, axis=0) >= 0).all() and (np.diff(path, axis=0).sum(1) >= 1).all()
    assert cost[path[:, 0], path[:, 1]].sum() == pytest.approx(d[-1, -1])


@pytest.mark.parametrize("n,m,band", [(5, 7, 0.3), (30, 20, 0.2), (10, 60, 0.1), (7, 1, 0.2)])
def test_open_end_recurrence_equals_textbook(n, m, band):
    cost = np.random.default_rng(n + m).random((n, m))
    d = dtw.accumulate(cost, band, open_end=True)
    assert np.allclose(d, _textbook(cost, band, open_end=True))
    alignment = dtw.align_costs(cost, band, open_end=True)
    end = dtw.open_end_column(d)
    path = alignment.path
    assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (n - 1, end)
    assert cost[path[:, 0], path[:, 1]].sum() == pytest.approx(alignment.cost)
    assert alignment.cost == pytest.approx(d[-1, end])
    assert alignment.cost == pytest.approx(cost[alignment.path[:, 0], alignment.path[:, 1]].sum())


@pytest.fixture(scope="module")
def poses():
    return {name: recording_features(read_recording(DATA / f"G3-CTK-{name}.txt.gz"))
            for name in ("C-0", "C-1", "E1B1-0")}


def test_cost_matrix_is_the_geodesic_distance(poses):
    m = pose_manifold()
    a, b = poses["C-0"][::10], poses["E1B1-0"][::7]
    assert np.allclose(dtw.cost_matrix(a, b, m), m.dist(a[:, None], b[None]), atol=1e-6)


def test_a_sequence_aligns_to_itself_on_the_diagonal(poses):
    a = poses["C-0"]
    alignment = dtw.align(a, a, pose_manifold())
    assert alignment.cost == pytest.approx(0.0, abs=1e-5)
    assert (alignment.path[:, 0] == alignment.path[:, 1]).all()


def test_time_stretched_copy_is_recovered(poses):
    a = poses["C-0"]
    half = len(a) // 2
    slow = a[np.concatenate([np.repeat(np.arange(half), 2), np.arange(half, len(a))])]
    alignment = dtw.align(slow, a, pose_manifold(), band=0.4)
    assert alignment.cost == pytest.approx(0.0, abs=1e-5)
    assert np.allclose(slow[alignment.index_of_y(len(a))], a)


def test_correct_demos_are_closer_than_an_erroneous_one(poses):
    m = pose_manifold()
    same = dtw.align(poses["C-1"], poses["C-0"], m)
    other = dtw.align(poses["E1B1-0"], poses["C-0"], m)
    assert same.cost / len(same.path) < other.cost / len(other.path)


def test_open_end_stops_where_a_cut_execution_stops(poses):
    """A demo aligned to another: open-end goes (nearly) to the end when whole, stops about
    where the movement was cut (the closed-end alignment stretches the cut over all of it)."""
    m = pose_manifold()
    whole, ref = poses["C-1"], poses["C-0"]
    reached = [dtw.align(whole[:int(len(whole) * share)], ref, m, open_end=True).path[-1, 1]
               / (len(ref) - 1) for share in (1.0, 0.5, 0.25)]
    assert reached[0] > 0.8 and 0.3 < reached[1] < 0.7 and reached[2] < reached[1]
    assert dtw.align(whole[:len(whole) // 2], ref, m).path[-1, 1] == len(ref) - 1
