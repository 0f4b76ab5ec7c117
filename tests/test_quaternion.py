"""The one quaternion module: products and sign continuity, on real orientations."""

from __future__ import annotations

import numpy as np

from poppy_coach.recordings import read_recording
from poppy_coach.skeleton import quaternion
from poppy_coach.skeleton.joints import END_JOINTS
from conftest import KERAAL_COPIES


def _one_by_one(q: np.ndarray) -> np.ndarray:
    """Sign continuity written as its definition: each quaternion into the hemisphere of the
    (already aligned) one before it."""
    q = np.array(q, dtype=float)
    for i in range(1, len(q)):
        flip = np.sum(q[i] * q[i - 1], axis=-1) < 0
        q[i][flip] *= -1
    return q


def test_sign_continuity_restores_flipped_real_orientations():
    rec = read_recording(KERAAL_COPIES / "G3-CTK-C-0.txt.gz")
    q = rec.orientations
    rng = np.random.default_rng(0)
    flipped = q * rng.choice([-1.0, 1.0], size=q.shape[:2])[..., None]
    flipped[40:43, 5] = 0.0  # a joint without orientation for a few frames
    out = quaternion.make_sign_continuous(flipped)
    np.testing.assert_array_equal(out, _one_by_one(flipped))
    oriented = [j for j in range(q.shape[1]) if j not in END_JOINTS]
    dots = np.sum(out[1:, oriented] * out[:-1, oriented], axis=-1)
    assert (dots >= 0).all()
    np.testing.assert_array_equal(np.abs(out), np.abs(flipped))  # signs only
    along_axis_1 = quaternion.make_sign_continuous(np.swapaxes(flipped, 0, 1), axis=1)
    np.testing.assert_array_equal(np.swapaxes(along_axis_1, 0, 1), out)


def test_product_with_the_conjugate_is_the_identity_and_matches_the_rotation_matrices():
    q = read_recording(KERAAL_COPIES / "G3-CTK-C-0.txt.gz").orientations[:50].reshape(-1, 4)
    q = q[np.linalg.norm(q, axis=-1) > 0.5]  # the joints Kinect orients
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)  # the files keep 7 digits
    np.testing.assert_allclose(quaternion.qmul(q, quaternion.qconj(q)),
                               np.broadcast_to([1.0, 0, 0, 0], q.shape), atol=1e-12)
    a, b = q[:-1], q[1:]
    np.testing.assert_allclose(quaternion.to_matrix(quaternion.qmul(a, b)),
                               quaternion.to_matrix(a) @ quaternion.to_matrix(b), atol=1e-12)


def test_sign_align_puts_each_real_orientation_in_the_hemisphere_of_its_reference():
    q = read_recording(KERAAL_COPIES / "G3-CTK-C-0.txt.gz").orientations[:50, :11]
    reference = q[0]
    flipped = -q
    out = quaternion.sign_align(flipped, reference)
    assert (np.sum(out * reference, axis=-1) >= 0).all()
    np.testing.assert_array_equal(np.abs(out), np.abs(q))  # signs only
