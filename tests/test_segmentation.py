"""Motion value, threshold from data, key frames, both segmentations, start detection."""

from pathlib import Path

import numpy as np
import pytest

from poppy_coach.analysis import segmentation as S
from poppy_coach.analysis.features import pose_manifold, recording_features
from poppy_coach.recordings import read_recording

DATA = Path(__file__).parent / "data" / "keraal"


@pytest.fixture(scope="module")
def poses():
    return recording_features(read_recording(DATA / "G3-CTK-C-0.txt.gz"))


def test_batched_motion_value_equals_the_one_window_function(poses):
    m = pose_manifold()
    values = S.motion_values(poses, m, 10)
    assert values.shape == (len(poses),)
    for t in (3, 9, 60, len(poses) - 1):
        lo = max(0, t - 9)
        assert values[t] == pytest.approx(S.motion_value(poses[lo:t + 1], m), abs=1e-6)


def test_still_sequence_has_zero_motion(poses):
    still = np.repeat(poses[:1], 30, axis=0)
    assert np.allclose(S.motion_values(still, pose_manifold(), 10), 0.0, atol=1e-7)


def test_otsu_splits_two_groups():
    rng = np.random.default_rng(1)
    values = np.concatenate([rng.normal(0.1, 0.02, 300), rng.normal(1.0, 0.1, 200)])
    assert 0.2 < S.otsu_threshold(values) < 0.8


def test_segments_tile_the_sequence_and_transitions_are_above_threshold(poses):
    values = S.motion_values(poses, pose_manifold(), 10)
    threshold = S.otsu_threshold(values)
    both = S.segments(values, threshold, S.TRANSITIONS_AND_HOLDS)
    assert both[0].start == 0 and both[-1].end == len(poses)
    assert all(a.end == b.start for a, b in zip(both[:-1], both[1:]))
    assert {s.kind for s in both} == {"transition", "hold"}
    moves = S.segments(values, threshold, S.TRANSITIONS)
    assert moves == [s for s in both if s.kind == "transition"]
    for s in moves:
        assert (values[s.start:s.end] > threshold).all()


def test_start_is_ten_frames_before_the_first_crossing(poses):
    m = pose_manifold()
    still = np.repeat(poses[:1], 40, axis=0)
    values = S.motion_values(np.concatenate([still, poses]), m, 10)
    threshold = S.otsu_threshold(S.motion_values(poses, m, 10))
    first_up = int(np.flatnonzero(values > threshold)[0])
    assert first_up >= 40
    assert S.start_frame(values, threshold) == first_up - S.START_MARGIN
    assert S.start_frame(np.zeros(20), 1.0) == 0


def test_segments_shorter_than_the_window_are_merged():
    values = np.array([0] * 20 + [1] * 3 + [0] * 20 + [1] * 15 + [0] * 2 + [1] * 10 + [0] * 20,
                      dtype=float)
    segs = S.segments(values, 0.5, S.TRANSITIONS_AND_HOLDS, min_length=5)
    assert [(s.start, s.end, s.kind) for s in segs] == [(0, 43, "hold"), (43, 70, "transition"),
                                                        (70, 90, "hold")]
    assert len(S.segments(values, 0.5, S.TRANSITIONS_AND_HOLDS)) == 7
