#!/usr/bin/env python3
"""How far each arm goes in the demos of every exercise here: the measurement behind
``rest_posture.STILL_ARM_RANGE``.

    .venv/bin/python scripts/still_arms.py

Per exercise (KERAAL, UI-PRMD, KIMORE's experts), the reach of the left and the right arm
(``rest_posture.arm_reaches``: spine lengths from where the arm starts, in the demos' mean
movement) of every correct demo, and for UI-PRMD the range of it over the demos of all but
one person (the models ``cross-subject`` learns), and which arms a model takes as still.
"""

from poppy_coach.analysis.kimore_study import EXPERT
from poppy_coach.analysis.model import demo_movements
from poppy_coach.analysis.rest_posture import STILL_ARM_RANGE, arm_reaches
from poppy_coach.cli.live import kimore_exercise, kimore_tables
from poppy_coach.cli.options import index_rows, read_rows
from poppy_coach.paths import SHARED_DATA_DIR

ARMS = ("left", "right")


def reaches(recordings: list) -> list[float]:
    return arm_reaches(demo_movements(recordings)[0])


def line(name: str, demos: list, subjects: list[str] | None = None) -> str:
    every = reaches(demos)
    text = f"{name:4s} " + "  ".join(
        f"{arm} {r:.2f}{' (still)' if r < STILL_ARM_RANGE else ''}" for arm, r in zip(ARMS, every))
    if subjects:
        without = [reaches([d for d, s in zip(demos, subjects) if s != person])
                   for person in sorted(set(subjects))]
        text += "; without one person: " + "  ".join(
            f"{arm} {min(w[k] for w in without):.2f}-{max(w[k] for w in without):.2f}"
            for k, arm in enumerate(ARMS))
    return text


def main() -> None:
    print(f"an arm is still below {STILL_ARM_RANGE:.2f} spine lengths")
    for source in ("keraal", "uiprmd"):
        items = read_rows(index_rows(SHARED_DATA_DIR / source / "index.csv", None))
        for exercise, rows in sorted(items.items()):
            correct = [(row, r) for row, r in rows if row["label"] == "correct"]
            subjects = [row["subject"] for row, _ in correct] if source == "uiprmd" else None
            print(line(exercise, [r for _, r in correct], subjects), flush=True)
    index, scores = kimore_tables(SHARED_DATA_DIR / "kimore")
    for exercise in sorted({r["exercise"] for r in index}):
        recordings, groups, _ = kimore_exercise(SHARED_DATA_DIR / "kimore", index, scores,
                                                exercise)
        experts = [r for s, r in recordings.items() if groups[s] == EXPERT]
        print(line(exercise, experts), flush=True)


if __name__ == "__main__":
    main()
