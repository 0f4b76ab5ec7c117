"""Joint orientations derived from positions, with Kinect v2's convention.

Kinect v2 gives each joint a frame whose y axis runs along the bone from its parent to it
(the root's y axis points to SpineMid). Positions fix that axis; the twist about it is not
observable, so each frame is the parent's frame turned by the smallest rotation that brings
the parent's y axis onto the bone (the root starts from the sensor's frame). For sources with
no orientations (zero quaternions, position-only sensors) this gives consistent quaternions
whose bone axes match Kinect's.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from poppy_coach.skeleton import quaternion
from poppy_coach.skeleton.joints import END_JOINTS, PARENT, Joint, N_JOINTS
from poppy_coach.skeleton.recording import Recording

# Parents before children, so that each joint's frame is built on its parent's.
_ORDER: tuple[Joint, ...] = (
    Joint.SpineBase, Joint.SpineMid, Joint.SpineShoulder, Joint.Neck,
    Joint.ShoulderLeft, Joint.ElbowLeft, Joint.WristLeft, Joint.HandLeft,
    Joint.ShoulderRight, Joint.ElbowRight, Joint.WristRight, Joint.HandRight,
    Joint.HipLeft, Joint.KneeLeft, Joint.AnkleLeft, Joint.HipRight, Joint.KneeRight,
    Joint.AnkleRight,
)
_EPS = 1e-9
# The joints Kinect orients (all but END_JOINTS), as a mask and as indices.
_ORIENTED = np.array([Joint(j) not in END_JOINTS for j in range(N_JOINTS)])
_ORIENTED_INDEX = np.flatnonzero(_ORIENTED)


def bone_directions(positions: np.ndarray) -> np.ndarray:
    """(T, 25, 3) unit vectors along each joint's bone (parent -> joint; root -> SpineMid)."""
    d = np.zeros_like(positions, dtype=float)
    for j, p in PARENT.items():
        d[:, j] = positions[:, j] - positions[:, p]
    d[:, Joint.SpineBase] = positions[:, Joint.SpineMid] - positions[:, Joint.SpineBase]
    norm = np.linalg.norm(d, axis=-1, keepdims=True)
    return np.divide(d, norm, out=np.zeros_like(d), where=norm > _EPS)


def _min_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(T, 3, 3) smallest rotations taking unit vectors a to unit vectors b (Rodrigues)."""
    v = np.cross(a, b)
    c = np.sum(a * b, axis=-1)
    vx = np.zeros(a.shape[:-1] + (3, 3))
    vx[..., 0, 1], vx[..., 0, 2], vx[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    vx[..., 1, 0], vx[..., 2, 0], vx[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    # Opposite vectors have no unique smallest rotation; 1/(1+c) is clamped to stay finite.
    k = 1.0 / np.maximum(1.0 + c, 1e-6)
    return np.eye(3) + vx + (vx @ vx) * k[..., None, None]


def derive_orientations(positions: np.ndarray) -> np.ndarray:
    """(T, 25, 3) positions -> (T, 25, 4) quaternions (w, x, y, z), zero for END_JOINTS."""
    positions = np.asarray(positions, dtype=float)
    n = len(positions)
    bones = bone_directions(positions)
    frames = np.zeros((n, N_JOINTS, 3, 3))
    for j in _ORDER:
        if j == Joint.SpineBase:
            base = np.broadcast_to(np.eye(3), (n, 3, 3))
        else:
            base = frames[:, PARENT[j]]
        frames[:, j] = _min_rotation(base[..., :, 1], bones[:, j]) @ base
    q = np.zeros((n, N_JOINTS, 4))
    q[:, _ORIENTED_INDEX] = quaternion.from_matrix(frames[:, _ORIENTED_INDEX])
    return quaternion.make_sign_continuous(q)


def missing_orientations(orientations: np.ndarray) -> np.ndarray:
    """(T, 25) True where a joint that Kinect orients has no quaternion (zero norm)."""
    return (np.linalg.norm(orientations, axis=-1) < 0.5) & _ORIENTED


def fill_missing_orientations(positions: np.ndarray, orientations: np.ndarray
                              ) -> tuple[np.ndarray, bool]:
    """Replace missing quaternions by derived ones; returns (orientations, whether any was)."""
    missing = missing_orientations(orientations)
    if not missing.any():
        return orientations, False
    filled = np.array(orientations, dtype=float)
    filled[missing] = derive_orientations(positions)[missing]
    return filled, True


def bone_axis_error_degrees(positions: np.ndarray, orientations: np.ndarray) -> np.ndarray:
    """Angle between each quaternion's y axis and the bone from positions, (T, J) degrees.

    NaN where the joint has no orientation. Used to check derived against real orientations.
    """
    absent = np.linalg.norm(orientations, axis=-1) < 0.5
    safe = np.where(absent[..., None], [1.0, 0, 0, 0], orientations)
    y_axes = quaternion.to_matrix(safe)[..., :, 1]
    cos = np.clip(np.sum(y_axes * bone_directions(positions), axis=-1), -1.0, 1.0)
    err = np.degrees(np.arccos(cos))
    err[absent] = np.nan
    return err


def with_derived_orientations(recording: Recording) -> Recording:
    """The recording with its orientations derived from its positions, and marked so: what
    a camera-only source (no orientations) would give; it is then scored on positions."""
    return dataclasses.replace(recording, orientations=derive_orientations(recording.positions),
                               orientations_derived=True)
