"""Pose features: layout, normalisation, sign consistency, one frame = a row of a sequence."""

from pathlib import Path

import numpy as np
import pytest

from poppy_coach.analysis import features as F
from poppy_coach.recordings import read_recording
from poppy_coach.skeleton.joints import BODY_PARTS, UPPER_BODY, Joint

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def rec():
    return read_recording(DATA / "keraal" / "G3-CTK-C-0.txt.gz")


def test_layout_matches_the_manifolds(rec):
    x = F.recording_features(rec)
    assert x.shape == (rec.n_frames, F.POSE_DIM) == (rec.n_frames, 77)
    assert F.pose_manifold().ambient_dim == F.POSE_DIM
    assert F.time_pose_manifold().ambient_dim == 1 + F.POSE_DIM
    assert F.time_pose_manifold().tangent_dim == 1 + 11 * 6


def test_positions_lie_on_the_canonical_skeleton(rec):
    """Each bone keeps its measured direction and takes its canonical length (in spine
    lengths), SpineShoulder at the origin."""
    x = F.recording_features(rec).reshape(rec.n_frames, 11, 7)[..., 4:]
    at = {j: x[:, UPPER_BODY.index(j)] for j in UPPER_BODY}
    assert np.allclose(at[Joint.SpineShoulder], 0.0)
    p, _ = F.face_sensor(rec.positions, rec.orientations, F.body_yaw(rec.positions))
    for joint, parent, length, (a, b) in F.CANONICAL_BONES:
        bone = at[joint] - at[parent]
        assert np.allclose(np.linalg.norm(bone, axis=-1), length)
        measured = p[:, b] - p[:, a]
        measured /= np.linalg.norm(measured, axis=-1, keepdims=True)
        assert np.allclose(bone / length, measured)


def test_the_body_build_is_not_a_feature(rec):
    """Longer arms, wider shoulders, a bigger person further away: the same pose."""
    p = rec.positions.copy()
    for joint in (Joint.ElbowLeft, Joint.WristLeft, Joint.HandLeft):  # arm 20 % longer
        p[:, joint] = p[:, Joint.ShoulderLeft] + 1.2 * (p[:, joint] - p[:, Joint.ShoulderLeft])
    a = F.pose_features(rec.positions, rec.orientations)
    b = F.pose_features(p, rec.orientations)
    assert np.allclose(a, b)
    c = F.pose_features(rec.positions * 1.3 + [0.5, -0.2, 1.0], rec.orientations)
    assert np.allclose(a, c)


def test_quaternions_unit_and_sign_continuous(rec):
    q = F.recording_features(rec).reshape(rec.n_frames, 11, 7)[..., :4]
    assert np.allclose(np.linalg.norm(q, axis=-1), 1.0)
    assert (np.sum(q[1:] * q[:-1], axis=-1) > 0).all()
    assert (q[0, :, 0] >= 0).all()
    # Flipping input signs at random changes nothing.
    flips = np.where(np.random.default_rng(0).random(rec.orientations.shape[:2]) < 0.5, -1, 1)
    q2 = F.pose_features(rec.positions, rec.orientations * flips[..., None])
    q2 = q2.reshape(q.shape[0], 11, 7)
    assert np.allclose(q2[..., :4], q)


def test_one_frame_equals_the_row_of_a_sequence(rec):
    seq = F.recording_features(rec)
    yaw = F.body_yaw(rec.positions)
    for t in (0, 57, rec.n_frames - 1):
        one = F.pose_features(rec.positions[t], rec.orientations[t], reference=seq[t],
                              yaw=yaw)
        assert one.shape == (F.POSE_DIM,)
        assert np.allclose(one, seq[t])


def test_body_part_factors_pick_the_part_joints():
    m = F.time_pose_manifold()
    for part, joints in BODY_PARTS.items():
        factors = F.body_part_factors(part)
        assert factors[0] == 0
        sub, amb, _ = m.sub_manifold(factors)
        assert sub.ambient_dim == 1 + 7 * len(joints)
    all_parts = set().union(*(F.body_part_factors(p, with_time=False) for p in BODY_PARTS))
    assert all_parts == set(range(22))


def _turned(rec, degrees):
    from scipy.spatial.transform import Rotation

    r = Rotation.from_euler("y", degrees, degrees=True)
    q = rec.orientations.copy()
    has = np.linalg.norm(q, axis=-1) > 0.5
    q[has] = (r * Rotation.from_quat(q[has], scalar_first=True)).as_quat(scalar_first=True)
    return rec.positions @ r.as_matrix().T, q


def test_features_do_not_depend_on_where_the_person_faces(rec):
    a = F.recording_features(rec)
    for degrees in (-25, 10, 40):
        p, q = _turned(rec, degrees)
        assert F.body_yaw(p) == pytest.approx(F.body_yaw(rec.positions) - np.radians(degrees),
                                              abs=1e-9)
        b = F.pose_features(p, q)
        assert np.allclose(a, b, atol=1e-9)
    # Facing the sensor: the hip line lies along the sensor's x axis.
    p, _ = F.face_sensor(rec.positions, rec.orientations, F.body_yaw(rec.positions))
    hips = np.median(p[:, Joint.HipRight] - p[:, Joint.HipLeft], axis=0)
    assert abs(hips[2]) < 1e-3 * abs(hips[0]) + 1e-3 and hips[0] > 0
