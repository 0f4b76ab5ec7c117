"""assess(): the multi-level report and its JSON, through the API and the command line."""

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from poppy_coach.analysis.advice import AdviceBook, default_advice
from poppy_coach.analysis.assessment import assess
from poppy_coach.analysis.model import ExerciseModel
from poppy_coach.errors import InputError
from poppy_coach.recordings import read_recording

DATA = Path(__file__).parent / "data"
KERAAL = DATA / "keraal"


@pytest.fixture
def model_file(small_ctk_model_file):
    """The CTK model of tests/data's copies (conftest: fitted once per session)."""
    return small_ctk_model_file


def _check_schema(j: dict) -> None:
    assert set(j) >= {"file", "global", "body_parts", "segments", "error"}
    assert 0 <= j["global"] <= 100
    assert set(j["body_parts"]) == {"left_arm", "right_arm", "spine"}
    assert all(0 <= v <= 100 for v in j["body_parts"].values())
    assert {s["strategy"] for s in j["segments"]} == {"transitions", "transitions_and_holds"}
    for s in j["segments"]:
        assert 0 <= s["start"] < s["end"] <= j["frames"] and 0 <= s["score"] <= 100
    if j["error"] is not None:
        assert set(j["error"]) == {"label", "body_part", "confidence", "advice"}
        assert 0 <= j["error"]["confidence"] <= 1


def test_assessment_of_a_recording(model_file):
    model = ExerciseModel.load(model_file)
    rec = read_recording(KERAAL / "G3-CTK-E1B2-0.txt.gz")
    a = assess(model, rec)
    j = a.to_json()
    _check_schema(j)
    json.dumps(j)
    # A recording the classifier was trained on: recognised, with its advice.
    assert j["error"]["label"] == "E1" and j["error"]["body_part"] == "right_arm"
    assert j["error"]["advice"] == default_advice().sentence("CTK", "E1", "right_arm")
    assert j["body_parts"]["right_arm"] < j["body_parts"]["left_arm"]
    # Segments of the "transitions and holds" strategy follow each other over the recording.
    both = [s for s in j["segments"] if s["strategy"] == "transitions_and_holds"]
    assert both[0]["start"] == a.start and both[-1]["end"] == rec.n_frames
    assert all(x["end"] >= y["start"] for x, y in zip(both[:-1], both[1:]))
    assert {s["kind"] for s in both} == {"transition", "hold"}


def test_a_correct_demo_outscores_an_erroneous_recording(model_file):
    model = ExerciseModel.load(model_file)
    good = assess(model, read_recording(KERAAL / "G3-CTK-C-1.txt.gz"))
    bad = assess(model, read_recording(KERAAL / "G3-CTK-E1B1-0.txt.gz"))
    assert good.global_score > bad.global_score
    assert good.error is None


def test_start_detection_skips_a_still_lead_in(model_file):
    model = ExerciseModel.load(model_file)
    rec = read_recording(KERAAL / "G3-CTK-C-1.txt.gz")
    import numpy as np
    from poppy_coach.skeleton.recording import Recording
    lead = 40
    idx = np.concatenate([np.zeros(lead, dtype=int), np.arange(rec.n_frames)])
    padded = Recording(np.arange(len(idx)) / 20.0, rec.positions[idx], rec.orientations[idx],
                       rec.tracking[idx], "padded")
    assert assess(model, padded).start >= lead - 10 > assess(model, rec).start


def test_french_advice_and_unknown_language(model_file):
    model = ExerciseModel.load(model_file)
    rec = read_recording(KERAAL / "G3-CTK-E1B1-0.txt.gz")
    assert assess(model, rec, "fr").error.advice == default_advice().sentence(
        "CTK", "E1", "left_arm", "fr")
    with pytest.raises(InputError):
        assess(model, rec, "de")


def test_advice_dictionary_is_complete_and_checked(tmp_path):
    book = default_advice()
    for exercise in ("CTK", "ELK", "RTK"):
        for part in ("left_arm", "right_arm", "both_arms"):
            assert book.sentence(exercise, "E1", part, "en")
            assert book.sentence(exercise, "E1", part, "fr")
    (tmp_path / "a.toml").write_text('[CTK.E1.left_arm]\nen = "Raise it."\n')
    with pytest.raises(InputError, match="CTK.E1.left_arm"):
        AdviceBook.load(tmp_path / "a.toml")


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "poppy_coach.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=120)


def test_cli_assess_json_one_object_per_file(model_file):
    files = [KERAAL / "G3-CTK-C-0.txt.gz", DATA / "kimore" / "JointPosition021214_110744.csv.gz"]
    done = _cli("assess", model_file, *files, "--json")
    assert done.returncode == 0, done.stderr
    lines = done.stdout.strip().splitlines()
    assert len(lines) == 2
    for line, path in zip(lines, files):
        j = json.loads(line)
        assert j["file"] == str(path)
        _check_schema(j)


def test_cli_assess_readable_report_and_bad_model(model_file, tmp_path):
    done = _cli("assess", model_file, KERAAL / "G3-CTK-E1B1-0.txt.gz")
    assert done.returncode == 0 and "left arm" in done.stdout and "transitions" in done.stdout
    (tmp_path / "x.npz").write_text("not a model")
    done = _cli("assess", tmp_path / "x.npz", KERAAL / "G3-CTK-C-0.txt.gz")
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert str(tmp_path / "x.npz") in done.stderr


def test_cli_malformed_recording_and_foreign_model_are_one_line_each(model_file, tmp_path):
    import gzip

    import numpy as np

    rows = gzip.decompress((KERAAL / "G3-CTK-C-0.txt.gz").read_bytes()).decode().splitlines()
    bad = tmp_path / "bad.txt"
    bad.write_text("\n".join(rows[:2] + ["abc " + rows[2].split(" ", 1)[1]] + rows[3:]) + "\n")
    done = _cli("assess", model_file, bad)
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.count("\n") == 1 and str(bad) in done.stderr and "row 3" in done.stderr
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, weights=np.ones(3))
    done = _cli("assess", foreign, KERAAL / "G3-CTK-C-0.txt.gz")
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and str(foreign) in done.stderr


@pytest.mark.slow
def test_cli_learn_from_files_then_assess(tmp_path):
    out = tmp_path / "CTK.npz"
    done = _cli("learn", "--exercise", "CTK", "--components", "3",
                "--correct", *[KERAAL / f"G3-CTK-C-{i}.txt.gz" for i in range(3)],
                "--error", KERAAL / "G3-CTK-E1B1-0.txt.gz", "E1", "left_arm",
                "--error", KERAAL / "G3-CTK-E1B2-0.txt.gz", "E1", "right_arm", "--out", out)
    assert done.returncode == 0, done.stderr
    assert "3 components" in done.stdout and "calibration" in done.stdout
    assert "classifier" in done.stdout
    assert ExerciseModel.load(out, exercise="CTK").gmm.n_components_ == 3
    done = _cli("learn", "--exercise", "CTK", "--correct", KERAAL / "G3-CTK-C-0.txt.gz",
                "--out", out)
    assert done.returncode == 2 and "two correct" in done.stderr and "Traceback" not in done.stderr


@pytest.mark.parametrize("given, expected", [("bic", "bic"), ("BIC", "bic"), ("4", 4)])
def test_cli_learn_components_a_count_or_bic(given, expected):
    from poppy_coach.cli import build_parser

    args = build_parser().parse_args(["learn", "--exercise", "CTK", "--components", given])
    assert args.components == expected


@pytest.mark.slow
def test_cli_evaluate_writes_table_one(tmp_path):
    rows = ["file,exercise,label,error,body_part"]
    rows += [f"{KERAAL}/G3-CTK-C-{i}.txt.gz,CTK,correct,," for i in range(3)]
    rows += [f"{KERAAL}/G3-CTK-E1B{b}-{i}.txt.gz,CTK,error,E1,{part}"
             for b, part in ((1, "left_arm"), (2, "right_arm")) for i in (0, 1)]
    (tmp_path / "index.csv").write_text("\n".join(rows) + "\n")
    out = tmp_path / "table.md"
    done = _cli("evaluate", "--index", tmp_path / "index.csv", "--out", out)
    assert done.returncode == 0, done.stderr
    table = out.read_text()
    assert "### CTK" in table and "detection AUC" in table
    assert table.count("| G3-CTK-") == 7
    csv_lines = out.with_suffix(".csv").read_text().splitlines()
    assert csv_lines[0].startswith("exercise,recording,label") and len(csv_lines) == 8


def test_cli_bad_index_names_file_and_row(tmp_path):
    (tmp_path / "index.csv").write_text("file,exercise\nx.txt,CTK\n")
    done = _cli("learn", "--index", tmp_path / "index.csv")
    assert done.returncode == 2 and "missing column" in done.stderr and "row 1" in done.stderr
    (tmp_path / "index.csv").write_text("file,exercise,label,error,body_part\n"
                                        "x.txt,CTK,wrong,,\n")
    done = _cli("learn", "--index", tmp_path / "index.csv")
    assert done.returncode == 2 and "row 2" in done.stderr


def test_derived_orientations_are_scored_on_positions(model_file):
    """A position-only source (orientations derived: Kinect's bone axes, not its twist) is
    scored on the positions, with their own calibration, and gets no error advice."""
    from poppy_coach.skeleton.orientation import derive_orientations
    from poppy_coach.skeleton.recording import Recording

    model = ExerciseModel.load(model_file)

    def derived(name):
        rec = read_recording(KERAAL / name)
        return Recording(rec.timestamps, rec.positions, derive_orientations(rec.positions),
                         rec.tracking, rec.source, orientations_derived=True)

    good = assess(model, derived("G3-CTK-C-1.txt.gz"))
    bad = assess(model, derived("G3-CTK-E1B2-0.txt.gz"))
    # As good as the held-out experts (scored on positions too) against an error below it.
    assert good.global_score >= model.position_calibration.pass_score > bad.global_score
    assert bad.body_parts["right_arm"] < bad.body_parts["left_arm"]
    assert good.error is None and bad.error is None


def test_segments_follow_each_other_and_unreached_ones_say_so(model_file):
    """Each frame is in one segment (a frame paired with steps on both sides of a boundary
    is not counted twice), and a segment the execution never reached is empty, at the end."""
    from poppy_coach.cli.analysis import _report
    from poppy_coach.phrases import PhraseBook

    model = ExerciseModel.load(model_file)
    rec = read_recording(KERAAL / "G3-CTK-C-1.txt.gz")
    for recording in (rec, rec.slice(0, rec.n_frames // 3)):
        j = assess(model, recording).to_json()
        for strategy in ("transitions", "transitions_and_holds"):
            segs = [s for s in j["segments"] if s["strategy"] == strategy]
            assert all(a["end"] <= b["start"] for a, b in zip(segs[:-1], segs[1:])), segs
        both = [s for s in j["segments"] if s["strategy"] == "transitions_and_holds"]
        assert all(a["end"] == b["start"] for a, b in zip(both[:-1], both[1:])), both
        assert both[0]["start"] == j["start"] and both[-1]["end"] == recording.n_frames
        empty = [s for s in j["segments"] if s["start"] == s["end"]]
        assert all(s["score"] == 0 and s["end"] == recording.n_frames for s in empty)
        text = _report(j, PhraseBook.load("en"))
        assert text.count("not reached") == len(empty)
        assert not re.search(r"\[(\d+)-\1\)", text)  # no "[63-63)"
    assert empty, "a third of the movement leaves segments unreached"


def test_cli_assess_in_french_translates_every_line(model_file):
    done = _cli("assess", model_file, KERAAL / "G3-CTK-E1B1-0.txt.gz", "--language", "fr")
    assert done.returncode == 0, done.stderr
    english = _cli("assess", model_file, KERAAL / "G3-CTK-E1B1-0.txt.gz").stdout
    fr, en = done.stdout.splitlines(), english.splitlines()
    assert len(fr) == len(en) == 5
    words = {"exercise", "starts", "frame", "hold", "holds", "arm", "spine", "error", "on",
             "the", "confidence", "recognised", "not"}
    for line in fr:
        assert not words & set(re.findall(r"[a-z]+", line.split(": ", 1)[-1]
                                          if line.startswith(str(KERAAL)) else line)), line
    assert "bras gauche" in fr[0] and "maintien" in fr[3]
    assert default_advice().sentence("CTK", "E1", "left_arm", "fr") in fr[4]


def test_cli_assess_reads_a_blazepose_file(model_file):
    """``assess`` reads what ``host`` replays: one reader, KERAAL's BlazePose JSON included
    (MediaPipe seeing the same correct execution as G3-CTK-C-0's Kinect)."""
    path = KERAAL / "blazepose" / "G3-CTK-C-0.txt.gz"
    rec = read_recording(path)
    assert rec.meta["format"] == "blazepose" and rec.orientations_derived
    done = _cli("assess", model_file, path, "--json")
    assert done.returncode == 0, done.stderr
    j = json.loads(done.stdout)
    assert j["file"] == str(path) and j["frames"] == rec.n_frames
    _check_schema(j)
    assert j["error"] is None  # positions only: no error advice
