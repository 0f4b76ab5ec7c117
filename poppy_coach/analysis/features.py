"""Pose features of the KERAAL method and the manifold they live on.

A pose is the 11 ``UPPER_BODY`` joints, each as (orientation quaternion w,x,y,z, position):
positions relative to SpineShoulder on a canonical skeleton (each bone redrawn with its
measured direction and a fixed length, in spine lengths: ``CANONICAL_BONES``), so that people
of different sizes, builds and places in front of the sensor compare; quaternions
sign-consistent (one hemisphere per joint), so that means and filters of them are valid.
Both are first turned about the vertical so that the hips face the sensor (``body_yaw``):
the paper's features assume the person sits square to the sensor.

Flat layout of one pose (``POSE_DIM`` = 77 values), joint by joint in ``UPPER_BODY`` order:
    [qw, qx, qy, qz, px, py, pz] * 11
Its manifold is (S^3 x R^3)^11 (``pose_manifold()``); the model's manifold puts time in
front: R x (S^3 x R^3)^11 (``time_pose_manifold()``), factor 0 being time.

Every function works on one frame (joint axis first) as well as on a sequence (time first),
so that a live assessor can compute features frame by frame.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from poppy_coach.analysis.manifold import Euclidean, ProductManifold, Sphere3
from poppy_coach.skeleton import quaternion
from poppy_coach.skeleton.joints import BODY_PARTS, N_JOINTS, UPPER_BODY, Joint
from poppy_coach.skeleton.recording import Recording

FEATURE_JOINTS: tuple[Joint, ...] = UPPER_BODY
N_FEATURE_JOINTS = len(FEATURE_JOINTS)
JOINT_DIM = 7  # quaternion (4) + position (3)
POSE_DIM = N_FEATURE_JOINTS * JOINT_DIM
BODY_PART_NAMES: tuple[str, ...] = ("left_arm", "right_arm", "spine")
_IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


# The skeleton every body is redrawn on: (joint, parent, length in spine lengths, the pair
# of joints whose direction the bone takes). Lengths are near the medians measured on
# KERAAL, KIMORE and UI-PRMD people, one length for both sides (`scripts/bone_lengths.py`
# prints shoulder 0.73/0.75, upper arm 1.17/1.14, forearm 1.05/1.05; arms and shoulders
# vary by 9-10 % between people, the neck by 1 %); the hand's 0.25 is not measured there
# (it prints 0.32, UI-PRMD's hands at 0). Redrawing each bone with its
# measured direction and the canonical length keeps the movement (every bone's direction)
# and drops the body (arm length, shoulder width), which otherwise reads as a posture
# difference: an unseen person's correct execution scored like an error before this. The
# hand takes the forearm's direction: Kinect's hand joint is noisy, and UI-PRMD's sits on
# the wrist.
CANONICAL_BONES: tuple[tuple[Joint, Joint, float, tuple[Joint, Joint]], ...] = (
    (Joint.SpineMid, Joint.SpineShoulder, 1.0, (Joint.SpineShoulder, Joint.SpineMid)),
    (Joint.Neck, Joint.SpineShoulder, 0.33, (Joint.SpineShoulder, Joint.Neck)),
    (Joint.ShoulderLeft, Joint.SpineShoulder, 0.75, (Joint.SpineShoulder, Joint.ShoulderLeft)),
    (Joint.ElbowLeft, Joint.ShoulderLeft, 1.15, (Joint.ShoulderLeft, Joint.ElbowLeft)),
    (Joint.WristLeft, Joint.ElbowLeft, 1.06, (Joint.ElbowLeft, Joint.WristLeft)),
    (Joint.HandLeft, Joint.WristLeft, 0.25, (Joint.ElbowLeft, Joint.WristLeft)),
    (Joint.ShoulderRight, Joint.SpineShoulder, 0.75, (Joint.SpineShoulder, Joint.ShoulderRight)),
    (Joint.ElbowRight, Joint.ShoulderRight, 1.15, (Joint.ShoulderRight, Joint.ElbowRight)),
    (Joint.WristRight, Joint.ElbowRight, 1.06, (Joint.ElbowRight, Joint.WristRight)),
    (Joint.HandRight, Joint.WristRight, 0.25, (Joint.ElbowRight, Joint.WristRight)),
)


def _bone_chains() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``CANONICAL_BONES`` as index arrays, so that a frame's skeleton is redrawn in a few
    numpy calls: each bone's pair (from, to), and the root-to-leaf chains of bones (row
    ``len(CANONICAL_BONES)`` of the bones stands for the root's zero, which starts every
    chain and pads the short ones), with each ``FEATURE_JOINTS`` joint's (chain, depth)."""
    pairs = np.array([[int(a), int(b)] for *_, (a, b) in CANONICAL_BONES])
    bone_of = {joint: n for n, (joint, *_) in enumerate(CANONICAL_BONES)}
    parent_of = {joint: parent for joint, parent, *_ in CANONICAL_BONES}
    parents = set(parent_of.values())
    chains = []
    for leaf in (j for j in bone_of if j not in parents):
        chain = [leaf]
        while chain[-1] in bone_of:
            chain.append(parent_of[chain[-1]])
        chains.append(chain[::-1])  # root first
    depth = max(len(c) for c in chains)
    zero = len(CANONICAL_BONES)
    bones = np.array([[zero] + [bone_of[j] for j in c[1:]] + [zero] * (depth - len(c))
                      for c in chains])
    place = {j: (n, d) for n, c in reversed(list(enumerate(chains))) for d, j in enumerate(c)}
    chain, at = np.array([place[j] for j in FEATURE_JOINTS]).T
    return pairs, bones, chain, at


_BONE_PAIRS, _CHAIN_BONES, _JOINT_CHAIN, _JOINT_DEPTH = _bone_chains()
_BONE_LENGTHS = np.array([[length] for _, _, length, _ in CANONICAL_BONES])
_FEATURE_INDEX = np.array([int(j) for j in FEATURE_JOINTS])  # plain ints: no IntEnum list


def _norms(v: np.ndarray) -> np.ndarray:
    """Euclidean norms over the last axis, kept: ``np.linalg.norm(v, axis=-1,
    keepdims=True)``'s own arithmetic without its Python overhead."""
    return np.sqrt(np.add.reduce(v * v, axis=-1, keepdims=True))


def canonical_positions(positions: np.ndarray) -> np.ndarray:
    """(T, 25, 3) positions -> (T, 11, 3) ``FEATURE_JOINTS`` positions relative to
    SpineShoulder on the canonical skeleton (``CANONICAL_BONES``), in spine lengths.

    Every bone at once, each joint the sum of its chain's bones from the root, in the
    chain's order (a cumulative sum): the same additions as redrawing bone by bone."""
    p = np.asarray(positions, dtype=float)
    v = p[..., _BONE_PAIRS[:, 1], :] - p[..., _BONE_PAIRS[:, 0], :]
    v = v / np.maximum(_norms(v), 1e-9)
    scaled = np.concatenate([_BONE_LENGTHS * v, np.zeros(v.shape[:-2] + (1, 3))], axis=-2)
    drawn = np.cumsum(scaled[..., _CHAIN_BONES, :], axis=-2)  # (..., chain, depth, 3)
    return drawn[..., _JOINT_CHAIN, _JOINT_DEPTH, :]


def spine_length(positions: np.ndarray) -> np.ndarray:
    """(..., 25, 3) positions -> (...) SpineShoulder-SpineMid distance in metres."""
    p = np.asarray(positions, dtype=float)
    return np.linalg.norm(p[..., Joint.SpineShoulder, :] - p[..., Joint.SpineMid, :], axis=-1)


def body_yaw(positions: np.ndarray) -> float:
    """Angle (radians) of the rotation about the sensor's vertical (y) axis that brings the
    hip line (HipLeft -> HipRight) onto the sensor's x axis, i.e. the person facing the
    sensor; the circular mean over the given frames ((25, 3) or (T, 25, 3))."""
    p = np.asarray(positions, dtype=float).reshape(-1, N_JOINTS, 3)
    v = p[:, Joint.HipRight] - p[:, Joint.HipLeft]
    n = np.maximum(np.hypot(v[:, 0], v[:, 2]), 1e-9)
    return float(np.arctan2(np.sum(v[:, 2] / n), np.sum(v[:, 0] / n)))


def face_sensor(positions: np.ndarray, orientations: np.ndarray, yaw: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """Positions (..., 3) and quaternions (..., 4) turned by ``yaw`` about the vertical."""
    c, s = np.cos(yaw), np.sin(yaw)
    rotation = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    # turn * q by qmul, the same to the bit as the product matrix once written out here for
    # speed: qmul builds it by one gather now, no longer by np.stack calls.
    turn = np.array([np.cos(yaw / 2), 0.0, np.sin(yaw / 2), 0.0])
    return positions @ rotation.T, quaternion.qmul(turn, orientations)


def pose_features(positions: np.ndarray, orientations: np.ndarray,
                  reference: np.ndarray | None = None,
                  yaw: float | None = None) -> np.ndarray:
    """Skeleton frame(s) -> flat pose vector(s).

    Args:
        positions: (25, 3) or (T, 25, 3) metres.
        orientations: (25, 4) or (T, 25, 4) quaternions (w, x, y, z).
        yaw: rotation about the vertical that makes the person face the sensor (``body_yaw``);
            None: estimated from the given frames. People do not sit square to the sensor
            (here 7-10 degrees off, 2-5 in KIMORE), and 10 degrees halves a correct score.
        reference: (POSE_DIM,) pose whose quaternions give each joint's hemisphere
            (typically the model's ideal pose). None: w >= 0 for the first frame, then sign
            continuity in time.
    Returns:
        (POSE_DIM,) or (T, POSE_DIM).
    """
    p = np.asarray(positions, dtype=float)
    q = np.asarray(orientations, dtype=float)
    single = p.ndim == 2
    if single:
        p, q = p[None], q[None]
    yaw = body_yaw(p) if yaw is None else yaw
    quat = q[:, _FEATURE_INDEX]
    quat = quat / np.maximum(_norms(quat), 1e-12)
    rel, quat = face_sensor(canonical_positions(p), quat, yaw)
    if reference is None:
        # First frame in the w >= 0 hemisphere, then each frame near the previous one.
        quat = np.concatenate([quaternion.sign_align(quat[:1], _IDENTITY), quat[1:]])
        quat = quaternion.make_sign_continuous(quat)
    else:
        ref = np.asarray(reference, dtype=float).reshape(N_FEATURE_JOINTS, JOINT_DIM)[:, :4]
        quat = quaternion.sign_align(quat, ref)
    out = np.concatenate([quat, rel], axis=-1).reshape(len(p), POSE_DIM)
    return out[0] if single else out


def recording_features(recording: Recording, reference: np.ndarray | None = None) -> np.ndarray:
    """(T, POSE_DIM) pose features of a whole recording."""
    return pose_features(recording.positions, recording.orientations, reference=reference)


@lru_cache(maxsize=None)
def pose_manifold() -> ProductManifold:
    """(S^3 x R^3)^11: one quaternion and one position factor per joint."""
    return ProductManifold([f for _ in FEATURE_JOINTS for f in (Sphere3(), Euclidean(3))])


@lru_cache(maxsize=None)
def time_pose_manifold() -> ProductManifold:
    """R x (S^3 x R^3)^11: factor 0 is time, then the factors of ``pose_manifold()``."""
    return ProductManifold([Euclidean(1)] + [f for _ in FEATURE_JOINTS
                                             for f in (Sphere3(), Euclidean(3))])


def joint_factors(joints: tuple[Joint, ...], with_time: bool = True) -> tuple[int, ...]:
    """Factor indices of ``joints`` (quaternion and position) in the (time-)pose manifold."""
    offset = 1 if with_time else 0
    out = []
    for j in joints:
        k = FEATURE_JOINTS.index(j)
        out += [offset + 2 * k, offset + 2 * k + 1]
    return tuple(out)


def position_factors(joints: tuple[Joint, ...] = FEATURE_JOINTS,
                     with_time: bool = True) -> tuple[int, ...]:
    """Factor indices of the positions of ``joints`` only (time first if asked): the part of
    a pose that a position-only source (derived orientations) measures."""
    return ((0,) if with_time else ()) + joint_factors(joints, with_time)[1::2]


def body_part_factors(part: str, with_time: bool = True) -> tuple[int, ...]:
    """Factor indices of a body part (``BODY_PARTS`` key); time (factor 0) first if asked."""
    return ((0,) if with_time else ()) + joint_factors(BODY_PARTS[part], with_time)


def with_time(times: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """(..., ) times and (..., POSE_DIM) poses -> (..., 1 + POSE_DIM) points of the model."""
    times = np.asarray(times, dtype=float)
    return np.concatenate([times[..., None], np.asarray(poses, dtype=float)], axis=-1)
