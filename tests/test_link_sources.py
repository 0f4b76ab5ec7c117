"""Skeleton sources: recording replay, and the sensors' mapping code on recorded data
(the sensor packages themselves are optional extras, not installed here)."""

from __future__ import annotations

import importlib.util
import json
from types import SimpleNamespace

import numpy as np
import pytest

from poppy_coach.errors import InputError
from poppy_coach.link.sources import RecordingSource, open_source
from poppy_coach.link.sources.azure import AZURE_FOR_KINECT, azure_frame
from poppy_coach.link.sources.kinect2 import kinect2_frame
from poppy_coach.link.sources.webcam import webcam_frame
from poppy_coach.paths import SHARED_DATA_DIR
from poppy_coach.recordings import read_recording
from poppy_coach.recordings.blazepose import LANDMARKS
from poppy_coach.skeleton.joints import END_JOINTS, N_JOINTS, Joint
from poppy_coach.skeleton.orientation import bone_axis_error_degrees

KERAAL = SHARED_DATA_DIR / "keraal" / "kinect" / "CTK" / "G3-CTK-E1B1-0.txt"
BLAZEPOSE = SHARED_DATA_DIR / "keraal" / "blazepose" / "CTK" / "G3-CTK-E1B1-0.txt"
KIMORE = SHARED_DATA_DIR / "kimore"


@pytest.fixture(scope="module")
def recording():
    if not KERAAL.exists():
        pytest.skip(f"{KERAAL} absent (shared data not installed)")
    return read_recording(KERAAL)


def test_replay_continues_times_across_files_and_loops(recording):
    source = RecordingSource([recording, recording], loop=True)
    captures = []
    for capture in source.captures():
        captures.append(capture)
        if len(captures) == 5 * recording.n_frames:
            break
    times = np.array([c.time for c in captures])
    assert (np.diff(times) > 0).all()
    period = 1 / recording.frame_rate
    assert times[recording.n_frames] == pytest.approx(recording.duration + period)
    first, again = captures[0].bodies[0], captures[2 * recording.n_frames].bodies[0]
    np.testing.assert_array_equal(first.positions, again.positions)
    assert all(c.bodies[0].t == c.time for c in captures)
    assert len(list(RecordingSource([recording]).captures())) == recording.n_frames


def test_open_source_reads_every_recording_format(recording, tmp_path):
    from poppy_coach.recordings.native import write_recording

    native = tmp_path / "native.jsonl"
    write_recording(native, recording)
    paths = [KERAAL, native]
    if BLAZEPOSE.exists():
        paths.append(BLAZEPOSE)
    kimore = sorted(KIMORE.glob("**/JointPosition*.csv*"))[:1]
    paths += kimore
    source = open_source([str(p) for p in paths])
    assert not source.live
    assert len(source.recordings) == len(paths)
    keraal, native_back, *others = source.recordings
    assert keraal.meta["format"] == "keraal" and native_back.source == str(native)
    np.testing.assert_allclose(native_back.positions, keraal.positions, atol=1e-6)
    formats = [rec.meta["format"] for rec in others]
    assert formats == ["blazepose"] * BLAZEPOSE.exists() + ["kimore"] * len(kimore)
    # a replayed body says whether its recording's orientations were derived
    for rec, capture in zip(source.recordings, _first_captures(source)):
        assert capture.bodies[0].orientations_derived == rec.orientations_derived


def _first_captures(source: RecordingSource) -> list:
    """The first capture of each recording of a replay."""
    starts = set(np.cumsum([0] + [r.n_frames for r in source.recordings[:-1]]).tolist())
    return [c for i, c in enumerate(source.captures()) if i in starts]


def test_open_source_errors_name_the_source(tmp_path):
    with pytest.raises(InputError, match="no such recording"):
        open_source([str(tmp_path / "missing.txt")])
    with pytest.raises(InputError, match="combined"):
        open_source(["kinect2", "webcam"])
    with pytest.raises(InputError, match="model"):
        open_source(["webcam:0"])
    for sensor, package in (("kinect2", "pykinect2"), ("azure", "pykinect_azure")):
        if importlib.util.find_spec(package) is None:  # not installed here: say how
            with pytest.raises(InputError, match=rf"^{sensor}: .*poppy-coach\[{sensor}\]"):
                open_source([sensor])


def _pykinect2_body(positions, orientations, tracking, tracking_id):
    """A body with pykinect2's attribute layout, filled from a recorded frame."""
    xyz = [SimpleNamespace(x=p[0], y=p[1], z=p[2]) for p in positions]
    joints = [SimpleNamespace(Position=v, TrackingState=int(s)) for v, s in zip(xyz, tracking)]
    quats = [SimpleNamespace(Orientation=SimpleNamespace(w=q[0], x=q[1], y=q[2], z=q[3]))
             for q in orientations]
    return SimpleNamespace(tracking_id=tracking_id, is_tracked=True, joints=joints,
                           joint_orientations=quats)


def test_kinect2_bodies_pass_through(recording):
    for t in range(0, recording.n_frames, 25):
        body = kinect2_frame(recording.timestamps[t],
                             _pykinect2_body(recording.positions[t], recording.orientations[t],
                                             recording.tracking[t], 72057594037931000 + t))
        assert (body.body_id, body.t) == (72057594037931000 + t, recording.timestamps[t])
        np.testing.assert_array_equal(body.positions, recording.positions[t])
        np.testing.assert_array_equal(body.orientations, recording.orientations[t])
        np.testing.assert_array_equal(body.tracking, recording.tracking[t])
        assert not body.orientations_derived  # the sensor's own quaternions


def test_azure_joints_map_to_kinect_joints(recording):
    """Azure-layout joints built from a Kinect recording (mm, y down, x right) come back as
    the recording's joints, with orientations along the bones as Kinect's are."""
    t = 60
    joints = np.zeros((32, 8))
    for kinect_joint, azure_index in AZURE_FOR_KINECT.items():
        x, y, z = recording.positions[t, kinect_joint]
        joints[azure_index, :3] = -x * 1000, -y * 1000, z * 1000
        joints[azure_index, 7] = 2
    joints[AZURE_FOR_KINECT[Joint.WristLeft], 7] = 0
    body = azure_frame(2.0, 4, joints)
    assert body.orientations_derived
    np.testing.assert_allclose(body.positions, recording.positions[t], atol=1e-9)
    assert body.tracking[Joint.WristLeft] == 0 and body.tracking[Joint.WristRight] == 2
    err = bone_axis_error_degrees(body.positions[None], body.orientations[None])
    assert np.nanmax(err) < 1e-3
    # the derived frames point their bones as Kinect's own quaternions do
    kinect_err = bone_axis_error_degrees(recording.positions[t:t + 1],
                                         recording.orientations[t:t + 1])
    assert np.nanmax(kinect_err) < 5.0


def test_webcam_mapping_on_blazepose_output():
    """MediaPipe output (KERAAL's BlazePose files) through the webcam source's mapping."""
    if not BLAZEPOSE.exists():
        pytest.skip(f"{BLAZEPOSE} absent")
    frame = json.loads(BLAZEPOSE.read_text())["positions"]["40"]
    by_name = {k.lower(): v for k, v in frame.items()}
    image = np.array([by_name[n] for n in LANDMARKS])
    world = (image - image[[LANDMARKS.index("left_hip"), LANDMARKS.index("right_hip")]]
             .mean(axis=0))  # hips at the origin, image axes, as MediaPipe's world landmarks
    visibility = np.full(len(LANDMARKS), 0.9)
    visibility[LANDMARKS.index("left_wrist")] = 0.1
    body = webcam_frame(2.0, 1, world, visibility)
    assert body.orientations_derived
    assert body.positions[Joint.SpineBase] == pytest.approx([0, 0, 3.0])
    assert body.positions[Joint.Head, 1] > body.positions[Joint.SpineShoulder, 1]  # y up
    assert body.positions[Joint.ShoulderLeft, 0] < body.positions[Joint.ShoulderRight, 0]
    assert body.tracking[Joint.WristLeft] == 0 and body.tracking[Joint.ElbowLeft] == 2
    oriented = [j for j in range(N_JOINTS) if Joint(j) not in END_JOINTS]
    assert np.allclose(np.linalg.norm(body.orientations[oriented], axis=-1), 1.0)
