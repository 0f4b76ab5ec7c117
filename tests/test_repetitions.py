"""Repetition finding: the online motion value equals the batch one on real data; the online
finder counts rest-separated and back-to-back repetitions; the offline cycle splitter."""

import numpy as np
import pytest

from poppy_coach.analysis.features import pose_manifold, recording_features
from poppy_coach.analysis.repetitions import OnlineMotionValue, RepetitionFinder, split_cycles
from poppy_coach.analysis.segmentation import motion_values
from poppy_coach.paths import SHARED_DATA_DIR

KERAAL = SHARED_DATA_DIR / "keraal" / "kinect"
needs_keraal = pytest.mark.skipif(not KERAAL.is_dir(), reason=f"no KERAAL data in {KERAAL}")


@needs_keraal
@pytest.mark.parametrize("name", ["CTK/G3-CTK-C-0.txt", "ELK/G3-ELK-E1B1-1.txt",
                                  "RTK/G3-RTK-E1B2-2.txt"])
def test_online_motion_value_equals_the_batch_one(name):
    from poppy_coach.recordings import read_recording

    poses = recording_features(read_recording(KERAAL / name))
    manifold = pose_manifold()
    batch = motion_values(poses, manifold, window=10)
    online = OnlineMotionValue(manifold, window=10, dim=poses.shape[1])
    values = np.array([online.push(p) for p in poses])
    # Equal up to where each Karcher iteration stops (the batch one stops for all windows
    # at once, when the slowest has converged).
    np.testing.assert_allclose(values, batch, atol=1e-4)


def finder(**kw):
    args = dict(threshold=1.0, leave_distance=0.5, max_frames=200, start_margin=3,
                min_progress=0.8, rest_frames=5)
    args.update(kw)
    return RepetitionFinder(**args)


def run(f, motion, progress, distance):
    events = []
    for i, (m, p, d) in enumerate(zip(motion, progress, distance)):
        events += [(e.kind, e.frame) for e in f.push(i, m, p, d)]
    return events


def test_rest_motion_rest_repetitions_are_counted():
    # Three movements of 30 frames separated by 20 still frames.
    # The alignment stays at the end of the ideal movement while the patient rests.
    motion, progress = [], []
    for _ in range(3):
        motion += [0.0] * 20 + [2.0] * 30
        progress += [1.0] * 20 + list(np.linspace(0, 1, 30))
    motion += [0.0] * 20
    progress += [1.0] * 20
    events = run(finder(), motion, progress, [np.inf] * len(motion))
    starts = [f for k, f in events if k == "start"]
    ends = [f for k, f in events if k == "end"]
    assert starts == [17, 67, 117]  # start margin before each onset
    assert len(ends) == 3 and all(e > s for s, e in zip(starts, ends))


def test_a_still_moment_half_way_does_not_end_the_repetition():
    # The movement pauses half-way (progress 0.5): not yet an end.
    motion = [0.0] * 10 + [2.0] * 20 + [0.0] * 15 + [2.0] * 20 + [0.0] * 10
    progress = [0] * 10 + list(np.linspace(0, 0.5, 35)) + list(np.linspace(0.5, 1, 20)) + [1] * 10
    events = run(finder(), motion, progress, [np.inf] * len(motion))
    assert [k for k, _ in events] == ["start", "end"]


def cycles(n_frames=120, period=40):
    """A continuous movement whose pose passes the final pose every ``period`` frames: its
    distance to it, 0 at frames 0, 40, 80."""
    distance = (np.arange(n_frames) % period) / 10.0
    return np.minimum(distance, period / 10 - distance)


def test_back_to_back_repetitions_end_at_the_final_pose():
    # Continuous motion; the pose passes the final pose at frames 40 and 80.
    distance = cycles()
    f = finder()
    f.begin(0)
    events = []
    for i in range(len(distance)):
        progress = min(1.0, (i - f.start) / 38.0)  # the current repetition's alignment
        events += [(e.kind, e.frame) for e in f.push(i, 2.0, progress, distance[i])]
    ends = [fr for k, fr in events if k == "end"]
    assert ends[:2] == [40, 80]
    assert [fr for k, fr in events if k == "start"][:2] == [41, 81]


def test_back_to_back_repetitions_end_when_the_online_alignment_lags():
    # The online alignment stalls at 0.3 (the patient leaves out part of the ideal
    # movement); aligned with both ends known, each cycle is the whole movement.
    distance = cycles()
    f = finder()
    f.begin(0)
    asked, events = [], []

    def aligned(end):
        asked.append(end)
        return 1.0

    for i, d in enumerate(distance):
        events += [(e.kind, e.frame) for e in f.push(i, 2.0, 0.3, d, aligned_progress=aligned)]
    assert [fr for k, fr in events if k == "end"] == [40, 80]
    assert [fr for k, fr in events if k == "start"] == [41, 81]
    assert asked == [40, 80]  # asked once per return, not every frame


def test_a_return_to_the_final_pose_half_way_does_not_end_the_repetition():
    # ELK-like: back to the rest pose in the middle of the movement (frame 40), which the
    # alignment places half-way; the return at frame 80 completes it.
    distance = cycles()
    f = finder()
    f.begin(0)
    events = []
    for i, d in enumerate(distance):
        events += [(e.kind, e.frame) for e in
                   f.push(i, 2.0, 0.3, d, aligned_progress=lambda end: end / 80)]
    assert events == [("end", 80), ("start", 81)]


def test_a_repetition_that_never_reaches_the_end_is_abandoned():
    motion = [0.0] * 5 + [2.0] * 300
    events = run(finder(max_frames=100), motion, [0.1] * len(motion), [np.inf] * len(motion))
    assert [k for k, _ in events][:2] == ["start", "abandon"]


def test_split_cycles_counts_the_cycles_of_a_noisy_periodic_signal():
    rng = np.random.default_rng(0)
    t = np.arange(600)
    signal = -np.cos(2 * np.pi * t / 100) + rng.normal(0, 0.05, 600)
    cycles = split_cycles(signal, min_frames=50)
    # Six periods, the signal at its minimum at both ends: six cycles, one period each.
    assert len(cycles) == 6
    assert all(90 <= b - a <= 110 for a, b in cycles)


def test_the_live_assessor_counts_repetitions_done_back_to_back():
    """Three correct CTK repetitions (the copies in tests/data) streamed one after the
    other with no pause between: three repetitions, each ended within its own recording and
    scored as a correct one (the last ended by the stream's end)."""
    import dataclasses

    from poppy_coach.analysis.live import LiveAssessor, RepetitionEnded
    from poppy_coach.analysis.live_agreement import stream_recording
    from poppy_coach.analysis.model import ExerciseModel
    from poppy_coach.paths import MODELS_DIR
    from poppy_coach.recordings import read_recording
    from conftest import KERAAL_COPIES

    model = ExerciseModel.load(MODELS_DIR / "CTK.npz")
    parts = [read_recording(KERAAL_COPIES / f"G3-CTK-C-{i}.txt.gz") for i in range(3)]
    offsets = np.cumsum([0.0] + [r.duration + 1 / r.frame_rate for r in parts[:-1]])
    stream = dataclasses.replace(
        parts[0], positions=np.concatenate([r.positions for r in parts]),
        orientations=np.concatenate([r.orientations for r in parts]),
        tracking=np.concatenate([r.tracking for r in parts]),
        timestamps=np.concatenate([r.timestamps - r.timestamps[0] + t
                                   for r, t in zip(parts, offsets)]))
    ended = [e for e in stream_recording(LiveAssessor(model), stream)
             if isinstance(e, RepetitionEnded)]
    assert len(ended) == 3, [(e.start, e.end) for e in ended]
    # Each ends within its own recording (at the return to the final pose, or the stream's
    # end), the next one starting right after it.
    for repetition, begins, part in zip(ended, offsets, parts):
        assert begins < repetition.end <= begins + part.duration + 0.1
    for before, after in zip(ended, ended[1:]):
        assert 0 <= after.start - before.end < 0.1
    assert all(e.global_score >= model.calibration.pass_score for e in ended)
