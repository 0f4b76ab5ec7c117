"""The exercise model learned from the robot's own motion, measured on human recordings.

For each exercise: a model learned from the skeletons a person doing the robot's exercise
would show (``move_skeleton.demonstrations``), and, side by side, the model learned from the
human experts, evaluated as ``poppy-coach evaluate`` does (``evaluation.evaluate_exercise``:
each correct recording scored by a model fitted without it). The robot model has seen no
human recording, so every recording is scored by it as it is.

The robot gives bone directions, not Kinect's twist about each bone, so its model's
orientations are derived from positions; a human recording is scored by it with its
orientations derived the same way, which the model scores on the joint positions (its
``position_calibration``), as for any position-only source.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from poppy_coach.analysis.evaluation import ExerciseResult, Row, evaluate_exercise
from poppy_coach.analysis.features import BODY_PART_NAMES
from poppy_coach.analysis.model import ExerciseModel
from poppy_coach.paths import MOTIONS_DIR
from poppy_coach.robot.exercise import load_exercise
from poppy_coach.robot.move_skeleton import demonstrations
from poppy_coach.skeleton.orientation import with_derived_orientations
from poppy_coach.skeleton.recording import Recording

ROBOT_DEMOS = 5

# (name, recording, label, error, body part) of the human recordings of one exercise
Labelled = tuple[str, Recording, str, str, str]


@dataclass(frozen=True)
class StudyLine:
    exercise: str
    model: str  # what the model was learned from
    result: ExerciseResult
    learn_seconds: float


def score_recordings(model: ExerciseModel, recordings: list[Labelled]) -> ExerciseResult:
    """Every recording scored by ``model``, with derived orientations, in Table I's rows."""
    rows = []
    for name, recording, label, error, part in recordings:
        percent = model.percent(model.score(with_derived_orientations(recording))[1])
        rows.append(Row(name, label, error, part, percent["global"],
                        {p: percent[p] for p in BODY_PART_NAMES}, "n/a", 0.0))
    return ExerciseResult(model.exercise, rows, [])


def robot_line(exercise: str, recordings: list[Labelled], directory: str | Path = MOTIONS_DIR,
               count: int = ROBOT_DEMOS, seed: int = 0, mirror: bool = True) -> StudyLine:
    """The robot-kinematics model of ``exercise`` (its exercise file in ``directory``)."""
    started = time.perf_counter()
    demos = demonstrations(load_exercise(exercise, directory), count, seed, directory, mirror)
    result = score_recordings(ExerciseModel.fit(exercise, demos), recordings)
    what = f"robot kinematics, {count} synthetic demos" + ("" if mirror else ", NOT mirrored")
    return StudyLine(exercise, what, result, time.perf_counter() - started)


def human_line(exercise: str, recordings: list[Labelled]) -> StudyLine:
    """The human-expert model, evaluated as ``poppy-coach evaluate`` does."""
    correct = [(n, r) for n, r, label, _, _ in recordings if label == "correct"]
    errors = [(n, r, e, p) for n, r, label, e, p in recordings if label != "correct"]
    started = time.perf_counter()
    result = evaluate_exercise(exercise, correct, errors)
    return StudyLine(exercise, f"human experts, {len(correct)} demos (leave-one-out)", result,
                     time.perf_counter() - started)


def study(recordings: dict[str, list[Labelled]], directory: str | Path = MOTIONS_DIR,
          count: int = ROBOT_DEMOS, seed: int = 0, unmirrored: bool = False) -> list[StudyLine]:
    """Both models of each exercise (and, with ``unmirrored``, the robot model without the
    mirror, to check that choice) on its human recordings."""
    lines = []
    for exercise, items in sorted(recordings.items()):
        lines.append(human_line(exercise, items))
        lines.append(robot_line(exercise, items, directory, count, seed))
        if unmirrored:
            lines.append(robot_line(exercise, items, directory, count, seed, mirror=False))
    return lines


def to_markdown(lines: list[StudyLine]) -> str:
    out = ["| exercise | model learned from | correct % (mean) | erroneous % (mean) | "
           "detection AUC | every correct above every error | faulty arm lowest | "
           "learn + score s |",
           "|---|---|---:|---:|---:|---|---:|---:|"]
    for line in lines:
        r = line.result
        hits, cases = r.body_part_hits
        out.append(f"| {line.exercise} | {line.model} | "
                   f"{np.mean([x.global_score for x in r.correct]):.1f} | "
                   f"{np.mean([x.global_score for x in r.erroneous]):.1f} | {r.auc:.2f} | "
                   f"{'yes' if r.separated else 'no'} | {hits}/{cases} | "
                   f"{line.learn_seconds:.0f} |")
    return "\n".join(out)
