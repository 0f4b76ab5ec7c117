#!/usr/bin/env python3
"""Bone lengths of the people in the shared recordings, in spine lengths (SpineMid to
SpineShoulder): the measurement behind ``features.CANONICAL_BONES``.

    .venv/bin/python scripts/bone_lengths.py [SHARED_DATA_DIR]

Prints, per person (one correct recording each: UI-PRMD s01-s05, KIMORE's Es1 subjects,
KERAAL's participant), the median length of each bone over the recording, then the median
over people and the coefficient of variation between people.
"""

import csv
import sys
from pathlib import Path

import numpy as np

from poppy_coach.analysis.features import spine_length
from poppy_coach.paths import SHARED_DATA_DIR
from poppy_coach.recordings import read_recording
from poppy_coach.skeleton.joints import PARENT, UPPER_BODY, Joint


def people(root: Path) -> list[tuple[str, Path]]:
    out = [(f"uiprmd {r['subject']}", root / "uiprmd" / r["file"])
           for r in csv.DictReader(open(root / "uiprmd" / "index.csv"))
           if r["label"] == "correct" and r["rep"] == "1" and r["exercise"] == "m07"]
    out += [(f"kimore {r['subject']}", root / "kimore" / r["position"])
            for r in csv.DictReader(open(root / "kimore" / "index.csv")) if r["exercise"] == "Es1"]
    return out + [("keraal G3", root / "keraal" / "kinect" / "CTK" / "G3-CTK-C-0.txt")]


def main() -> None:
    root = Path(sys.argv[1]) if len(sys.argv) > 1 else SHARED_DATA_DIR
    bones = [j for j in UPPER_BODY if j != Joint.SpineMid]
    print("person", *(f"{PARENT[j].name}-{j.name}" for j in bones), sep="\t")
    table = []
    for name, path in people(root):
        p = read_recording(path).positions
        spine = np.median(spine_length(p))
        table.append([np.median(np.linalg.norm(p[:, j] - p[:, PARENT[j]], axis=-1)) / spine
                      for j in bones])
        print(name, *(f"{v:.2f}" for v in table[-1]), sep="\t")
    table = np.array(table)
    print("median", *(f"{v:.2f}" for v in np.median(table, axis=0)), sep="\t")
    print("cv", *(f"{v:.2f}" for v in table.std(axis=0) / table.mean(axis=0)), sep="\t")


if __name__ == "__main__":
    main()
