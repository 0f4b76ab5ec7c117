#!/usr/bin/env python3
"""How much the joint orientations should weigh: the measurement behind
``model.DEFAULT_ORIENTATION_REG_COVAR`` (the covariance floor of the orientations' tangent
coordinates, radians^2; the positions' is ``DEFAULT_REG_COVAR``).

    .venv/bin/python scripts/compare_orientation_floor.py FLOOR[,FLOOR...] [kimore,keraal,uiprmd]

For each floor, on the data sets named (default all three):
  - KIMORE: the experts -> the 19 others study (``poppy-coach kimore-study``, offline
    scores only): Spearman's rho with the clinical total score per exercise (p-value);
  - KERAAL: Table I (``poppy-coach evaluate``): detection AUC per exercise, and the weakest
    correct and strongest erroneous global score;
  - UI-PRMD: leave one subject out (``poppy-coach cross-subject``): detection AUC per
    movement (positions only there, so the floor changes only how EM groups the frames).
"""

import sys

from poppy_coach.analysis.cross_subject import executions_of, leave_one_subject_out
from poppy_coach.analysis.evaluation import evaluate_exercise, labelled
from poppy_coach.analysis.kimore_study import study_exercise
from poppy_coach.cli.live import kimore_exercise, kimore_tables
from poppy_coach.cli.options import index_rows, read_rows
from poppy_coach.paths import SHARED_DATA_DIR


def kimore(floor: float) -> str:
    root = SHARED_DATA_DIR / "kimore"
    index, scores = kimore_tables(root)
    out = []
    for exercise in sorted({r["exercise"] for r in index}):
        recordings, groups, clinical = kimore_exercise(root, index, scores, exercise)
        result, _ = study_exercise(exercise, recordings, groups, clinical, live=False,
                                   orientation_reg_covar=floor)
        rho, p, n = result.spearman("offline")
        out.append(f"{exercise} {rho:+.2f} (p={p:.2f}, n={n})")
    return "KIMORE rho " + ", ".join(out)


def keraal(floor: float) -> str:
    out = []
    for exercise, items in sorted(read_rows(index_rows(
            SHARED_DATA_DIR / "keraal" / "index.csv", None)).items()):
        result = evaluate_exercise(exercise, *labelled(items), orientation_reg_covar=floor)
        weakest = min(r.global_score for r in result.correct)
        strongest = max(r.global_score for r in result.erroneous)
        out.append(f"{exercise} {result.auc:.2f} ({weakest:.1f} / {strongest:.1f})")
    return "KERAAL AUC (weakest correct / strongest error) " + ", ".join(out)


def uiprmd(floor: float) -> str:
    out = []
    for movement, items in sorted(read_rows(index_rows(
            SHARED_DATA_DIR / "uiprmd" / "index.csv", None)).items()):
        result = leave_one_subject_out(movement, executions_of(items),
                                       orientation_reg_covar=floor)
        out.append(f"{movement} {result.auc:.2f}")
    return "UI-PRMD AUC " + ", ".join(out)


def main() -> None:
    floors = [float(f) for f in sys.argv[1].split(",")]
    sets = sys.argv[2].split(",") if len(sys.argv) > 2 else ["kimore", "keraal", "uiprmd"]
    measures = {"kimore": kimore, "keraal": keraal, "uiprmd": uiprmd}
    for floor in floors:
        print(f"floor {floor:g}: " + "; ".join(measures[s](floor) for s in sets), flush=True)


if __name__ == "__main__":
    main()
