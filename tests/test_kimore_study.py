"""KIMORE study on the real recordings: experts' recordings cut into repetitions, a model
learned from them scores other subjects, offline and live."""

import csv
import functools

import numpy as np
import pytest

from poppy_coach.analysis.features import pose_manifold, recording_features
from poppy_coach.analysis.kimore_study import (EXPERT, PhaseSignal, split_repetitions,
                                               study_exercise)
from poppy_coach.paths import SHARED_DATA_DIR

KIMORE = SHARED_DATA_DIR / "kimore"
pytestmark = [pytest.mark.needs_data, pytest.mark.slow,
              pytest.mark.skipif(not (KIMORE / "index.csv").is_file(),
                                 reason=f"no KIMORE data in {KIMORE}")]


def load(exercise, subjects=None):
    """Recordings and groups by subject; the few files the reader rejects are left out (as
    the kimore-study command does, saying so). Each exercise is read once per session."""
    recordings, groups = _read_exercise(exercise)
    keep = [s for s in recordings if subjects is None or s in subjects]
    return {s: recordings[s] for s in keep}, {s: groups[s] for s in keep}


@functools.lru_cache(maxsize=None)
def _read_exercise(exercise):
    from poppy_coach.errors import InputError
    from poppy_coach.recordings import read_recording

    recordings, groups = {}, {}
    for r in csv.DictReader(open(KIMORE / "index.csv")):
        if r["exercise"] == exercise:
            try:
                recordings[r["subject"]] = read_recording(KIMORE / r["position"])
            except InputError:
                continue
            groups[r["subject"]] = r["group"]
    return recordings, groups


@pytest.mark.parametrize("exercise", ["Es1", "Es2", "Es3"])
def test_expert_recordings_are_cut_into_about_five_repetitions(exercise):
    recordings, groups = load(exercise)
    experts = [s for s in recordings if groups[s] == EXPERT]
    signal = PhaseSignal.fit([recording_features(recordings[s]) for s in experts])
    counts = []
    for s in experts:
        reps = split_repetitions(recordings[s], signal)
        counts.append(len(reps))
        assert all(1.0 <= r.duration <= 15.0 for r in reps)
    # KIMORE asks for five repetitions; the first or last may be cut short or merged.
    assert np.median(counts) >= 3 and max(counts) <= 8, counts


def test_every_subject_is_cut_at_the_same_phase():
    recordings, groups = load("Es1")
    experts = [s for s in recordings if groups[s] == EXPERT]
    signal = PhaseSignal.fit([recording_features(recordings[s]) for s in experts])
    m = pose_manifold()
    starts = {s: np.array([recording_features(r)[0] for r in
                           split_repetitions(recordings[s], signal)]) for s in recordings}
    common = m.karcher_mean(np.concatenate([starts[s] for s in experts]))
    for s, poses in starts.items():
        frames = recording_features(recordings[s])
        # Each subject's cuts lie in one posture, shared by all: nearer the experts' mean
        # cut pose than most of that subject's own frames are.
        assert np.median(m.dist(poses, common)) < np.median(m.dist(frames, common)), s


def test_a_model_from_experts_scores_other_subjects_offline_and_live():
    # Healthy and low-back-pain subjects (a stroke patient moving far from the experts can
    # lose the online alignment: docs/live.md)
    subjects = ["E_ID1", "E_ID2", "NE_ID1", "NE_ID2", "B_ID1"]
    recordings, groups = load("Es1", subjects)
    clinical = {s: float(i) for i, s in enumerate(subjects)}
    result, model = study_exercise("Es1", recordings, groups, clinical, per_expert=2)
    assert result.expert_repetitions == 4 and len(model.ideal_times) > 15
    others = [s for s in subjects if groups[s] != EXPERT]
    assert [s.subject for s in result.subjects] == others
    for s in result.subjects:
        assert 0 <= s.offline <= 100 and s.offline_repetitions >= 3
        assert 0 <= s.live <= 100 and s.live_repetitions >= 3
        # The live assessor finds about as many repetitions as the offline cut.
        assert abs(s.live_repetitions - s.offline_repetitions) <= 2
        # Offline and live score the same movements: their means are close.
        assert abs(s.live - s.offline) <= 15
    rho, p, n = result.spearman("offline")
    assert n == len(others) and -1 <= rho <= 1 and 0 <= p <= 1



def test_live_ends_back_to_back_trunk_rotations_where_the_offline_cut_does():
    """Es3: the rotations follow each other without rest, and these two Parkinson patients
    rotate less far than the experts, so the online alignment stalls before the experts'
    held extreme; each return to the final pose still ends a repetition (the end of the
    movement judged by the alignment it is scored with). Before, live found 2 of P_ID2's 5
    and none of P_ID5's 3."""
    subjects = ["E_ID1", "E_ID2", "P_ID2", "P_ID5"]
    recordings, groups = load("Es3", subjects)
    result, _ = study_exercise("Es3", recordings, groups, {s: 0.0 for s in subjects},
                               per_expert=2)
    assert [s.subject for s in result.subjects] == ["P_ID2", "P_ID5"]
    for s in result.subjects:
        assert s.offline_repetitions >= 3
        assert abs(s.live_repetitions - s.offline_repetitions) <= 1, s


def test_positions_only_scores_the_same_repetitions_on_positions():
    """As from a camera: the same cut, every repetition scored on positions (the model's
    position calibration) offline and live, and scores that differ from the full ones."""
    subjects = ["E_ID1", "E_ID2", "NE_ID1", "NE_ID2", "B_ID1"]
    recordings, groups = load("Es1", subjects)
    clinical = {s: float(i) for i, s in enumerate(subjects)}
    full, _ = study_exercise("Es1", recordings, groups, clinical, per_expert=2)
    positions, _ = study_exercise("Es1", recordings, groups, clinical, per_expert=2,
                                  positions_only=True)
    for a, b in zip(full.subjects, positions.subjects):
        assert a.subject == b.subject and a.offline_repetitions == b.offline_repetitions
        assert 0 <= b.offline <= 100 and 0 <= b.live <= 100 and b.live_repetitions >= 3
        assert abs(b.live - b.offline) <= 15
    assert any(abs(a.offline - b.offline) > 1 for a, b in zip(full.subjects, positions.subjects))


def test_cli_unknown_exercise_or_too_few_experts_is_one_error(tmp_path):
    import subprocess
    import sys

    def run(data, exercise):
        return subprocess.run([sys.executable, "-m", "poppy_coach.cli", "kimore-study",
                               "--data", str(data), "--exercise", exercise],
                              capture_output=True, text=True, timeout=120)

    done = run(KIMORE, "Es9")
    assert done.returncode == 2 and done.stdout == "" and "Es9" in done.stderr
    # One expert only: nothing to learn a calibration from.
    rows = list(csv.DictReader(open(KIMORE / "index.csv")))
    expert = next(r for r in rows if r["group"] == EXPERT and r["exercise"] == "Es1")
    (tmp_path / "index.csv").write_text(
        "subject,group,exercise,position\n"
        f"{expert['subject']},{EXPERT},Es1,{KIMORE / expert['position']}\n")
    (tmp_path / "scores.csv").write_text("subject\n")
    done = run(tmp_path, "Es1")
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert str(tmp_path / "index.csv") in done.stderr and "Expert" in done.stderr


@pytest.mark.skipif(not (SHARED_DATA_DIR / "keraal").is_dir(), reason="no KERAAL data")
def test_live_scores_count_only_what_the_coach_counts():
    """A movement the live assessor does not recognise as the exercise is not counted in a
    subject's live score, as a session does not count it (KERAAL: an ELK execution streamed
    to the CTK model, against a CTK one)."""
    from poppy_coach.analysis.kimore_study import live_scores
    from poppy_coach.analysis.model import ExerciseModel
    from poppy_coach.paths import MODELS_DIR
    from poppy_coach.recordings import read_recording

    ctk = ExerciseModel.load(MODELS_DIR / "CTK.npz")
    keraal = SHARED_DATA_DIR / "keraal" / "kinect"
    assert len(live_scores(ctk, read_recording(keraal / "CTK" / "G3-CTK-C-0.txt"))) == 1
    assert live_scores(ctk, read_recording(keraal / "ELK" / "G3-ELK-C-0.txt")) == []
