"""The live assessor on the real KERAAL recordings: it agrees with the offline assessment,
counts repetitions in a continuous stream, survives occluded joints, keeps a fixed memory;
and its fast per-frame geometry equals the general one."""

import csv

import numpy as np
import pytest

from poppy_coach.analysis.assessment import assess
from poppy_coach.analysis.evaluation import ARMS
from poppy_coach.analysis.features import body_part_factors, pose_manifold, time_pose_manifold
from poppy_coach.analysis.frame_geometry import BaseLog, FrameScorer, PoseDistances, WindowMean
from poppy_coach.analysis.live import (LiveAssessor, RepetitionEnded, RepetitionStarted,
                                       SegmentBoundary, SegmentScored)
from poppy_coach.analysis.live_agreement import compare_with_offline, stream_recording
from poppy_coach.analysis.model import ExerciseModel
from poppy_coach.errors import ModelError
from poppy_coach.paths import MODELS_DIR, SHARED_DATA_DIR
from poppy_coach.skeleton.joints import BODY_PARTS, Tracking

KERAAL = SHARED_DATA_DIR / "keraal"
pytestmark = [pytest.mark.needs_data,
              pytest.mark.skipif(not (KERAAL / "index.csv").is_file(),
                                 reason=f"no KERAAL data in {KERAAL}")]
ROWS = list(csv.DictReader(open(KERAAL / "index.csv"))) if (KERAAL / "index.csv").is_file() else []


def read(row):
    from poppy_coach.recordings import read_recording

    return read_recording(KERAAL / row["file"])


_MODELS: dict[str, ExerciseModel] = {}


def model_for(exercise: str) -> ExerciseModel:
    """The shipped model when there is one, else one learned here from the same data (the
    live and the offline assessments below always use the same model)."""
    if exercise not in _MODELS:
        path = MODELS_DIR / f"{exercise}.npz"
        try:
            _MODELS[exercise] = ExerciseModel.load(path)
        except ModelError:  # absent, or from another version of the model code
            rows = [r for r in ROWS if r["exercise"] == exercise]
            _MODELS[exercise] = ExerciseModel.fit(
                exercise, [read(r) for r in rows if r["label"] == "correct"],
                [(read(r), r["error"], r["body_part"]) for r in rows if r["label"] == "error"])
    return _MODELS[exercise]


def stream(assessor, recording, t0=0.0, tracking=None):
    events = []
    track = recording.tracking if tracking is None else tracking
    for i in range(recording.n_frames):
        events += assessor.push(t0 + recording.timestamps[i], recording.positions[i],
                                recording.orientations[i], track[i])
    return events


def ended(events):
    return [e for e in events if isinstance(e, RepetitionEnded)]


@pytest.mark.parametrize("row", ROWS, ids=[r["file"].split("/")[-1] for r in ROWS])
def test_live_agrees_with_the_offline_assessment(row):
    agreement = compare_with_offline(model_for(row["exercise"]), read(row))
    events, reps = agreement.events, agreement.repetitions
    assert len(reps) == 1, [type(e).__name__ for e in events]
    assert abs(reps[0].global_score - agreement.offline.global_score) <= 10
    # An execution scoring at least the pass score gets no advice: where the two scores
    # fall on either side of it, only one of them names the error.
    pass_score = model_for(row["exercise"]).calibration.pass_score
    if (reps[0].global_score >= pass_score) == (agreement.offline.global_score >= pass_score):
        assert agreement.live_error == agreement.offline_error
    # The events of a repetition come in order, with scored segments inside it (a fidget
    # after the end may start a repetition that is then abandoned, unscored).
    kinds = [type(e).__name__ for e in events]
    assert kinds[0] == "RepetitionStarted"
    after = kinds[kinds.index("RepetitionEnded") + 1:]
    assert not after or (after[0] == "RepetitionStarted" and after[-1] == "RepetitionAbandoned")
    segments = [e for e in events if isinstance(e, SegmentScored)]
    assert segments and all(0 <= s.score <= 100 and s.start <= s.end for s in segments)
    assert all(e.to_json()["type"] == type(e).__name__ for e in events)


def rest(recording, seconds):
    """Frames of the recording's last pose held still for ``seconds``."""
    n = int(seconds * recording.frame_rate)
    return (np.repeat(recording.positions[-1:], n, 0), np.repeat(recording.orientations[-1:], n, 0),
            np.repeat(recording.tracking[-1:], n, 0))


@pytest.mark.parametrize("exercise", ["CTK", "ELK", "RTK"])
def test_a_stream_of_several_executions_counts_each_repetition(exercise):
    rows = [r for r in ROWS if r["exercise"] == exercise][::2]
    assessor = LiveAssessor(model_for(exercise))
    events, t = [], 0.0
    dt = 1 / 20
    for row in rows:
        recording = read(row)
        events += stream(assessor, recording, t)
        t += recording.duration + dt
        for p, q, s in zip(*rest(recording, 2.0)):
            events += assessor.push(t, p, q, s)
            t += dt
    events += assessor.finish()
    assert len(ended(events)) == len(rows) == assessor.repetitions
    # Every start ends as a scored repetition or, a fidget in the rest, is abandoned
    # unscored; no execution is split or counted twice.
    started = [e for e in events if isinstance(e, RepetitionStarted)]
    abandoned = [e for e in events if type(e).__name__ == "RepetitionAbandoned"]
    assert len(started) - len(abandoned) == len(rows)
    assert len(abandoned) <= 1


def test_an_occluded_arm_does_not_wreck_the_scores():
    row = next(r for r in ROWS if r["file"].endswith("RTK-C-1.txt"))
    model = model_for("RTK")
    recording = read(row)
    clean = ended(stream(LiveAssessor(model), recording))
    # The left arm is lost for 1.5 s mid-movement: the sensor reports it NOT_TRACKED, with
    # positions thrown far off (what a lost joint looks like).
    arm = [int(j) for j in BODY_PARTS["left_arm"]]
    frames = slice(60, 90)
    positions = recording.positions.copy()
    positions[frames, arm] += 0.5
    tracking = recording.tracking.copy()
    tracking[frames, arm] = Tracking.NOT_TRACKED
    lost = type(recording)(recording.timestamps, positions, recording.orientations, tracking)
    held = LiveAssessor(model)
    occluded = ended(stream(held, lost, tracking=tracking) + held.finish())
    # The same frames declared TRACKED: what the scores would be without the handling.
    naive = LiveAssessor(model)
    wrecked = ended(stream(naive, lost, tracking=recording.tracking) + naive.finish())
    assert len(clean) == len(occluded) == 1
    assert abs(occluded[0].global_score - clean[0].global_score) <= 10
    assert abs(occluded[0].body_parts["left_arm"] - clean[0].body_parts["left_arm"]) <= 10
    assert occluded[0].occluded["left_arm"] > 0.1 and occluded[0].occluded["spine"] == 0
    # 30 wrecked frames are about an eighth of the repetition's alignment pairs (the unit of
    # the scores): scored, they cost the arm clearly more than the handling does (or lose
    # the repetition altogether, which is worse still).
    assert not wrecked or wrecked[0].body_parts["left_arm"] < occluded[0].body_parts["left_arm"] - 5


def test_memory_does_not_grow_with_the_stream():
    row = next(r for r in ROWS if r["file"].endswith("CTK-C-0.txt"))
    recording = read(row)
    assessor = LiveAssessor(model_for("CTK"))
    sizes = None
    t = 0.0
    for _ in range(4):
        stream(assessor, recording, t)
        t += recording.duration + 0.05
        now = {k: v.nbytes for k, v in vars(assessor).items() if isinstance(v, np.ndarray)}
        assert sizes is None or now == sizes
        sizes = now
    assert assessor.repetitions >= 3


def test_reset_forgets_the_repetition_in_progress():
    row = next(r for r in ROWS if r["file"].endswith("ELK-C-0.txt"))
    recording = read(row)
    assessor = LiveAssessor(model_for("ELK"))
    half = recording.slice(0, recording.n_frames // 2)
    events = stream(assessor, half)
    assert any(isinstance(e, RepetitionStarted) for e in events)
    assessor.reset()
    assert assessor.finish() == [] and assessor.repetitions == 0


def test_segment_boundaries_follow_the_ideal_movement():
    row = next(r for r in ROWS if r["file"].endswith("RTK-C-0.txt"))
    model = model_for("RTK")
    events = stream(LiveAssessor(model), read(row))
    boundaries = [e for e in events if isinstance(e, SegmentBoundary)]
    kinds = [s.kind for s in model.segments["transitions_and_holds"][1:]]
    assert [b.kind for b in boundaries] == kinds[:len(boundaries)]
    assert len(boundaries) >= len(kinds) - 1


# -- the fast per-frame geometry equals the general one --------------------------------------


def random_poses(n, seed):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 11, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return np.concatenate([q, rng.normal(size=(n, 11, 3))], axis=-1).reshape(n, -1)


def test_base_log_equals_the_manifold_log():
    m = pose_manifold()
    bases, x = random_poses(7, 0), random_poses(1, 1)[0]
    np.testing.assert_allclose(BaseLog(m, bases)(x, 2, 6), m.log(x[None], bases[2:6]),
                               atol=1e-12)
    flipped = x.reshape(11, 7).copy()
    flipped[:, :4] *= -1  # q and -q are the same rotation
    np.testing.assert_allclose(BaseLog(m, bases)(flipped.ravel()), m.log(x[None], bases),
                               atol=1e-12)


def test_window_mean_equals_the_karcher_mean():
    m = pose_manifold()
    poses = random_poses(1, 2) + 0.05 * random_poses(10, 3)
    poses = m.project(poses)
    fast = WindowMean(m)
    mean = fast.mean(poses, poses[5], 1e-14, 100)
    np.testing.assert_allclose(m.dist(mean, m.karcher_mean(poses, tol=1e-14, max_iter=100)), 0,
                               atol=1e-6)
    np.testing.assert_allclose(fast.dist(poses, mean), m.dist(poses, mean), atol=1e-12)


def test_frame_scorer_equals_the_gmm_scores():
    model = model_for("CTK")
    levels = {"global": None, "left_arm": body_part_factors("left_arm")}
    scorer = FrameScorer(model.gmm, levels)
    x = np.concatenate([[0.4], model.ideal_means[80]]) + 0.01 * random_poses(1, 4)[0, 0]
    x = time_pose_manifold().project(x)
    got = dict(zip(levels, scorer.batch(x[None])[0]))
    for name, factors in levels.items():
        assert got[name] == pytest.approx(float(model.gmm.score_samples(x, factors)), rel=1e-9)


@pytest.mark.parametrize("name", ["CTK-C-1.txt", "RTK-E1B1-0.txt"])
def test_positions_only_agrees_with_the_offline_position_scores(name):
    # A source without orientations (webcam, BlazePose): they are derived from positions.
    from poppy_coach.skeleton.orientation import derive_orientations

    row = next(r for r in ROWS if r["file"].endswith(name))
    model = model_for(row["exercise"])
    original = read(row)
    derived = type(original)(original.timestamps, original.positions,
                             derive_orientations(original.positions), original.tracking,
                             original.source, orientations_derived=True)
    offline = assess(model, derived)
    assessor = LiveAssessor(model, positions_only=True)
    reps = ended(stream(assessor, derived) + assessor.finish())
    assert len(reps) == 1
    assert abs(reps[0].global_score - offline.global_score) <= 10
    assert reps[0].error is None and (offline.error is None or offline.error.label == "unknown")


def test_pose_distances_equal_the_manifold_distances():
    m = pose_manifold()
    bases, points = random_poses(9, 5), random_poses(4, 6)
    fast = PoseDistances(m, bases)
    want = m.dist(points[:, None], bases[None])
    np.testing.assert_allclose(fast.matrix(points), want, atol=1e-7)
    np.testing.assert_allclose(fast.row(points[2]), want[2], atol=1e-7)


def test_batch_scores_equal_the_model_frame_log_likelihoods():
    from poppy_coach.analysis.scoring import LEVELS, frame_log_likelihood, level_factors

    model = model_for("RTK")
    scorer = FrameScorer(model.gmm, {lv: level_factors(lv) for lv in LEVELS})
    poses = model.ideal_means[::20] + 0.02 * random_poses(len(model.ideal_means[::20]), 7)
    poses = pose_manifold().project(poses)
    times = model.ideal_times[::20]
    got = scorer.batch(np.concatenate([times[:, None], poses], axis=1))
    # The assessor adds the model's terms of t alone, read at the ideal poses (none when the
    # model scores the joint density); away from them the sum must be the model's score.
    assessor = LiveAssessor(model)
    for n, level in enumerate(LEVELS):
        np.testing.assert_allclose(got[:, n] + assessor._time_terms[::20, n],
                                   frame_log_likelihood(model.gmm, times, poses, level),
                                   rtol=1e-9, atol=1e-8)


def test_degenerate_frames_never_break_the_assessor():
    # All-zero skeletons, missing quaternions, absurd positions, nothing tracked: the
    # assessor keeps going, with finite numbers in every event.
    import warnings

    rng = np.random.default_rng(0)
    assessor = LiveAssessor(model_for("RTK"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no division by zero or invalid value either
        for i in range(600):
            kind = i % 5
            p, q = rng.normal(0, 1, (25, 3)), rng.normal(size=(25, 4))
            s = rng.integers(0, 3, 25).astype(np.uint8)
            if kind == 0:
                p[:], q[:] = 0, 0
            elif kind == 1:
                q[:] = 0
            elif kind == 2:
                p *= 1e3
            elif kind == 3:
                s[:] = Tracking.NOT_TRACKED
            for event in assessor.push(i / 30, p, q, s) + (assessor.finish() if i == 599 else []):
                values = [v for v in event.to_json().values() if isinstance(v, float)]
                assert np.isfinite(values).all(), event


def test_cli_live_agreement_prints_each_recording_and_the_summary(tmp_path):
    import subprocess
    import sys

    index = tmp_path / "index.csv"
    index.write_text("file,exercise\n" + f"{KERAAL / ROWS[0]['file']},{ROWS[0]['exercise']}\n")
    models = tmp_path / "models"
    models.mkdir()
    model_for(ROWS[0]["exercise"]).save(models / f"{ROWS[0]['exercise']}.npz")
    run = [sys.executable, "-m", "poppy_coach.cli", "live-agreement", "--index", str(index),
           "--models-dir", str(models)]
    done = subprocess.run(run, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.strip().splitlines()
    assert len(lines) == 3 and lines[1].startswith(ROWS[0]["file"].split("/")[-1])
    assert lines[2].startswith("1 recordings:") and "same error 1/1" in lines[2]
    index.write_text("file\nx.txt\n")
    done = subprocess.run(run, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stdout == "" and str(index) in done.stderr
    assert "exercise" in done.stderr


@pytest.mark.parametrize("exercise", ["CTK", "ELK", "RTK"])
def test_another_exercise_streamed_live_is_not_recognised_and_not_advised(exercise):
    """Each other exercise's correct recordings streamed to this exercise's assessor: the
    repetitions it finds end as another movement (the coach then says "let's try again,
    following me"), never with advice."""
    model = model_for(exercise)
    found = []
    for row in ROWS:
        if row["exercise"] != exercise and row["label"] == "correct":
            found += ended(stream_recording(LiveAssessor(model), read(row)))
    assert found, "no repetition found in the other exercises' recordings"
    assert all(not e.recognised and e.error is None for e in found), \
        [(e.global_score, e.recognised, e.error) for e in found]


@pytest.mark.parametrize("exercise", ["CTK", "RTK"])
def test_live_advice_agrees_with_the_scores_it_reports_when_an_arm_is_occluded(exercise):
    """The error of a repetition follows the scores it reports (occluded frames left out):
    no advice at or above the pass score, none on an arm that scores better than the other.
    Each single-arm error streamed with its faulty arm lost for 1.5 s mid-movement."""
    model = model_for(exercise)
    rows = [r for r in ROWS if r["exercise"] == exercise and r["body_part"] in ARMS]
    advised = 0
    for row in rows:
        recording = read(row)
        tracking = recording.tracking.copy()
        tracking[60:90, [int(j) for j in BODY_PARTS[row["body_part"]]]] = Tracking.NOT_TRACKED
        assessor = LiveAssessor(model)
        for end in ended(stream(assessor, recording, tracking=tracking) + assessor.finish()):
            assert end.occluded[row["body_part"]] > 0.05, row["file"]
            if end.error is None:
                continue
            advised += 1
            assert end.global_score < model.calibration.pass_score, (row["file"], end)
            part = end.error["body_part"]
            if part in ARMS:
                other = ARMS[1 - ARMS.index(part)]
                assert end.body_parts[part] <= end.body_parts[other], (row["file"], end)
    assert advised > 0  # the check above met advice at all
