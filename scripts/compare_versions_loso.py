#!/usr/bin/env python3
"""Leave one subject out on UI-PRMD, runnable on any version of the model code, to compare
versions on people the model never learned from:

    .venv/bin/python scripts/compare_versions_loso.py      # in each version's checkout

Each fold learns from the first 3 correct repetitions of every other person (version 2's
learning grew as N^2.4 and the subjects argument did not exist: it is passed when the
version has it) and prints per movement the detection AUC and the median scores of the
held-out person's correct and erroneous executions.
"""
import csv
import inspect

import numpy as np

from poppy_coach.analysis.model import ExerciseModel
from poppy_coach.paths import SHARED_DATA_DIR
from poppy_coach.recordings import read_recording
root = SHARED_DATA_DIR / "uiprmd"
rows = list(csv.DictReader(open(root / "index.csv")))
has_subjects = "subjects" in inspect.signature(ExerciseModel.fit_report).parameters
def auc(c, e):
    c = np.array(c)[:, None]
    e = np.array(e)[None, :]
    return float(np.mean((c > e) + 0.5 * (c == e)))
aucs, meds = [], []
for m in ("m07", "m08", "m09", "m10"):
    recs = {r["file"]: read_recording(root / r["file"]) for r in rows if r["exercise"] == m}
    mine = [r for r in rows if r["exercise"] == m]
    c, e = [], []
    for s in sorted({r["subject"] for r in mine}):
        train = [r for r in mine
                 if r["label"] == "correct" and r["subject"] != s and int(r["rep"]) <= 3]
        kw = {"subjects": [r["subject"] for r in train]} if has_subjects else {}
        model = ExerciseModel.fit(m, [recs[r["file"]] for r in train], **kw)
        for r in mine:
            if r["subject"] == s:
                g = model.percent(model.score(recs[r["file"]])[1])["global"]
                (c if r["label"] == "correct" else e).append(g)
    aucs.append(auc(c, e))
    meds.append(np.median(c))
    print(f"{m}: AUC {aucs[-1]:.2f}, median unseen correct {meds[-1]:.1f} %, "
          f"erroneous {np.median(e):.1f} %", flush=True)
print(f"mean AUC {np.mean(aucs):.2f}; median correct {min(meds):.1f}-{max(meds):.1f} %")
