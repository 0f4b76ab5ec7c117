#!/usr/bin/env python3
"""Which joints to take relative to their rest posture: the measurement behind
``rest_posture.TRUNK_JOINTS`` and ``rest_posture.still_arm_joints``.

    .venv/bin/python scripts/compare_rest_variants.py [VARIANT,...]

For each variant (default: all), the joints whose positions ``rest_posture.from_rest``
takes relative to their rest (the median of the first ``REST_FRAMES`` frames from the
detected start), it prints the leave-one-subject-out detection AUC of every UI-PRMD
movement (as ``poppy-coach cross-subject``) and the KERAAL Table I detection AUC of every
exercise (as ``poppy-coach evaluate``). Variants: none, trunk (SpineMid, Neck), kept
(trunk and shoulders), still-arms (kept, and the arm each model's demos leave still: the
code's choice), left-arm (kept, and the left arm in every exercise: UI-PRMD's other arm,
m08's included), arms (the arm joints but the shoulders), every (every feature joint), and
fading-0.25 / fading-0.5 (the kept joints, and each arm joint's rest taken out only near
it: weighted by exp(-d^2 / 2 s^2), d its distance from its rest, s 0.25 or 0.5 spine
lengths, so that a raised arm keeps its place). Every variant but still-arms fixes the
joints for every exercise.
"""

import sys

import numpy as np

from poppy_coach.analysis import model, rest_posture
from poppy_coach.analysis.cross_subject import executions_of, leave_one_subject_out
from poppy_coach.analysis.evaluation import evaluate_exercise, labelled
from poppy_coach.analysis.features import FEATURE_JOINTS
from poppy_coach.cli.options import index_rows, read_rows
from poppy_coach.paths import SHARED_DATA_DIR
from poppy_coach.skeleton.joints import Joint

TRUNK = (Joint.SpineMid, Joint.Neck)
SHOULDERS = (Joint.ShoulderLeft, Joint.ShoulderRight)
VARIANTS = {
    "none": (),
    "trunk": TRUNK,
    "kept": rest_posture.TRUNK_JOINTS,
    "arms": tuple(j for j in FEATURE_JOINTS if j not in TRUNK + SHOULDERS
                  and j != Joint.SpineShoulder),
    "every": tuple(j for j in FEATURE_JOINTS if j != Joint.SpineShoulder),  # the origin
    # UI-PRMD's still arm taken from its rest in every movement, m08's included.
    "left-arm": rest_posture.TRUNK_JOINTS + rest_posture.ARM_JOINTS[0],
}


FADING = {"fading-0.25": 0.25, "fading-0.5": 0.5}


def fading_from_rest(scale: float):
    """``rest_posture.from_rest`` with the arms' rest taken out near it only (``FADING``);
    it takes the trunk's and the arms' columns itself, whatever joints the model passes."""
    arms = rest_posture.position_columns(VARIANTS["arms"]).reshape(-1, 3)
    trunk = rest_posture.position_columns()

    def from_rest(poses: np.ndarray, start: int = 0, joints=None) -> np.ndarray:
        rest = np.median(poses[start:start + rest_posture.REST_FRAMES], axis=0)
        out = np.array(poses, dtype=float)
        out[:, trunk] -= rest[trunk]
        distance = np.linalg.norm(poses[:, arms] - rest[arms], axis=2)
        out[:, arms] -= np.exp(-0.5 * (distance / scale) ** 2)[:, :, None] * rest[arms]
        return out
    return from_rest


def uiprmd_aucs() -> list[str]:
    items = read_rows(index_rows(SHARED_DATA_DIR / "uiprmd" / "index.csv", None))
    return [f"{movement} {leave_one_subject_out(movement, executions_of(rows)).auc:.2f}"
            for movement, rows in sorted(items.items())]


def keraal_aucs() -> list[str]:
    items = read_rows(index_rows(SHARED_DATA_DIR / "keraal" / "index.csv", None))
    return [f"{exercise} {evaluate_exercise(exercise, *labelled(rows)).auc:.2f}"
            for exercise, rows in sorted(items.items())]


def main() -> None:
    names = (sys.argv[1].split(",") if len(sys.argv) > 1
             else list(VARIANTS) + ["still-arms"] + list(FADING))
    kept = model.from_rest, model.TRUNK_JOINTS, model.still_arm_joints
    for name in names:
        model.from_rest, model.TRUNK_JOINTS, model.still_arm_joints = kept
        if name in FADING:
            model.from_rest = fading_from_rest(FADING[name])
        if name != "still-arms":
            # The model's rest joints are its TRUNK_JOINTS and its still arms' at each fit.
            model.TRUNK_JOINTS = VARIANTS.get(name, rest_posture.TRUNK_JOINTS)
            model.still_arm_joints = lambda movements: ()
        print(f"{name}: UI-PRMD {', '.join(uiprmd_aucs())}; KERAAL {', '.join(keraal_aucs())}",
              flush=True)


if __name__ == "__main__":
    main()
