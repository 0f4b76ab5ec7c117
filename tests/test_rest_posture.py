"""The trunk's rest posture is taken out of the pose; a lean during the movement is not."""

import dataclasses

import numpy as np
import pytest

from poppy_coach.analysis.features import POSE_DIM, recording_features
from poppy_coach.analysis.model import ExerciseModel
from poppy_coach.analysis.rest_posture import REST_FRAMES, from_rest, rest_offset, trunk_columns
from poppy_coach.skeleton.joints import Joint
from poppy_coach.skeleton.recording import Recording
from poppy_coach.paths import MODELS_DIR
from poppy_coach.recordings import read_recording
from conftest import KERAAL_COPIES


def _leaned(recording: Recording, degrees: np.ndarray) -> Recording:
    """The recording with the spine and head turned forward about SpineShoulder by
    ``degrees[t]`` (about the sensor's x axis): a slumped trunk, arms as they were."""
    p = recording.positions.copy()
    a = np.radians(degrees)[:, None]
    top = p[:, Joint.SpineShoulder]
    for joint in (Joint.SpineMid, Joint.Neck, Joint.Head):
        v = p[:, joint] - top
        y = v[:, 1:2] * np.cos(a) - v[:, 2:3] * np.sin(a)
        z = v[:, 1:2] * np.sin(a) + v[:, 2:3] * np.cos(a)
        p[:, joint] = top + np.concatenate([v[:, :1], y, z], axis=1)
    return dataclasses.replace(recording, positions=p)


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
    trunk = trunk_columns()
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
    start = ctk.start_frame(execution)
    degrees = 15.0 * np.clip((np.arange(execution.n_frames) - start - 2 * REST_FRAMES) / 40,
                             0.0, 1.0)
    leaning = ctk.percent(ctk.score(_leaned(execution, degrees))[1])
    assert leaning["spine"] < straight["spine"] - 30, (straight, leaning)
    for arm in ("left_arm", "right_arm"):
        assert leaning[arm] == pytest.approx(straight[arm], abs=1.0), arm
