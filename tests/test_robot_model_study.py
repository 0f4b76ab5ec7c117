"""`poppy-coach robot-model-study` on the real KERAAL recordings: the model learned from the
robot's own motion next to the human-expert model."""

import re

import pytest

from poppy_coach.cli import main
from poppy_coach.paths import SHARED_DATA_DIR

INDEX = SHARED_DATA_DIR / "keraal" / "index.csv"
pytestmark = [pytest.mark.needs_data, pytest.mark.slow,
              pytest.mark.skipif(not INDEX.is_file(), reason=f"no KERAAL data in {INDEX}")]


def test_the_study_prints_both_models_side_by_side(tmp_path, capsys):
    out = tmp_path / "study.md"
    assert main(["robot-model-study", "--exercise", "CTK", "--demos", "3",
                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert out.read_text() in printed + "\n"
    lines = [line for line in printed.splitlines() if line.startswith("| CTK")]
    assert [("human experts" in line, "robot kinematics" in line) for line in lines] == \
        [(True, False), (False, True)]
    rows = {}
    for line in lines:
        cells = [c.strip() for c in line.strip("|").split("|")]
        hits, cases = map(int, cells[6].split("/"))
        rows["robot" if "robot" in cells[1] else "human"] = (float(cells[4]), hits, cases)
        assert 0.0 <= float(cells[4]) <= 1.0 and cases == 6  # 6 single-arm CTK errors
    # The robot model has never seen a person, yet ranks CTK's correct recordings above its
    # erroneous ones better than chance and finds the arm at fault more often than not.
    auc, hits, cases = rows["robot"]
    assert auc > 0.5 and hits > cases / 2


def test_unknown_exercises_are_a_clear_error(capsys):
    assert main(["robot-model-study", "--exercise", "NOPE"]) == 2
    assert re.search(r"index.csv: no recordings of the chosen exercises", capsys.readouterr().err)


def test_derived_orientations_are_not_kinects():
    """Why a robot model, whose orientations are derived, scores people on derived ones too:
    derived and measured quaternions of the KERAAL recordings are far apart (printed with
    `pytest -s -k derived_orientations`, the figure of docs/robot-model.md)."""
    import csv

    import numpy as np

    from poppy_coach.skeleton.joints import UPPER_BODY
    from poppy_coach.skeleton.orientation import derive_orientations
    from poppy_coach.recordings import read_recording

    angles = []
    for row in csv.DictReader(open(INDEX)):
        rec = read_recording(INDEX.parent / row["file"])
        dot = np.abs(np.sum(rec.orientations * derive_orientations(rec.positions), axis=-1))
        angles.append(np.degrees(2 * np.arccos(np.clip(dot, 0, 1)))[:, list(UPPER_BODY)])
    median = np.median(np.concatenate(angles), axis=0)
    print("derived vs measured orientation, median degrees: " + ", ".join(
        f"{j.name} {m:.0f}" for j, m in zip(UPPER_BODY, median)))
    assert (median > 30).sum() >= len(UPPER_BODY) // 2
