"""The skeleton of a person doing the robot's motion: proportions, sides, orientations, and
the same arm and turn as the KERAAL participants who imitated the robot."""

import csv

import numpy as np
import pytest

from poppy_coach.analysis.features import body_yaw, face_sensor, spine_length
from poppy_coach.paths import SHARED_DATA_DIR
from poppy_coach.robot.exercise import Exercise, Step, load_exercise
from poppy_coach.robot.move_skeleton import (HUMAN_BONES, RATE, demonstrations,
                                             exercise_timeline, move_timeline,
                                             timeline_recording)
from poppy_coach.robot.moves import load_move
from poppy_coach.skeleton.joints import END_JOINTS, PARENT, UPPER_BODY, Joint
from poppy_coach.skeleton.orientation import bone_axis_error_degrees

KERAAL = SHARED_DATA_DIR / "keraal"
KIMORE = SHARED_DATA_DIR / "kimore"


def elk_raise(mirror=True):
    """etirementLatGT: the KERAAL robot raises its left arm straight up."""
    return timeline_recording(move_timeline(load_move("etirementLatGT")), "ELK raise", mirror)


def upright(recording):
    """Positions turned to face the sensor, relative to SpineShoulder."""
    p = recording.positions
    p, _ = face_sensor(p, np.zeros(p.shape[:-1] + (4,)), body_yaw(p))
    return p - p[:, [Joint.SpineShoulder]]


def test_bones_have_human_lengths_in_every_frame():
    r = timeline_recording(exercise_timeline(load_exercise("CTK")), "CTK")
    for joint, parent in PARENT.items():
        length = np.linalg.norm(r.positions[:, joint] - r.positions[:, parent], axis=1)
        assert np.allclose(length, HUMAN_BONES[joint]), joint.name
    # a seated adult's proportions, as the features see them (positions / spine length)
    spine = spine_length(r.positions)
    arm = HUMAN_BONES[Joint.ElbowLeft] + HUMAN_BONES[Joint.WristLeft]
    assert 1.8 < arm / spine[0] < 2.5
    p = upright(r)
    assert (p[:, Joint.Head, 1] > 0.15).all()  # head above the shoulders
    assert (p[:, Joint.SpineBase, 1] < -0.45).all()  # pelvis below


def test_orientations_follow_kinects_convention():
    r = elk_raise()
    assert r.orientations_derived
    err = bone_axis_error_degrees(r.positions, r.orientations)
    oriented = [j for j in range(25) if Joint(j) not in END_JOINTS]
    assert np.nanmax(err[:, oriented]) < 1e-3
    assert np.allclose(np.linalg.norm(r.orientations[:, oriented], axis=-1), 1.0)


@pytest.mark.parametrize("mirror, up, down", [(True, "Right", "Left"), (False, "Left", "Right")])
def test_the_arm_the_robot_raises_is_raised_in_the_skeleton(mirror, up, down):
    p = upright(elk_raise(mirror))
    raised, other = p[:, Joint[f"Wrist{up}"], 1], p[:, Joint[f"Wrist{down}"], 1]
    assert raised[0] < -0.3 and raised.max() > 0.35  # from hanging to above the head
    assert other.max() < -0.3  # the other arm stays down
    # the person faces the sensor: the right side is on the sensor's +x, the front towards it
    assert (p[:, Joint.ShoulderRight, 0] > p[:, Joint.ShoulderLeft, 0]).all()


def test_an_exercise_timeline_chains_moves_pauses_and_approaches():
    ex = load_exercise("ELK")
    t = exercise_timeline(ex)
    moves = [load_move(s.move) for s in ex.steps if s.move]
    played = sum(m.duration / s.speed for m, s in zip(moves, [s for s in ex.steps if s.move]))
    pauses = sum(s.pause for s in ex.steps if not s.move)
    assert played + pauses - 0.5 < t.times[-1] < played + pauses + 5  # + a few approaches
    assert np.allclose(np.diff(t.times), 1 / RATE)
    hold = Exercise("x", (Step(move="etirementLatGT"), Step(pause=2.0)))
    h = exercise_timeline(hold)
    tail = h.degrees[-int(2 * RATE):]
    assert np.allclose(tail, tail[0])  # the pause holds the last posture
    assert np.allclose(tail[0][[h.motors.index(m) for m in moves[0].motors]],
                       moves[0].positions[-1])


def test_demonstrations_differ_in_rhythm_size_and_noise_and_are_reproducible():
    ex = load_exercise("RTK")
    a, b = demonstrations(ex, 3, seed=1), demonstrations(ex, 3, seed=1)
    assert [r.n_frames for r in a] == [r.n_frames for r in b]
    assert np.array_equal(a[0].positions, b[0].positions)
    assert len({r.n_frames for r in a}) == 3
    spines = [np.median(spine_length(r.positions)) for r in a]
    assert np.ptp(spines) > 0.002
    jitter = np.diff(a[0].positions[:20, Joint.SpineBase], axis=0)
    assert 0.005 < np.std(jitter) < 0.03  # about 1 cm of sensor noise, doubled by diff


@pytest.mark.needs_data
@pytest.mark.slow
@pytest.mark.skipif(not (KIMORE / "index.csv").is_file(), reason=f"no KIMORE data in {KIMORE}")
def test_human_bone_lengths_are_kimores_median_lengths():
    from poppy_coach.recordings.kimore import read_kimore

    lengths = {j: [] for j in PARENT}
    for row in csv.DictReader(open(KIMORE / "index.csv")):
        if row["exercise"] != "Es1":
            continue
        rec = read_kimore(KIMORE / row["position"], KIMORE / row["orientation"])
        tracked = rec.tracking == 2
        for j, parent in PARENT.items():
            ok = tracked[:, j] & tracked[:, parent]
            if ok.sum() > 10:
                lengths[j].append(np.median(np.linalg.norm(
                    rec.positions[ok, j] - rec.positions[ok, parent], axis=1)))
    # the bones of the features' joints and the hips (the legs of a seated person only
    # carry the hips, and KIMORE's are seen standing)
    for j in UPPER_BODY + (Joint.HipLeft, Joint.HipRight):
        assert len(lengths[j]) >= 15
        assert abs(HUMAN_BONES[j] / np.median(lengths[j]) - 1) < 0.05, j.name


def keraal_correct(exercise):
    from poppy_coach.recordings import read_recording
    return [read_recording(KERAAL / r["file"]) for r in csv.DictReader(open(KERAAL / "index.csv"))
            if r["exercise"] == exercise and r["label"] == "correct"]


def first_raised(p):
    """'Right' or 'Left': which wrist first rises above the head."""
    head = p[:, Joint.Head, 1]
    frames = {side: np.argmax(p[:, Joint[f"Wrist{side}"], 1] > head) for side in ("Left", "Right")}
    return min(frames, key=frames.get)


def first_turn(p):
    """+1 if the person first turns to their left (right shoulder towards the sensor)."""
    depth = p[:, Joint.ShoulderRight, 2] - p[:, Joint.ShoulderLeft, 2]
    k = np.argmax(np.abs(depth) > 0.15)
    return -np.sign(depth[k])


@pytest.mark.needs_data
@pytest.mark.skipif(not (KERAAL / "index.csv").is_file(), reason=f"no KERAAL data in {KERAAL}")
def test_the_mirror_matches_the_keraal_participants_who_imitated_the_robot():
    people = keraal_correct("ELK")
    robot = timeline_recording(exercise_timeline(load_exercise("ELK")), "ELK")
    assert {first_raised(upright(r)) for r in people} == {first_raised(upright(robot))}
    people = keraal_correct("RTK")
    robot = timeline_recording(exercise_timeline(load_exercise("RTK")), "RTK")
    assert {first_turn(upright(r)) for r in people} == {first_turn(upright(robot))}
    unmirrored = timeline_recording(exercise_timeline(load_exercise("RTK")), "RTK", False)
    assert first_turn(upright(unmirrored)) != first_turn(upright(robot))


def flank_stretch_posture(recording):
    """While each raised wrist is above the head: (the other wrist's distance out from its
    shoulder, the raised elbow's bend in degrees, seconds up), per side; spine lengths."""
    p = upright(recording) / np.median(spine_length(recording.positions))
    out = []
    for up, down, outward in (("Right", "Left", -1), ("Left", "Right", 1)):
        phase = p[:, Joint[f"Wrist{up}"], 1] > p[:, Joint.Head, 1]
        lateral = outward * (p[phase, Joint[f"Wrist{down}"], 0]
                             - p[phase, Joint[f"Shoulder{down}"], 0])
        upper = p[phase, Joint[f"Elbow{up}"]] - p[phase, Joint[f"Shoulder{up}"]]
        fore = p[phase, Joint[f"Wrist{up}"]] - p[phase, Joint[f"Elbow{up}"]]
        cos = np.sum(upper * fore, axis=1) / np.linalg.norm(upper, axis=1) \
            / np.linalg.norm(fore, axis=1)
        out.append((lateral.mean(), np.degrees(np.arccos(cos)).mean(),
                    phase.sum() / recording.frame_rate))
    return out


@pytest.mark.needs_data
@pytest.mark.skipif(not (KERAAL / "index.csv").is_file(), reason=f"no KERAAL data in {KERAAL}")
def test_the_robots_flank_stretch_is_not_the_participants():
    """The figures of docs/robot-model.md on ELK (`pytest -s -k flank_stretch`)."""
    robot = flank_stretch_posture(
        timeline_recording(exercise_timeline(load_exercise("ELK")), "ELK"))
    people = [side for r in keraal_correct("ELK") for side in flank_stretch_posture(r)]
    for name, sides in (("robot", robot), ("participants' correct", people)):
        print(f"ELK {name}: other wrist out {min(s[0] for s in sides):.2f} to "
              f"{max(s[0] for s in sides):.2f} spine lengths, raised elbow bent "
              f"{min(s[1] for s in sides):.0f}-{max(s[1] for s in sides):.0f} deg, "
              f"arm up {min(s[2] for s in sides):.1f}-{max(s[2] for s in sides):.1f} s")
    assert min(s[0] for s in robot) > max(s[0] for s in people)  # its other arm held out
    assert max(s[1] for s in robot) < min(s[1] for s in people)  # its raised arm straighter
