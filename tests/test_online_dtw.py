"""Online DTW: exact against a full DTW when the band covers the reference, follows a
time warp with a narrow band, and costs a fixed number of local distances per frame."""

import numpy as np
import pytest

from poppy_coach.analysis.online_dtw import OnlineDTW


def euclidean(reference):
    def cost(frame, lo, hi):
        return np.linalg.norm(reference[lo:hi] - frame, axis=-1)
    return cost


def full_dtw_columns(x, ref):
    """Plain symmetric2 DTW, every cell: the reference the online version must equal."""
    n, m = len(x), len(ref)
    d = np.linalg.norm(x[:, None] - ref[None], axis=-1)
    acc = np.full((n, m), np.inf)
    for i in range(n):
        for j in range(m):
            if i == 0 and j == 0:
                acc[i, j] = 2 * d[0, 0]
                continue
            best = np.inf
            if i > 0 and j > 0:
                best = min(best, acc[i - 1, j - 1] + 2 * d[i, j])
            if i > 0:
                best = min(best, acc[i - 1, j] + d[i, j])
            if j > 0:
                best = min(best, acc[i, j - 1] + d[i, j])
            acc[i, j] = best
    return acc


def curve(u):
    """A 3-D movement with a rise, a hold and a return, sampled at phases u in [0, 1]."""
    return np.stack([np.sin(np.pi * u), np.sin(2 * np.pi * u) * 0.5, u ** 2], axis=-1)


def test_equals_full_dtw_when_the_band_holds_the_whole_reference():
    rng = np.random.default_rng(0)
    ref = curve(np.linspace(0, 1, 30))
    x = curve(np.sort(rng.uniform(0, 1, 45))) + rng.normal(0, 0.02, (45, 3))
    acc = full_dtw_columns(x, ref)
    dtw = OnlineDTW(len(ref), euclidean(ref), width=len(ref))
    for i, frame in enumerate(x):
        dtw.push(frame)
        np.testing.assert_allclose(dtw._column, acc[i], rtol=1e-12)
        normalised = acc[i] / (i + np.arange(len(ref)) + 2)
        assert dtw.position == int(np.argmin(normalised))


def test_narrow_band_follows_a_time_warp():
    # The stream runs slow, then fast: its phase is a non-linear warp of the reference's.
    rng = np.random.default_rng(1)
    m = 120
    ref = curve(np.linspace(0, 1, m))
    phase = np.linspace(0, 1, 200) ** 1.6
    x = curve(phase) + rng.normal(0, 0.01, (200, 3))
    dtw = OnlineDTW(m, euclidean(ref), width=20)
    positions = np.array([dtw.push(f) for f in x])
    truth = phase * (m - 1)
    # The end of the movement is found and the position error stays within the band.
    assert positions[-1] >= m - 3
    assert np.median(np.abs(positions - truth)) < 4
    assert np.abs(positions - truth).max() < 20


def test_cost_per_frame_is_the_band_width_whatever_the_stream_length():
    calls = []
    ref = curve(np.linspace(0, 1, 100))
    base = euclidean(ref)

    def counting(frame, lo, hi):
        calls.append(hi - lo)
        return base(frame, lo, hi)

    dtw = OnlineDTW(len(ref), counting, width=16)
    for frame in curve(np.linspace(0, 1, 1000)):
        dtw.push(frame)
    assert set(calls) == {16}
    assert dtw._column.shape == (16,)


def test_reset_starts_again_at_the_first_reference_frame():
    ref = curve(np.linspace(0, 1, 50))
    dtw = OnlineDTW(len(ref), euclidean(ref), width=12)
    for frame in ref:
        dtw.push(frame)
    assert dtw.progress == pytest.approx(1.0)
    dtw.reset()
    assert dtw.push(ref[0]) == 0 and dtw.n_frames == 1


def test_rejects_a_reference_too_short():
    with pytest.raises(ValueError):
        OnlineDTW(1, euclidean(np.zeros((1, 3))))


def test_geodesic_cost_is_the_manifold_distance():
    from poppy_coach.analysis.features import pose_manifold
    from poppy_coach.analysis.online_dtw import geodesic_cost

    rng = np.random.default_rng(2)
    m = pose_manifold()
    q = rng.normal(size=(6, 11, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    poses = np.concatenate([q, rng.normal(size=(6, 11, 3))], axis=-1).reshape(6, -1)
    cost = geodesic_cost(m, poses[1:])
    np.testing.assert_allclose(cost(poses[0], 1, 4), m.dist(poses[0][None], poses[2:5]))
