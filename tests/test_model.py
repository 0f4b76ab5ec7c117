"""ExerciseModel: fit on small real recordings, file round-trip and validation, and what
must hold on the real KERAAL data (leave-one-out separation, body part at fault)."""

import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import KERAAL_COPIES

from poppy_coach.analysis.assessment import segment_scores
from poppy_coach.analysis.calibration import level_percents
from poppy_coach.analysis.evaluation import evaluate_exercise
from poppy_coach.analysis.model import ExerciseModel
from poppy_coach.analysis.model_file import MODEL_VERSION
from poppy_coach.analysis.scoring import LEVELS
from poppy_coach.errors import ModelError
from poppy_coach.paths import SHARED_DATA_DIR
from poppy_coach.recordings import read_recording

DATA = Path(__file__).parent / "data" / "keraal"


@pytest.fixture
def small(small_ctk_fit):
    """CTK model from the copies in tests/data: 3 correct, 4 erroneous recordings
    (conftest: fitted once per session)."""
    return small_ctk_fit


def test_public_attributes(small):
    (model, report), correct, _ = small
    m = len(model.ideal_times)
    assert model.exercise == "CTK"
    assert model.ideal_means.shape == (m, 77) and model.ideal_covariances.shape == (m, 66, 66)
    assert np.all(np.diff(model.ideal_times) > 0)
    assert np.allclose(model.ideal_covariances, np.swapaxes(model.ideal_covariances, 1, 2))
    assert np.all(np.linalg.eigvalsh(model.ideal_covariances) > 0)
    assert model.gmm.n_components_ == 4
    assert model.calibration.loo_scores.shape == (3, len(LEVELS))
    # The calibration's unit is the alignment's pair (frame, ideal step).
    assert len(model.calibration.loo_pairs) == sum(len(s.alignment.path) for s in report.loo)
    assert all(s.coverage > 0.9 for s in report.loo)
    assert model.classifier.classes_ == ["E1:left_arm", "E1:right_arm", "correct"]
    assert set(model.segments) == {"transitions", "transitions_and_holds"}
    # The worst held-out demo's score: the level above which no error is reported.
    worst = min(level_percents(model.calibration, s)["global"] for s in report.loo)
    assert model.calibration.pass_score == pytest.approx(worst) and 0 < worst <= 100


def test_held_out_demos_score_lower_than_in_sample(small):
    (model, _), _, _ = small
    cal = model.calibration
    assert (cal.train_scores[:, 0] > cal.loo_scores[:, 0]).all()


def test_calibration_maps_the_experts_median_to_100_percent(small):
    (model, _), _, _ = small
    cal = model.calibration
    # A model of one person grants every pair the between-person allowance first.
    assert cal.allowance[0] == pytest.approx(model.meta["allowance_spreads"] * cal.spread[0])
    frames = cal.loo_pairs[:, 0] - cal.allowance[0]
    assert cal.pair_percent("global", np.median(frames) + 1e-9) == pytest.approx(100.0, abs=0.5)
    q05, median = np.quantile(frames, [0.05, 0.5])
    assert cal.pair_percent("global", q05) == pytest.approx(10.0, abs=0.5)
    assert cal.pair_percent("global", q05 - (median - q05)) == pytest.approx(5.0, abs=0.1)
    far = cal.pair_percent("global", np.array([q05 - 100, q05 - 1000, q05 - 10000]))
    assert (far > 0).all() and (np.diff(far) < 0).all()  # poor frames still ordered
    x = np.linspace(frames.min() - 500, frames.max() + 10, 2000)
    assert (np.diff(cal.pair_percent("global", x)) >= 0).all()


def test_save_load_round_trip(small, tmp_path):
    (model, _), correct, errors = small
    path = tmp_path / "CTK.npz"
    model.save(path)
    back = ExerciseModel.load(path, exercise="CTK")
    for name in ("ideal_times", "ideal_means", "ideal_covariances"):
        assert np.array_equal(getattr(back, name), getattr(model, name))
    assert back.segments == model.segments
    for rec, *_ in errors:
        _, a = model.score(rec)
        _, b = back.score(rec)
        assert np.allclose(a.frame_scores, b.frame_scores)
        assert model.classifier.predict(model.classifier_features(rec)) == \
            back.classifier.predict(back.classifier_features(rec))


def _rewrite(path, out, change):
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    change(arrays)
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    out.write_bytes(buffer.getvalue())
    return out


def _meta(arrays, **changes):
    meta = json.loads(arrays["metadata"].tobytes())
    meta.update(changes)
    arrays["metadata"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)


@pytest.mark.parametrize("case,message", [
    ("version", "version"), ("format", "not a poppy-coach-exercise-model"),
    ("exercise", "exercise 'ELK'"), ("shape", "ideal_means"), ("missing", "ideal_covariances"),
    ("nan", "ideal_times"), ("gmm", "gmm_means"), ("rest_joints", "rest_joints")])
def test_foreign_or_corrupt_files_fail_clearly(small, tmp_path, case, message):
    (model, _), _, _ = small
    good = tmp_path / "good.npz"
    model.save(good)
    changes = {
        "version": lambda a: _meta(a, version=MODEL_VERSION + 1),
        "format": lambda a: _meta(a, format="something-else"),
        "exercise": lambda a: _meta(a, exercise="ELK"),
        "shape": lambda a: a.update(ideal_means=a["ideal_means"][:, :70]),
        "missing": lambda a: a.pop("ideal_covariances"),
        "nan": lambda a: a["ideal_times"].__setitem__(3, np.nan),
        "gmm": lambda a: a.pop("gmm_means"),
        "rest_joints": lambda a: _meta(a, rest_joints=["SpineMid", "KneeLeft"]),
    }
    bad = _rewrite(good, tmp_path / "bad.npz", changes[case])
    with pytest.raises(ModelError, match=message) as e:
        ExerciseModel.load(bad, exercise="CTK")
    assert str(bad) in str(e.value)


def test_not_a_model_file(tmp_path):
    for name, data in (("text.npz", b"hello"), ("empty.npz", b"")):
        (tmp_path / name).write_bytes(data)
        with pytest.raises(ModelError, match="not"):
            ExerciseModel.load(tmp_path / name)
    truncated = tmp_path / "truncated.npz"
    with zipfile.ZipFile(truncated, "w") as z:
        z.writestr("x.npy", b"\x93NUMPY broken")
    with pytest.raises(ModelError):
        ExerciseModel.load(truncated)
    with pytest.raises(ModelError, match="no such file"):
        ExerciseModel.load(tmp_path / "absent.npz")


def test_model_file_holds_no_pickle(small, tmp_path):
    (model, _), _, _ = small
    model.save(tmp_path / "m.npz")
    with np.load(tmp_path / "m.npz", allow_pickle=False) as z:
        assert all(z[k].dtype != object for k in z.files)


# -- what must hold on the real data ---------------------------------------------------------


def _keraal():
    index = SHARED_DATA_DIR / "keraal" / "index.csv"
    if not index.is_file():
        pytest.skip(f"real KERAAL recordings not found ({index})")
    import csv
    rows = list(csv.DictReader(open(index)))
    return index.parent, rows


@pytest.fixture(scope="module", params=["CTK", "ELK", "RTK"])
def evaluated(request):
    root, rows = _keraal()
    rows = [r for r in rows if r["exercise"] == request.param]
    correct = [(r["file"], read_recording(root / r["file"]))
               for r in rows if r["label"] == "correct"]
    errors = [(r["file"], read_recording(root / r["file"]), r["error"], r["body_part"])
              for r in rows if r["label"] == "error"]
    return evaluate_exercise(request.param, correct, errors)


def test_correct_recordings_score_above_the_erroneous_ones(evaluated):
    correct = [r.global_score for r in evaluated.correct]
    erroneous = [r.global_score for r in evaluated.erroneous]
    assert len(correct) == 3 and len(erroneous) >= 8
    # Every correct recording above every erroneous one, also fold by fold; on ELK all but
    # one pair since version 3 (its weakest demo below its mildest error: docs/analysis.md).
    if evaluated.exercise != "ELK":
        assert min(correct) > max(erroneous), (evaluated.exercise, correct, erroneous)
        assert evaluated.separated
    assert evaluated.auc >= 0.95, (evaluated.exercise, evaluated.auc)


def test_body_part_at_fault_has_the_lowest_arm_score_in_most_cases(evaluated):
    hits, cases = evaluated.body_part_hits
    assert cases == 6
    assert hits > cases / 2, (evaluated.exercise, hits, cases)


def test_no_advice_names_an_arm_that_scores_better_than_the_other(evaluated):
    """Table I's labels follow ``assessment.recognise_error``: an arm named by the error
    label scores no better than the other arm (else "unknown"), on every recording."""
    for row in evaluated.rows:
        part = row.predicted.partition(":")[2]
        if part in ("left_arm", "right_arm"):
            other = "right_arm" if part == "left_arm" else "left_arm"
            assert row.body_parts[part] <= row.body_parts[other], (evaluated.exercise, row)


def test_arm_advice_the_scores_contradict_is_unknown(small):
    """``recognise_error`` on a real left-arm error: the left-arm advice with the model's
    own scores; "unknown" (no advice) when the right arm scored lower instead."""
    from poppy_coach.analysis.advice import default_advice
    from poppy_coach.analysis.assessment import recognise_error
    from poppy_coach.analysis.classifier import UNKNOWN

    (model, _), _, _ = small
    recording = read_recording(KERAAL_COPIES / "G3-CTK-E1B1-0.txt.gz")
    poses, scored = model.score(recording)
    percents = model.percent(scored)
    assert percents["left_arm"] < percents["right_arm"]
    report = recognise_error(model, poses, scored, default_advice(), "en", percents)
    assert (report.label, report.body_part) == ("E1", "left_arm") and report.advice
    swapped = dict(percents, left_arm=percents["right_arm"], right_arm=percents["left_arm"])
    report = recognise_error(model, poses, scored, default_advice(), "en", swapped)
    assert report.label == UNKNOWN and report.advice is None


def test_positions_only_evaluation_scores_every_recording_on_positions(small):
    """``evaluate --positions-only``: the demos calibrated on their position scores and the
    erroneous recordings scored on positions (derived orientations), the two apart."""
    (_, _), correct, errors = small
    named = [(f"C-{i}", r) for i, r in enumerate(correct)]
    faulty = [(f"E-{i}", r, e, p) for i, (r, e, p) in enumerate(errors)]
    full = evaluate_exercise("CTK", named, faulty, n_components=4)
    positions = evaluate_exercise("CTK", named, faulty, positions_only=True, n_components=4)
    assert positions.auc >= 0.9, [r.global_score for r in positions.rows]
    assert all(abs(a.global_score - b.global_score) > 0.1
               for a, b in zip(full.erroneous, positions.erroneous))


def test_steps_not_reached_score_zero(small):
    (model, _), _, _ = small
    cal = model.calibration
    pairs = cal.loo_pairs[:40, 0]
    full = cal.percent("global", pairs)
    assert cal.percent("global", pairs, missing=40) == pytest.approx(full / 2)
    # An unknown pair (NaN: its frame occluded) is left out, not failed.
    assert cal.percent("global", np.append(pairs, np.nan)) == pytest.approx(full)


@pytest.fixture(scope="module", params=["CTK", "ELK", "RTK"])
def held_out(request):
    """Per exercise: each correct demo with the model fitted without it (``loo_cores``) and
    that fold's calibration, as in the evaluation; plus the erroneous recordings."""
    from poppy_coach.analysis.calibration import calibration_from

    root, rows = _keraal()
    rows = [r for r in rows if r["exercise"] == request.param]
    correct = [read_recording(root / r["file"]) for r in rows if r["label"] == "correct"]
    errors = [read_recording(root / r["file"]) for r in rows if r["label"] == "error"]
    model, report = ExerciseModel.fit_report(request.param, correct)
    folds = [calibration_from([s for i, s in enumerate(report.loo) if i != k])
             for k in range(len(correct))]
    return model, report, folds, correct, errors


def test_an_incomplete_execution_scores_below_the_full_one_and_the_pass_level(held_out):
    """A correct demo cut to its first half (quarter), scored by a model that never saw
    it: far below the full demo and below the level where an execution passes as an
    expert's (no advice), while the full demos still score above the erroneous ones."""
    model, report, folds, correct, errors = held_out
    for k, recording in enumerate(correct):
        core, fold = report.loo_cores[k], folds[k]
        start = model.start_frame(recording)
        full = level_percents(fold, report.loo[k])
        error_scores = [level_percents(fold, model.score_with(core, e)[1])["global"]
                        for e in errors]
        worst_error = max(error_scores)
        # Above the erroneous recordings (all of them but on ELK, whose weakest demo falls
        # below its mildest error since the global score is the mean of the parts:
        # docs/analysis.md, Table I).
        assert full["global"] > np.median(error_scores), (model.exercise, k, full)
        assert model.exercise == "ELK" or full["global"] > worst_error, (model.exercise, k)
        previous = full["global"]
        row = [f"{model.exercise} C-{k}", f"{full['global']:.1f}"]
        for share in (0.5, 0.25):
            end = start + int(round(share * (recording.n_frames - start)))
            _, scored = model.score_with(core, recording.slice(0, end))
            cut = level_percents(fold, scored)
            assert scored.coverage < share + 0.25, (model.exercise, k, share, scored.coverage)
            assert cut["global"] < min(fold.pass_score, 0.75 * full["global"]), \
                (model.exercise, k, share, cut, full, fold.pass_score)
            assert cut["global"] < previous  # the less is done, the lower the score
            previous = cut["global"]
            # Each level reflects what was not done; so do the segments past the cut.
            assert all(cut[lv] < full[lv] for lv in LEVELS), (model.exercise, k, share, cut)
            past = [s for s, seg in zip(segment_scores(model, scored), model.segments[
                "transitions"] + model.segments["transitions_and_holds"])
                if seg.start >= scored.reached]
            assert past and all(s.score == 0 and s.start == s.end for s in past)
            row.append(f"{cut['global']:.1f}")
        # The table of docs/analysis.md (pytest -s -k incomplete prints it).
        print("| " + " | ".join(row + [f"{fold.pass_score:.1f}", f"{worst_error:.1f}"]) + " |")


def test_classifier_confidence_and_unknown():
    from poppy_coach.analysis.classifier import UNKNOWN, ErrorClassifier

    rng = np.random.default_rng(0)
    centres = {"E1:left_arm": [3, 0, 0], "E1:right_arm": [0, 3, 0], "correct": [0, 0, 0]}
    x = np.concatenate([rng.normal(c, 0.3, (6, 3)) for c in centres.values()])
    y = [label for label in centres for _ in range(6)]
    clf = ErrorClassifier(min_confidence=0.6).fit(x, y)
    assert clf.loo_accuracy_ == 1.0
    p = clf.predict(np.array([3.2, 0.1, 0.0]))
    assert p.label == "E1:left_arm" and p.confidence > 0.6 and p.is_error
    between = clf.predict(np.array([2.0, 2.0, 0.0]))  # as much one arm as the other
    assert between.label == UNKNOWN and between.confidence < 0.6
    arrays, meta = clf.to_arrays()
    back = ErrorClassifier.from_arrays(arrays, json.loads(json.dumps(meta)))
    assert np.allclose(back.probabilities(x), clf.probabilities(x))


def test_the_classifier_learns_the_same_arrays_twice(small):
    """`learn` of the same recordings writes the same model: the SVM's solver has a seed."""
    from poppy_coach.analysis.classifier import CORRECT, ErrorClassifier

    (_, report), _, _ = small
    x = np.array(report.error_features + report.loo_features)
    y = report.error_labels + [CORRECT] * len(report.loo_features)
    first, _ = ErrorClassifier().fit(x, y).to_arrays()
    second, _ = ErrorClassifier().fit(x, y).to_arrays()
    assert all(np.array_equal(first[k], second[k]) for k in first)


@pytest.mark.parametrize("exercise", ["CTK", "ELK", "RTK"])
def test_shipped_models_load_and_assess_without_training(exercise, monkeypatch):
    from poppy_coach.analysis import classifier, gmm
    from poppy_coach.analysis.assessment import assess
    from poppy_coach.paths import MODELS_DIR

    model = ExerciseModel.load(MODELS_DIR / f"{exercise}.npz", exercise=exercise)
    assert model.classifier is not None and len(model.calibration.loo_pairs) > 300

    def no_training(*args, **kwargs):
        raise AssertionError("assessing must not train")

    monkeypatch.setattr(gmm.RiemannianGMM, "fit", no_training)
    monkeypatch.setattr(classifier.ErrorClassifier, "fit", no_training)
    result = assess(model, read_recording(DATA / "G3-CTK-C-1.txt.gz")).to_json()
    assert 0 <= result["global"] <= 100


# -- hostile and corrupt model files (issue: a byte flip or a lying header) ------------------


def test_an_older_model_version_is_refused_with_what_to_do(small, tmp_path):
    (model, _), _, _ = small
    model.save(tmp_path / "good.npz")
    old = _rewrite(tmp_path / "good.npz", tmp_path / "old.npz",
                   lambda a: _meta(a, version=MODEL_VERSION - 1))
    with pytest.raises(ModelError, match="earlier poppy-coach.*poppy-coach learn") as e:
        ExerciseModel.load(old)
    assert str(old) in str(e.value)


@pytest.mark.parametrize("key,value", [("window_seconds", 0), ("window_seconds", -1),
                                       ("pass_score", 1e308), ("band", True),
                                       ("band", "wide"), ("motion_threshold", float("nan"))])
def test_metadata_out_of_range_is_refused_by_key(small, tmp_path, key, value):
    (model, _), _, _ = small
    model.save(tmp_path / "good.npz")
    bad = _rewrite(tmp_path / "good.npz", tmp_path / "bad.npz",
                   lambda a: _meta(a, **{key: value}))
    with pytest.raises(ModelError, match=f"metadata {key}") as e:
        ExerciseModel.load(bad)
    assert str(bad) in str(e.value)


def test_a_header_promising_a_huge_array_is_refused_before_allocating(small, tmp_path):
    (model, _), _, _ = small
    model.save(tmp_path / "good.npz")
    with zipfile.ZipFile(tmp_path / "good.npz") as z:
        members = {m: z.read(m) for m in z.namelist()}
    header = {"descr": "<f8", "fortran_order": False, "shape": (100000, 1000000)}
    buffer = io.BytesIO()
    np.lib.format.write_array_header_1_0(buffer, header)
    members["ideal_means.npy"] = buffer.getvalue() + b"\0" * 64
    bad = tmp_path / "huge.npz"
    with zipfile.ZipFile(bad, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in members.items():
            z.writestr(name, data)
    with pytest.raises(ModelError, match="claims") as e:
        ExerciseModel.load(bad)
    assert "ideal_means" in str(e.value)


def test_a_byte_flipped_in_the_compressed_data_is_a_named_error(small, tmp_path):
    (model, _), _, _ = small
    path = tmp_path / "flipped.npz"
    model.save(path)
    data = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as z:
        info = z.getinfo("ideal_covariances.npy")
    # Inside the member's compressed data, past its local header.
    at = info.header_offset + 30 + len(info.filename) + len(info.extra) + 200
    data[at] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(ModelError) as e:
        ExerciseModel.load(path)
    assert str(path) in str(e.value)


# -- another exercise than the model's (issue: confident advice on a movement never tried) --


def test_another_exercise_is_not_recognised_and_gets_no_advice():
    """Each KERAAL exercise's recordings against the other two exercises' shipped models:
    all flagged as another movement, without advice; no recording of the model's own
    exercise is. Prints the motion agreements
    (``pytest -s -q tests/test_model.py -k another_exercise``)."""
    from poppy_coach.analysis.assessment import assess
    from poppy_coach.paths import MODELS_DIR

    root, rows = _keraal()
    recordings = {r["file"]: read_recording(root / r["file"]) for r in rows}
    for exercise in ("CTK", "ELK", "RTK"):
        model = ExerciseModel.load(MODELS_DIR / f"{exercise}.npz", exercise=exercise)
        by_exercise = {}
        for r in rows:
            a = assess(model, recordings[r["file"]])
            by_exercise.setdefault(r["exercise"], []).append(a.motion_agreement)
            assert a.recognised == (r["exercise"] == exercise), (exercise, r["file"],
                                                                 a.motion_agreement)
            assert a.recognised or a.error is None
        print(f"{exercise} model: motion agreement " + "; ".join(
            f"{ex} {min(v):.2f} to {max(v):.2f}" for ex, v in sorted(by_exercise.items())))


def _twisted_about_the_arm_bones(recording, degrees: float):
    """The recording with every arm joint's orientation turned about its own bone (Kinect
    v2's local y axis): the twist a sensor estimates worst, the positions unchanged."""
    from dataclasses import replace

    from poppy_coach.skeleton.joints import Joint
    from poppy_coach.skeleton.quaternion import qmul

    half = np.radians(degrees) / 2
    twist = np.array([np.cos(half), 0.0, np.sin(half), 0.0])
    orientations = recording.orientations.copy()
    for joint in (Joint.ElbowLeft, Joint.WristLeft, Joint.ElbowRight, Joint.WristRight):
        orientations[:, joint] = qmul(orientations[:, joint], twist)
    return replace(recording, orientations=orientations)


def test_a_twist_about_the_arm_bones_costs_less_with_the_orientation_floor():
    """``DEFAULT_ORIENTATION_REG_COVAR``: the orientations weigh less than the positions, so
    that a twist the sensor gets wrong (KIMORE's people, docs/analysis.md) costs less than
    with the positions' floor on them. Learned from two demos, scored on the third; the cost
    is the fall of its mean pair log-likelihood, in the calibration's own spreads (what the
    percent reads)."""
    from poppy_coach.analysis.model import DEFAULT_REG_COVAR

    demos = [read_recording(KERAAL_COPIES / f"G3-CTK-C-{i}.txt.gz") for i in range(3)]
    twisted = _twisted_about_the_arm_bones(demos[2], 40)
    cost = {}
    for name, hyper in (("positions' floor", {"orientation_reg_covar": DEFAULT_REG_COVAR}),
                        ("orientation floor", {})):
        model = ExerciseModel.fit("CTK", demos[:2], n_components=4, **hyper)
        fall = model.score(demos[2])[1].scores - model.score(twisted)[1].scores
        cost[name] = fall / model.calibration.spread
    for level in ("global", "left_arm", "right_arm"):
        k = LEVELS.index(level)
        assert cost["positions' floor"][k] > 0, (level, cost)  # a cost without the floor
        assert cost["orientation floor"][k] < cost["positions' floor"][k] / 4, (level, cost)
    # The spine's joints are not twisted: neither model moves there.
    assert abs(cost["orientation floor"][LEVELS.index("spine")]) < 0.1, cost
