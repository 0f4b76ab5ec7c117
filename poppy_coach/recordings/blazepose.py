"""MediaPipe BlazePose (33 landmarks) mapped to the Kinect v2 joint set.

Used by the webcam source (MediaPipe's pose landmarker) and by the reader of KERAAL's
BlazePose files, which are MediaPipe output: ``{"positions": {"<frame>": {"<Name>": [x, y, z]}}}``
with image landmarks (x, y normalised to the image width and height, z a depth relative to
the hips on about the scale of x).

Coordinates become Kinect's camera frame: metres, x to the sensor's left, y up, z away from
the sensor. Image landmarks carry no metric scale; a pinhole camera of a nominal field of
view with the person at a nominal depth gives one (the analysis divides positions by the
spine length, so only proportions matter). Kinect joints with no BlazePose landmark are
placed where Kinect v2's skeleton model puts them (see ``SPINE_MID_FRACTION``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from poppy_coach.errors import RecordingError
from poppy_coach.recordings.keraal import KERAAL_FRAME_RATE
from poppy_coach.recordings.table import read_text
from poppy_coach.skeleton.joints import N_JOINTS, Joint, Tracking
from poppy_coach.skeleton.orientation import derive_orientations
from poppy_coach.skeleton.recording import Recording

LANDMARKS: tuple[str, ...] = (
    "nose", "left_eye_inner", "left_eye", "left_eye_outer", "right_eye_inner", "right_eye",
    "right_eye_outer", "left_ear", "right_ear", "mouth_left", "mouth_right", "left_shoulder",
    "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_pinky",
    "right_pinky", "left_index", "right_index", "left_thumb", "right_thumb", "left_hip",
    "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle", "left_heel",
    "right_heel", "left_foot_index", "right_foot_index",
)
_L = {name: i for i, name in enumerate(LANDMARKS)}
# Landmark order of the mirror image: each left landmark takes its right twin's place.
_MIRROR = [_L[n.replace("left", "@").replace("right", "left").replace("@", "right")]
           for n in LANDMARKS]

# Where Kinect v2 puts the joints BlazePose lacks, as fractions along a segment; measured on
# the KERAAL and KIMORE Kinect recordings (0.572-0.576 and 0.27-0.40 across people,
# tests/test_link_blazepose.py): SpineMid along SpineBase -> SpineShoulder, Neck along
# SpineShoulder -> Head.
SPINE_MID_FRACTION = 0.57
NECK_FRACTION = 0.31

# KERAAL's RGB videos are 16:9 HD; the person sits about 3 m from the sensors.
DEFAULT_ASPECT_RATIO = 16 / 9
DEFAULT_DEPTH = 3.0
DEFAULT_FIELD_OF_VIEW = 70.0  # degrees, horizontal: a common webcam / HD camera lens


def _mid(lm: np.ndarray, a: str, b: str) -> np.ndarray:
    return (lm[:, _L[a]] + lm[:, _L[b]]) / 2


def kinect_positions(landmarks: np.ndarray) -> np.ndarray:
    """(T, 33, 3) BlazePose landmarks in Kinect's camera frame -> (T, 25, 3) Kinect joints."""
    lm = np.asarray(landmarks, dtype=float)
    if lm.ndim != 3 or lm.shape[1:] != (len(LANDMARKS), 3):
        raise ValueError(f"landmarks have shape {lm.shape}, expected (T, 33, 3)")
    p = np.zeros((len(lm), N_JOINTS, 3))
    spine_base = _mid(lm, "left_hip", "right_hip")
    spine_shoulder = _mid(lm, "left_shoulder", "right_shoulder")
    head = _mid(lm, "left_ear", "right_ear")
    p[:, Joint.SpineBase] = spine_base
    p[:, Joint.SpineShoulder] = spine_shoulder
    p[:, Joint.SpineMid] = spine_base + SPINE_MID_FRACTION * (spine_shoulder - spine_base)
    p[:, Joint.Head] = head
    p[:, Joint.Neck] = spine_shoulder + NECK_FRACTION * (head - spine_shoulder)
    for side, cap in (("left", "Left"), ("right", "Right")):
        for joint, name in (("Shoulder", "shoulder"), ("Elbow", "elbow"), ("Wrist", "wrist"),
                            ("Hip", "hip"), ("Knee", "knee"), ("Ankle", "ankle"),
                            ("Foot", "foot_index"), ("HandTip", "index"), ("Thumb", "thumb")):
            p[:, Joint[joint + cap]] = lm[:, _L[f"{side}_{name}"]]
        # Kinect's hand joint is the middle of the palm: halfway from the wrist to the knuckles.
        knuckles = _mid(lm, f"{side}_index", f"{side}_pinky")
        p[:, Joint["Hand" + cap]] = (lm[:, _L[f"{side}_wrist"]] + knuckles) / 2
    return p


def tracking_states(visibility: np.ndarray | None, n_frames: int) -> np.ndarray:
    """(T, 25) Tracking from (T, 33) BlazePose visibility (None: every joint tracked)."""
    if visibility is None:
        return np.full((n_frames, N_JOINTS), Tracking.TRACKED, dtype=np.uint8)
    # A Kinect joint is as visible as the landmarks it is built from; the landmark of the
    # same name stands for it (the spine joints take the lower of their two landmarks).
    v = np.asarray(visibility, dtype=float)
    joint_vis = kinect_positions(np.repeat(v[:, :, None], 3, axis=2))[..., 0]
    for joint, (a, b) in {Joint.SpineBase: ("left_hip", "right_hip"),
                          Joint.SpineShoulder: ("left_shoulder", "right_shoulder"),
                          Joint.SpineMid: ("left_hip", "right_shoulder")}.items():
        joint_vis[:, joint] = np.minimum(v[:, _L[a]], v[:, _L[b]])
    states = np.full(joint_vis.shape, Tracking.NOT_TRACKED, dtype=np.uint8)
    states[joint_vis >= 0.2] = Tracking.INFERRED
    states[joint_vis >= 0.5] = Tracking.TRACKED
    return states


def image_to_camera(landmarks: np.ndarray, *, aspect_ratio: float = DEFAULT_ASPECT_RATIO,
                    depth: float = DEFAULT_DEPTH, field_of_view: float = DEFAULT_FIELD_OF_VIEW
                    ) -> np.ndarray:
    """MediaPipe image landmarks (x right, y down, in image widths / heights) -> metres in
    Kinect's frame, for a pinhole camera of ``field_of_view`` degrees, person at ``depth``."""
    lm = np.asarray(landmarks, dtype=float)
    metres_per_width = 2 * depth * math.tan(math.radians(field_of_view) / 2)
    out = np.empty_like(lm)
    out[..., 0] = -(lm[..., 0] - 0.5) * metres_per_width
    out[..., 1] = -(lm[..., 1] - 0.5) * metres_per_width / aspect_ratio
    out[..., 2] = depth + lm[..., 2] * metres_per_width
    return out


def world_to_camera(landmarks: np.ndarray, *, depth: float = DEFAULT_DEPTH) -> np.ndarray:
    """MediaPipe world landmarks (metres from the hips, x right, y down, z away from the
    camera) -> Kinect's frame, the hips at ``depth`` in front of the camera."""
    lm = np.asarray(landmarks, dtype=float)
    return np.stack([-lm[..., 0], -lm[..., 1], depth + lm[..., 2]], axis=-1)


def mirror_image(landmarks: np.ndarray) -> np.ndarray:
    """Image landmarks of a mirrored video -> those of the person as the camera sees them
    (x flipped, left and right exchanged)."""
    lm = np.array(landmarks, dtype=float)[:, _MIRROR]
    lm[..., 0] = 1.0 - lm[..., 0]
    return lm


def is_blazepose(text: str) -> bool:
    """True for the text of a KERAAL BlazePose JSON file (a JSON object with ``positions``)."""
    head = text[:256].lstrip()
    return head.startswith("{") and '"positions"' in head[:64]


def read_blazepose(path: str | Path, frame_rate: float = KERAAL_FRAME_RATE, *,
                   mirrored: bool = True, text: str | None = None, **camera: float
                   ) -> Recording:
    """A KERAAL BlazePose file as a Kinect v2 recording (orientations derived).

    ``mirrored``: the video was a mirror image. KERAAL's are: measured against its Kinect
    recordings of the same executions, the one-sided ones (one arm at fault, ELK's one arm
    up) agree only once mirrored (docs/link.md). ``camera``: keyword arguments of
    ``image_to_camera``. Frame numbers give the times. ``text``: the file's content, if
    already read.
    """
    try:
        frames = json.loads(read_text(path) if text is None else text)["positions"]
        numbers = sorted(frames, key=int)
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
        raise RecordingError(path, f"not a BlazePose positions file ({e})") from None
    landmarks = np.zeros((len(numbers), len(LANDMARKS), 3))
    for row, number in enumerate(numbers):
        frame = frames[number]
        if not isinstance(frame, dict) or {k.lower() for k in frame} != set(_L):
            raise RecordingError(path, f"a frame needs the {len(LANDMARKS)} BlazePose "
                                       "landmarks", where=f"frame {number}")
        for name, xyz in frame.items():
            try:
                landmarks[row, _L[name.lower()]] = xyz
            except (TypeError, ValueError):
                raise RecordingError(path, f"landmark {name!r} is not [x, y, z]",
                                     where=f"frame {number}") from None
    if not np.isfinite(landmarks).all():
        bad = int(np.argmax(~np.isfinite(landmarks).all(axis=(1, 2))))
        raise RecordingError(path, "NaN or infinite landmark", where=f"frame {numbers[bad]}")
    if mirrored:
        landmarks = mirror_image(landmarks)
    positions = kinect_positions(image_to_camera(landmarks, **camera))
    index = np.array([int(n) for n in numbers], dtype=float)
    return Recording(
        timestamps=(index - index[0]) / frame_rate,
        positions=positions,
        orientations=derive_orientations(positions),
        tracking=tracking_states(None, len(numbers)),
        source=str(path),
        orientations_derived=True,
        meta={"format": "blazepose"},
    )
