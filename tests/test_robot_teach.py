"""Teaching on the dummy robot: hands drive the arm along a known trajectory."""

from __future__ import annotations

import time

import numpy as np
import pytest

from poppy_coach.robot import MotionError, Teacher, load_move, save_move
from robot_helpers import Hands, smooth_step

START, LENGTH = 0.4, 1.0  # the hands start moving at 0.4 s, for 1 s


def trajectory(t: float) -> dict[str, float]:
    return {"r_shoulder_y": -60.0 * smooth_step(t, START, LENGTH),
            "r_elbow_y": 40.0 * smooth_step(t, START + 0.2, LENGTH - 0.2)}


def test_teach_records_the_hands_trajectory(robot, tmp_path):
    teacher = Teacher(robot, ["right_arm"], rate=50, idle_stop=0.5, max_duration=10,
                      trim_margin=0.1)
    others = [m for m in robot.motors if not m.startswith("r_")]
    teacher.start()
    hands = Hands(robot, trajectory, duration=6.0)
    hands.start()
    time.sleep(0.2)
    compliance = robot.compliant()
    assert all(compliance[m] for m in teacher.motors)  # the taught arm is free
    assert not any(compliance[m] for m in others)  # the rest holds its posture
    assert teacher.wait(5.0), "recording should stop by itself after 0.5 s of stillness"
    hands.stop()
    move = teacher.stop()
    assert move.motors == ("r_shoulder_y", "r_shoulder_x", "r_arm_z", "r_elbow_y")
    assert not any(robot.compliant()[m] for m in teacher.motors)  # held after teaching
    # still start and end trimmed: what is left is the 1 s of motion and the margins
    assert 0.8 < move.duration < 1.4
    # the samples follow the hands' path (one time shift, unknown to the test, aligns them)
    shoulder = move.positions[:, move.motors.index("r_shoulder_y")]
    elbow = move.positions[:, move.motors.index("r_elbow_y")]
    assert shoulder.min() < -59 and elbow.max() > 39
    errors = []
    for shift in np.arange(0.0, 1.0, 0.002):
        want = np.array([[trajectory(t + shift)[m] for m in ("r_shoulder_y", "r_elbow_y")]
                         for t in move.times])
        errors.append(np.max(np.abs(np.column_stack([shoulder, elbow]) - want)))
    assert min(errors) < 1.0
    # real timestamps at about the asked rate
    assert np.median(np.diff(move.times)) == pytest.approx(0.02, abs=0.005)
    # saved, and the previous version kept
    save_move(move, "lift", tmp_path)
    save_move(move.reversed(), "lift", tmp_path)
    assert load_move("lift", tmp_path).positions[0, 0] == pytest.approx(shoulder[-1], abs=1e-3)
    assert load_move(tmp_path / "previous" / "lift.json").positions[0, 0] == \
        pytest.approx(shoulder[0], abs=1e-3)


def test_stop_on_command_ends_the_recording(robot):
    teacher = Teacher(robot, ["right_arm"], idle_stop=30, max_duration=30).start()
    hands = Hands(robot, lambda t: {"r_shoulder_x": -10.0 - 40.0 * t}, duration=3.0)
    hands.start()
    time.sleep(0.6)
    move = teacher.stop()
    hands.stop()
    assert teacher.done
    assert move.duration < 1.0
    assert move.positions[:, move.motors.index("r_shoulder_x")].min() < -20


def test_nothing_moved_is_a_clear_error(robot):
    teacher = Teacher(robot, ["left_arm"], idle_stop=0.2, max_duration=0.3).start()
    assert teacher.wait(3.0)
    with pytest.raises(MotionError, match="no motion recorded"):
        teacher.stop()


def test_samples_taken_at_once_by_a_late_loop_are_kept_once(robot, tmp_path):
    from poppy_coach.robot.teach import MIN_SAMPLE_GAP

    teacher = Teacher(robot, ["right_arm"])
    row = [0.0] * len(teacher.motors)
    moved = [30.0] + row[1:]
    # 50 Hz, with a twin sample 20 microseconds after one (the loop fell behind)
    teacher._samples = [(0.0, row), (0.02, moved), (0.02002, moved), (0.04, row)]
    move = teacher.move()
    assert np.all(np.diff(move.times) >= MIN_SAMPLE_GAP) and len(move.times) == 3
    save_move(move, "twin", tmp_path)  # the file keys samples by their time to 0.1 ms
    assert len(load_move("twin", tmp_path).times) == 3
