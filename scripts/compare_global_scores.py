#!/usr/bin/env python3
"""How to combine the body parts into the global score, judged on people the model never
saw: the measurement behind ``calibration.with_global_of_parts``.

    .venv/bin/python scripts/compare_global_scores.py [INDEX] [MOVEMENT,...] [REG_COVAR]

Runs the leave-one-subject-out evaluation of ``poppy-coach cross-subject`` (default: the
UI-PRMD index in the shared data) and prints, per movement, the detection AUC and the
median score of unseen people's correct executions for four global scores: the joint
log-likelihood of all joints (the model's first level), the mean of the three body parts'
scores (what the model uses), their minimum and their geometric mean, and each body part
alone. REG_COVAR: the GMM's covariance regularisation (default the model's).
"""

import sys
from pathlib import Path

import numpy as np

from poppy_coach.analysis import calibration
from poppy_coach.analysis.cross_subject import (detection_auc, executions_of,
                                                leave_one_subject_out)
from poppy_coach.analysis.features import BODY_PART_NAMES
from poppy_coach.cli.options import index_rows, read_rows
from poppy_coach.paths import SHARED_DATA_DIR

COMBINATIONS = {
    "joint": lambda s: s["global"],
    "mean of parts": lambda s: float(np.mean([s[p] for p in BODY_PART_NAMES])),
    "lowest part": lambda s: min(s[p] for p in BODY_PART_NAMES),
    "geometric mean": lambda s: float(np.exp(np.mean([np.log(max(s[p], 1e-3))
                                                      for p in BODY_PART_NAMES]))),
    **{part: (lambda s, part=part: s[part]) for part in BODY_PART_NAMES},
}


def main() -> None:
    default = SHARED_DATA_DIR / "uiprmd" / "index.csv"
    index = Path(sys.argv[1]) if len(sys.argv) > 1 else default
    movements = sys.argv[2].split(",") if len(sys.argv) > 2 else None
    hyper = {"reg_covar": float(sys.argv[3])} if len(sys.argv) > 3 else {}
    # Keep every level as calibrated: "global" stays the joint log-likelihood's score.
    calibration.with_global_of_parts = dict
    for movement, items in sorted(read_rows(index_rows(index, movements)).items()):
        result = leave_one_subject_out(movement, executions_of(items), **hyper)
        levels = [dict(s.body_parts, **{"global": s.global_score}) for s in result.scores]
        figures = []
        for name, combine in COMBINATIONS.items():
            correct = [combine(v) for v, s in zip(levels, result.scores) if s.correct]
            wrong = [combine(v) for v, s in zip(levels, result.scores) if not s.correct]
            figures.append(f"{name}: AUC {detection_auc(correct, wrong):.3f}, median correct "
                           f"{np.median(correct):.1f} %")
        print(f"{movement}: " + "; ".join(figures), flush=True)


if __name__ == "__main__":
    main()
