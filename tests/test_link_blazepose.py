"""BlazePose -> Kinect v2 mapping, on KERAAL's BlazePose files against its Kinect recordings
of the same executions (the MediaPipe webcam source uses the same mapping)."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from poppy_coach.errors import RecordingError
from poppy_coach.paths import SHARED_DATA_DIR
from poppy_coach.recordings import read_recording
from poppy_coach.recordings.blazepose import (LANDMARKS, NECK_FRACTION, SPINE_MID_FRACTION,
                                               kinect_positions, mirror_image, read_blazepose,
                                               tracking_states)
from poppy_coach.skeleton.joints import Joint
from poppy_coach.skeleton.orientation import bone_axis_error_degrees
from poppy_coach.skeleton.recording import Recording

KERAAL = SHARED_DATA_DIR / "keraal"
ARM_BONES = [(Joint.ShoulderLeft, Joint.ElbowLeft), (Joint.ElbowLeft, Joint.WristLeft),
             (Joint.ShoulderRight, Joint.ElbowRight), (Joint.ElbowRight, Joint.WristRight)]


def _pairs() -> list[dict]:
    if not (KERAAL / "index.csv").exists() or not (KERAAL / "blazepose").is_dir():
        pytest.skip(f"KERAAL BlazePose files absent under {KERAAL}")
    with open(KERAAL / "index.csv", newline="") as f:
        return [row for row in csv.DictReader(f) if row["blazepose"]]


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def frontal_arm_directions(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T, 4, 2) arm bone directions in the torso's frontal plane (x: right shoulder -> left
    shoulder, y: up the spine), which neither sensor's placement nor image depth affect, and
    (T, 4) the fraction of each bone's length that lies in that plane."""
    x = _unit(positions[:, Joint.ShoulderLeft] - positions[:, Joint.ShoulderRight])
    y = positions[:, Joint.SpineShoulder] - positions[:, Joint.SpineBase]
    y = _unit(y - np.sum(y * x, axis=-1, keepdims=True) * x)
    bones = np.stack([positions[:, b] - positions[:, a] for a, b in ARM_BONES], axis=1)
    plane = np.stack([np.sum(bones * x[:, None], -1), np.sum(bones * y[:, None], -1)], -1)
    in_plane = np.linalg.norm(plane, axis=-1) / np.linalg.norm(bones, axis=-1)
    return _unit(plane), in_plane


def median_angle(kinect: Recording, other: Recording) -> float:
    """Median angle (degrees) between the two recordings' frontal arm directions, frame
    counts aligned by resampling the longer one's indices onto the shorter one. Bones
    pointing mostly out of the frontal plane in the Kinect recording (under half their
    length in it) are left out: their frontal direction is not defined."""
    n = min(kinect.n_frames, other.n_frames)
    (dk, in_plane), (do, _) = (
        frontal_arm_directions(r.positions[np.round(np.linspace(0, r.n_frames - 1, n))
                                           .astype(int)]) for r in (kinect, other))
    angles = np.degrees(np.arccos(np.clip(np.sum(dk * do, -1), -1, 1)))
    return float(np.median(angles[in_plane >= 0.5]))


def _one_sided(row: dict) -> bool:
    """Executions whose left and right arms move differently (a mirror image differs)."""
    return row["exercise"] == "ELK" or row["body_part"] in ("left_arm", "right_arm")


@pytest.fixture(scope="module")
def measured():
    """Per execution: angle to its own Kinect recording (read as mirrored, KERAAL's default,
    and as not mirrored) and the smallest angle to a Kinect recording of another exercise."""
    rows = _pairs()
    kinect = {row["file"]: read_recording(KERAAL / row["file"]) for row in rows}
    out = []
    for row in rows:
        rec = read_blazepose(KERAAL / row["blazepose"])
        plain = read_blazepose(KERAAL / row["blazepose"], mirrored=False)
        own = kinect[row["file"]]
        others = [kinect[o["file"]] for o in rows if o["exercise"] != row["exercise"]][::3]
        out.append({"row": row, "own": median_angle(own, rec),
                    "plain": median_angle(own, plain),
                    "other": min(median_angle(o, rec) for o in others), "rec": rec})
    for m in out:  # the figures docs/link.md reports (pytest -s shows them)
        print(f"{m['row']['blazepose']}: own {m['own']:.1f} deg, not mirrored "
              f"{m['plain']:.1f} deg, other exercises >= {m['other']:.1f} deg")
    for exercise in sorted({m["row"]["exercise"] for m in out}):  # docs/link.md's table
        ms = [m for m in out if m["row"]["exercise"] == exercise]
        own = [m["own"] for m in ms]
        gain = [m["plain"] - m["own"] for m in ms if _one_sided(m["row"])]
        print(f"{exercise}: {len(ms)} files, same execution {np.median(own):.1f} "
              f"({min(own):.1f}-{max(own):.1f}) deg, not mirrored "
              f"{np.median([m['plain'] for m in ms]):.1f} deg, nearest other exercise "
              f"{np.median([m['other'] for m in ms]):.1f} deg, one-sided gain of mirroring "
              f"{np.median(gain) if gain else float('nan'):.1f} deg")
    return out


def test_blazepose_skeletons_are_valid_kinect_recordings(measured):
    for m in measured:
        rec = m["rec"]
        assert rec.orientations_derived and rec.meta["format"] == "blazepose"
        # derived orientations follow Kinect's convention: y axis along each bone
        assert np.nanmax(bone_axis_error_degrees(rec.positions, rec.orientations)) < 1e-3
        assert np.median(rec.positions[:, Joint.Head, 1] - rec.positions[:, Joint.Neck, 1]) > 0
        assert read_recording(KERAAL / m["row"]["blazepose"]).n_frames == rec.n_frames


def test_keraal_videos_are_mirror_images(measured):
    one_sided = [m for m in measured if _one_sided(m["row"])]
    assert one_sided
    gain = [m["plain"] - m["own"] for m in one_sided]
    assert np.median(gain) > 0, gain
    elk = [m for m in measured if m["row"]["exercise"] == "ELK"]
    assert all(m["own"] < m["plain"] for m in elk)  # one arm up: unambiguous


def test_arm_directions_agree_with_the_same_execution_on_kinect(measured):
    by_exercise: dict[str, list[dict]] = {}
    for m in measured:
        by_exercise.setdefault(m["row"]["exercise"], []).append(m)
    for exercise, ms in by_exercise.items():
        own = np.median([m["own"] for m in ms])
        other = np.median([m["other"] for m in ms])
        assert own < other, exercise  # the execution is recognised among the exercises
    for m in measured:
        if m["row"]["exercise"] != "ELK":  # ELK's arms over the head: see docs/link.md
            assert m["own"] < 45.0, m["row"]["blazepose"]  # same quadrant as Kinect's


def test_mapping_and_mirror_on_a_real_frame():
    rows = _pairs()
    path = KERAAL / rows[0]["blazepose"]
    frame = next(iter(json.loads(path.read_text())["positions"].values()))
    lm_by_name = {k.lower(): v for k, v in frame.items()}
    lm = np.array([lm_by_name[n] for n in LANDMARKS])[None]
    p = kinect_positions(lm)
    np.testing.assert_allclose(p[0, Joint.WristLeft], lm_by_name["left_wrist"])
    np.testing.assert_allclose(p[0, Joint.SpineShoulder],
                               (np.array(lm_by_name["left_shoulder"])
                                + lm_by_name["right_shoulder"]) / 2)
    twice = mirror_image(mirror_image(lm))
    np.testing.assert_allclose(twice, lm)
    assert mirror_image(lm)[0, LANDMARKS.index("left_wrist"), 0] == pytest.approx(
        1 - lm_by_name["right_wrist"][0])
    vis = np.ones((1, len(LANDMARKS)))
    vis[0, LANDMARKS.index("left_wrist")] = 0.0
    states = tracking_states(vis, 1)[0]
    assert states[Joint.WristLeft] == 0 and states[Joint.WristRight] == 2


def test_bad_blazepose_files_name_the_frame(tmp_path):
    bad = tmp_path / "bp.txt"
    bad.write_text('{"positions": {"1": {"Nose": [0, 0, 0]}}}')
    with pytest.raises(RecordingError, match="frame 1"):
        read_blazepose(bad)
    bad.write_text('{"positions": 3}')
    with pytest.raises(RecordingError, match="not a BlazePose"):
        read_blazepose(bad)


def _fraction(positions: np.ndarray, start: Joint, joint: Joint, end: Joint) -> float:
    """Median position of ``joint`` along start -> end, as a fraction of that segment."""
    segment = positions[:, end] - positions[:, start]
    offset = positions[:, joint] - positions[:, start]
    with np.errstate(invalid="ignore", divide="ignore"):
        return float(np.nanmedian(np.sum(segment * offset, -1) / np.sum(segment * segment, -1)))


@pytest.mark.needs_data
@pytest.mark.slow
def test_the_joints_blazepose_lacks_sit_where_kinect_puts_them():
    """SPINE_MID_FRACTION and NECK_FRACTION against every Kinect recording here."""
    paths = sorted((KERAAL / "kinect").glob("*/*.txt"))
    paths += sorted((SHARED_DATA_DIR / "kimore").glob("**/JointPosition*.csv*"))
    if not paths:
        pytest.skip("no Kinect recordings under the shared data")
    spine, neck = [], []
    for path in paths:
        p = read_recording(path).positions
        spine.append(_fraction(p, Joint.SpineBase, Joint.SpineMid, Joint.SpineShoulder))
        neck.append(_fraction(p, Joint.SpineShoulder, Joint.Neck, Joint.Head))
    print(f"{len(paths)} recordings: SpineMid at {min(spine):.3f}-{max(spine):.3f} of "
          f"SpineBase -> SpineShoulder, Neck at {min(neck):.2f}-{max(neck):.2f} of "
          "SpineShoulder -> Head")
    assert min(spine) <= SPINE_MID_FRACTION + 0.005 and SPINE_MID_FRACTION - 0.005 <= max(spine)
    assert min(neck) <= NECK_FRACTION <= max(neck)
