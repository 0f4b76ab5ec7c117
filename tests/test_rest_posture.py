"""The trunk's rest posture, and a still arm's, are taken out of the pose; a lean or an arm
moved during the movement is not."""

import csv
import dataclasses

import numpy as np
import pytest

from poppy_coach.analysis.features import POSE_DIM, recording_features
from poppy_coach.analysis.live_agreement import compare_with_offline
from poppy_coach.analysis.model import ExerciseModel
from poppy_coach.analysis.rest_posture import (ARM_JOINTS, REST_FRAMES, TRUNK_JOINTS,
                                               from_rest, position_columns, rest_offset)
from poppy_coach.skeleton.joints import Joint
from poppy_coach.skeleton.recording import Recording
from poppy_coach.paths import MODELS_DIR
from poppy_coach.recordings import read_recording
from conftest import DATA_DIR, KERAAL_COPIES


def _turned(recording: Recording, joints: tuple[Joint, ...], pivot: Joint,
            axes: tuple[int, int], degrees: np.ndarray) -> Recording:
    """The recording with ``joints`` turned about ``pivot`` by ``degrees[t]``, in the plane
    of the sensor's ``axes`` (from the first towards the second)."""
    p = recording.positions.copy()
    cos, sin = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    centre = p[:, pivot]
    u, w = axes
    for joint in joints:
        v = p[:, joint] - centre
        turned = v.copy()
        turned[:, u] = v[:, u] * cos - v[:, w] * sin
        turned[:, w] = v[:, u] * sin + v[:, w] * cos
        p[:, joint] = centre + turned
    return dataclasses.replace(recording, positions=p)


def _leaned(recording: Recording, degrees: np.ndarray) -> Recording:
    """The spine and head turned forward about SpineShoulder (about the sensor's x axis): a
    slumped trunk, arms as they were."""
    return _turned(recording, (Joint.SpineMid, Joint.Neck, Joint.Head), Joint.SpineShoulder,
                   (1, 2), degrees)


def _during(model: ExerciseModel, recording: Recording, degrees: float, frames: int
            ) -> np.ndarray:
    """Per frame, an angle reached during the movement: 0 until twice the rest's frames
    after the detected start, then rising to ``degrees`` over ``frames`` frames."""
    since = np.arange(recording.n_frames) - model.start_frame(recording) - 2 * REST_FRAMES
    return degrees * np.clip(since / frames, 0.0, 1.0)


@pytest.fixture(scope="module")
def ctk():
    return ExerciseModel.load(MODELS_DIR / "CTK.npz")


@pytest.fixture(scope="module")
def execution():
    return read_recording(KERAAL_COPIES / "G3-CTK-E1B1-0.txt.gz")


def test_only_the_trunk_is_taken_relative_to_its_rest(execution):
    poses = recording_features(execution)
    start = 7
    relative = from_rest(poses, start)
    trunk = position_columns()
    others = np.setdiff1d(np.arange(POSE_DIM), trunk)
    np.testing.assert_array_equal(relative[:, others], poses[:, others])
    np.testing.assert_allclose(np.median(relative[start:start + REST_FRAMES, trunk], axis=0),
                               0.0, atol=1e-12)
    # The offset is the same for every frame: the trunk's motion is kept as it was.
    np.testing.assert_allclose(np.diff(relative[:, trunk], axis=0),
                               np.diff(poses[:, trunk], axis=0), atol=1e-12)
    assert np.count_nonzero(rest_offset(poses[start:])) == len(trunk)


def test_a_person_sitting_leaned_scores_as_one_sitting_straight(ctk, execution):
    """A trunk held 15 degrees forward from the start to the end is how this person sits,
    not an error of the movement: every score is unchanged."""
    straight = ctk.percent(ctk.score(execution)[1])
    leaned = ctk.percent(ctk.score(_leaned(execution, np.full(execution.n_frames, 15.0)))[1])
    for level, value in straight.items():
        assert leaned[level] == pytest.approx(value, abs=1.0), level


def test_a_trunk_leaning_during_the_movement_lowers_the_spine_score(ctk, execution):
    """The same 15 degrees reached during the movement (a compensation) is still an error of
    the spine, and of the spine only."""
    straight = ctk.percent(ctk.score(execution)[1])
    leaning = ctk.percent(ctk.score(_leaned(execution, _during(ctk, execution, 15.0, 40)))[1])
    assert leaning["spine"] < straight["spine"] - 30, (straight, leaning)
    for arm in ("left_arm", "right_arm"):
        assert leaning[arm] == pytest.approx(straight[arm], abs=1.0), arm


LEFT_ARM = (Joint.ElbowLeft, Joint.WristLeft, Joint.HandLeft, Joint.HandTipLeft,
            Joint.ThumbLeft)


def _arm_turned(recording: Recording, degrees: np.ndarray) -> Recording:
    """The left arm turned away from the body about the left shoulder (about the sensor's z
    axis, in the frontal plane)."""
    return _turned(recording, LEFT_ARM, Joint.ShoulderLeft, (0, 1), degrees)


@pytest.fixture(scope="module")
def abduction():
    """UI-PRMD m07 (right shoulder abduction, the left arm hanging still): a model learned
    from two people's correct repetitions, and a third person's correct one."""
    rows = [r for r in csv.DictReader(open(DATA_DIR / "uiprmd" / "index.csv"))
            if r["label"] == "correct"]
    read = {r["file"]: read_recording(DATA_DIR / "uiprmd" / r["file"]) for r in rows}
    demos = [read[r["file"]] for r in rows if r["subject"] != "s03"]
    model = ExerciseModel.fit("m07", demos, subjects=[r["subject"] for r in rows
                                                      if r["subject"] != "s03"])
    return model, next(read[r["file"]] for r in rows if r["subject"] == "s03")


def test_the_arm_a_movement_leaves_still_is_taken_relative_to_its_rest(abduction, ctk):
    model, _ = abduction
    assert model.rest_joints == TRUNK_JOINTS + ARM_JOINTS[0]  # the left arm, not the right
    assert ctk.rest_joints == TRUNK_JOINTS  # both arms move in every KERAAL exercise


def test_a_still_arm_held_away_from_the_start_costs_nothing(abduction):
    """How a person lets the still arm hang (10 degrees out, from start to end) is posture:
    every score stays within a point."""
    model, execution = abduction
    straight = model.percent(model.score(execution)[1])
    held = model.percent(model.score(_arm_turned(execution,
                                                 np.full(execution.n_frames, 10.0)))[1])
    for level, value in straight.items():
        assert held[level] == pytest.approx(value, abs=1.0), level


def test_a_still_arm_moved_during_the_movement_lowers_its_score(abduction):
    """The same arm lifted 20 degrees during the movement (a compensation) costs the left
    arm, not the right."""
    model, execution = abduction
    straight = model.percent(model.score(execution)[1])
    moved = model.percent(model.score(_arm_turned(execution, _during(model, execution, 20.0,
                                                                     30)))[1])
    assert moved["left_arm"] < straight["left_arm"] - 30, (straight, moved)
    assert moved["right_arm"] == pytest.approx(straight["right_arm"], abs=1.0)


def test_the_live_assessor_takes_the_still_arm_from_its_rest_too(abduction):
    """Live, the repetition's rest is the model's joints' too: the held-away arm scores as
    offline (UI-PRMD has no orientations: positions only, as `assess` does)."""
    model, execution = abduction
    held = _arm_turned(execution, np.full(execution.n_frames, 10.0))
    agreement = compare_with_offline(model, held, positions_only=True)
    (live,) = agreement.repetitions
    assert live.body_parts["left_arm"] == pytest.approx(
        agreement.offline.body_parts["left_arm"], abs=10.0)
