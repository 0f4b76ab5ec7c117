"""Judging people the model never saw: calibration folds by subject, the leave-one-subject-out
evaluation and its command, on real UI-PRMD recordings (a copy of three people's first three
repetitions of m07 in tests/data; the full set in ../shared/data when present)."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from poppy_coach.analysis.cross_subject import (Execution, detection_auc,
                                                leave_one_subject_out)
from poppy_coach.analysis.features import BODY_PART_NAMES
from poppy_coach.analysis.fitting import MAX_FOLDS, calibration_folds
from poppy_coach.analysis.model import ExerciseModel
from poppy_coach.paths import SHARED_DATA_DIR
from poppy_coach.recordings import read_recording

SMALL = Path(__file__).parent / "data" / "uiprmd"


def _executions(root: Path) -> list[Execution]:
    return [Execution(r["file"], read_recording(root / r["file"]), r["subject"],
                      r["label"] == "correct")
            for r in csv.DictReader(open(root / "index.csv")) if r["exercise"] == "m07"]


def test_folds_leave_one_subject_out():
    subjects = ["a", "b", "a", "c", "b", "c"]
    folds = calibration_folds(6, subjects)
    assert sorted(sorted(subjects[i] for i in f) for f in folds) == [["a", "a"], ["b", "b"],
                                                                     ["c", "c"]]
    many = [f"p{i % 9}" for i in range(27)]
    folds = calibration_folds(27, many)
    assert len(folds) == MAX_FOLDS
    # Nobody is on both sides of a fold, and every demo is held out once.
    assert all(len({many[i] for i in f} & {many[i] for g in folds if g is not f for i in g}) == 0
               for f in folds)
    assert sorted(i for f in folds for i in f) == list(range(27))


def test_folds_of_one_person_are_recordings_at_most_five():
    assert calibration_folds(3) == [[0], [1], [2]]
    folds = calibration_folds(12, ["x"] * 12)
    assert len(folds) == MAX_FOLDS and sorted(i for f in folds for i in f) == list(range(12))


def test_detection_auc():
    assert detection_auc(np.array([3.0, 4.0]), np.array([1.0, 2.0])) == 1.0
    assert detection_auc(np.array([1.0]), np.array([1.0])) == 0.5
    assert detection_auc(np.array([1.0]), np.array([2.0, 0.0])) == 0.5


def test_a_model_of_several_people_is_calibrated_on_held_out_people():
    executions = _executions(SMALL)
    correct = [e for e in executions if e.correct]
    model = ExerciseModel.fit("m07", [e.recording for e in correct],
                              subjects=[e.subject for e in correct])
    assert model.meta["calibration"] == "leave one subject out"
    assert model.meta["subjects"] == ["s01", "s02", "s03"]
    assert model.meta["allowance_spreads"] == 0.0
    assert np.all(model.calibration.allowance == 0.0)
    one = ExerciseModel.fit("m07", [e.recording for e in correct if e.subject == "s01"])
    assert one.meta["calibration"] == "held-out recordings of one person"


def test_every_execution_is_scored_by_a_model_that_never_saw_its_person():
    result = leave_one_subject_out("m07", _executions(SMALL))
    assert result.subjects == ["s01", "s02", "s03"]
    assert len(result.scores) == 18
    assert all(0.0 <= s.global_score <= 100.0 for s in result.scores)
    # The global score is the mean of the body parts' (calibration.with_global_of_parts).
    assert all(s.global_score == pytest.approx(np.mean(list(s.body_parts.values())))
               for s in result.scores)


def test_unseen_people_are_judged_better_than_chance_on_the_full_data():
    """m07 (shoulder abduction), five people: learned from four, the fifth's correct
    executions score above their erroneous ones far more often than not (all movements'
    figures: ``poppy-coach cross-subject``, docs/analysis.md). Two or three people are too
    few: learned from two, the third's errors can look more like the two's correct
    executions than the third's own correct ones do (tests/data's copy shows it)."""
    root = SHARED_DATA_DIR / "uiprmd"
    if not (root / "index.csv").is_file():
        pytest.skip(f"real UI-PRMD recordings not found ({root})")
    result = leave_one_subject_out("m07", _executions(root))
    assert len(result.subjects) == 5 and len(result.scores) == 100
    assert result.auc > 0.7, result.auc
    assert result.median_correct >= 70.0 > result.median_error


def test_leaving_one_out_needs_three_people():
    executions = [e for e in _executions(SMALL) if e.subject != "s03"]
    with pytest.raises(ValueError, match="at least three"):
        leave_one_subject_out("m07", executions)


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "poppy_coach.cli", *args],
                          capture_output=True, text=True, timeout=600)


def test_cross_subject_command_prints_auc_and_unseen_scores():
    out = _cli("cross-subject", "--index", str(SMALL / "index.csv"), "--json")
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout.splitlines()[0])
    assert result["exercise"] == "m07" and result["subjects"] == ["s01", "s02", "s03"]
    assert 0.0 <= result["auc"] <= 1.0 and len(result["scores"]) == 18
    # The AUC is that of the scores printed (to their rounding: a pair within 0.01 may flip).
    correct = [s["global"] for s in result["scores"] if s["correct"]]
    wrong = [s["global"] for s in result["scores"] if not s["correct"]]
    assert result["auc"] == pytest.approx(detection_auc(np.array(correct), np.array(wrong)),
                                          abs=0.02)
    assert set(result["per_subject_auc"]) == {"s01", "s02", "s03"}
    left = [(s["body_parts"]["left_arm"], s["correct"]) for s in result["scores"]]
    assert result["part_auc"]["left_arm"] == pytest.approx(detection_auc(
        np.array([v for v, c in left if c]), np.array([v for v, c in left if not c])),
        abs=0.02)


def test_cross_subject_without_subjects_names_the_index(tmp_path):
    index = tmp_path / "index.csv"
    index.write_text("file,exercise,label\nx.txt,m07,correct\n")
    out = _cli("cross-subject", "--index", str(index))
    assert out.returncode == 2
    assert str(index) in out.stderr and "subject" in out.stderr


def test_learn_says_whether_its_demonstrations_are_of_one_person(tmp_path):
    several = _cli("learn", "--index", str(SMALL / "index.csv"), "--models-dir", str(tmp_path))
    assert several.returncode == 0, several.stderr
    assert "calibration: leave one subject out" in several.stdout
    assert "one person" not in several.stdout
    assert "left arm still in this exercise" in several.stdout  # m07: the right arm moves
    keraal = Path(__file__).parent / "data" / "keraal"
    one = _cli("learn", "--exercise", "CTK", "--correct",
               *(str(keraal / f"G3-CTK-C-{i}.txt.gz") for i in range(3)),
               "--out", str(tmp_path / "CTK.npz"))
    assert one.returncode == 0, one.stderr
    assert "all 3 demonstrations are of one person" in one.stdout
    assert "still in this exercise" not in one.stdout  # CTK moves both arms
    assert ExerciseModel.load(tmp_path / "CTK.npz").meta["allowance_spreads"] > 0


@pytest.fixture(scope="module")
def one_person():
    """The one-person study of tests/data's UI-PRMD copy, and ``--one-person``'s output."""
    from poppy_coach.analysis.cross_subject import one_person_study

    executions = _executions(SMALL)
    out = _cli("cross-subject", "--one-person", "--index", str(SMALL / "index.csv"))
    return executions, one_person_study("m07", executions), out


def test_a_model_of_one_person_scores_the_others_lower_than_that_persons_repetitions(one_person):
    """The measurement behind the one-person allowance (``cross-subject --one-person``):
    learned from one person alone, the others' correct executions score below that
    person's own held-out repetitions."""
    _, study, out = one_person
    shifts = study.shifts
    assert [s.subject for s in shifts] == ["s01", "s02", "s03"]
    assert all(s.spreads > 0 for s in shifts), shifts
    assert all(set(s.part_spreads) == set(BODY_PART_NAMES) and s.matching_spreads >= 0
               for s in shifts), shifts
    assert out.returncode == 0, out.stderr
    assert "median over 3 one-person models" in out.stdout
    assert "median shift of each body part: left_arm" in out.stdout


def test_one_person_models_judge_every_other_persons_executions(one_person):
    """``cross-subject --one-person`` also prints how models learned from one person alone
    (with the allowance, as ``learn`` gives a therapist teaching alone) judge the others:
    every execution scored by the model of each other person, never by its own person's."""
    executions, study, out = one_person
    judged = study.judged
    people = sorted({e.subject for e in executions})
    assert len(judged.scores) == len(executions) * (len(people) - 1)
    assert all(sum(s.name == e.name for s in judged.scores) == len(people) - 1
               for e in executions)
    assert "one-person models (with the allowance, as learn) judging the others" in out.stdout


def test_the_matching_allowance_brings_the_others_median_score_to_the_target():
    """``matching_allowance`` (printed by ``cross-subject --one-person``): the allowance at
    which the median global score of other people's correct executions is the target."""
    from dataclasses import replace

    from poppy_coach.analysis.calibration import level_percents
    from poppy_coach.analysis.cross_subject import matching_allowance

    executions = _executions(SMALL)
    own = [e.recording for e in executions if e.correct and e.subject == "s01"]
    others = [e.recording for e in executions if e.correct and e.subject != "s01"]
    model = ExerciseModel.fit("m07", own, allowance_spreads=0.0)
    scored = [model.score(r)[1] for r in others]
    calibration = model.calibration_for(scored[0])

    def median_at(spreads: float) -> float:
        shifted = replace(calibration, allowance=spreads * calibration.spread)
        return float(np.median([level_percents(shifted, s)["global"] for s in scored]))

    target = median_at(0.0) + 10.0
    spreads = matching_allowance(calibration, scored, target)
    assert 0.0 < spreads < 30.0
    assert median_at(spreads) == pytest.approx(target, abs=1.0)
    assert matching_allowance(calibration, scored, median_at(0.0) - 1.0) == 0.0


def test_an_allowance_without_one_person_models_is_refused():
    out = _cli("cross-subject", "--allowance", "3", "--index", str(SMALL / "index.csv"))
    assert out.returncode == 2 and "--allowance applies to --one-person models" in out.stderr
