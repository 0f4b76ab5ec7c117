"""The coach's robot adapter on pypot's dummy robot: demonstrations, stops and teaching."""

from __future__ import annotations

import math
import threading
import time

from robot_helpers import Hands
from poppy_coach.robot import load_exercise, load_move
from poppy_coach.session.robot_adapter import CoachRobot


def test_demonstration_speaks_its_cues_in_order_and_reports_its_end(robot):  # noqa: F811
    coach_robot = CoachRobot(robot, speed=16.0, approach_speed=2000.0)
    cues, done = [], threading.Event()
    coach_robot.demonstrate("CTK", cues.append, done.set)
    assert done.wait(30)
    exercise = load_exercise("CTK")
    assert cues == [c.phrase for step in exercise.steps for c in step.cues]
    assert coach_robot.instructions("CTK") == list(exercise.instructions)


def test_a_missing_exercise_counts_as_demonstrated(robot):  # noqa: F811
    coach_robot = CoachRobot(robot)
    done = threading.Event()
    coach_robot.demonstrate("no-such-exercise", lambda c: None, done.set)
    assert done.is_set() and coach_robot.instructions("no-such-exercise") == []


def test_stop_ends_the_demonstration_at_once_and_rests(robot):  # noqa: F811
    coach_robot = CoachRobot(robot, speed=1.0)
    done = threading.Event()
    coach_robot.demonstrate("CTK", lambda c: None, done.set)
    time.sleep(0.5)
    t0 = time.monotonic()
    coach_robot.stop(wait=10.0)
    assert done.wait(2) and time.monotonic() - t0 < 10
    time.sleep(0.3)  # the dummy's present positions follow their goals a few cycles late
    assert max(abs(v) for v in robot.positions().values()) < 1.0  # the rest posture: zero


def test_teaching_saves_a_dated_move(robot, tmp_path):  # noqa: F811
    coach_robot = CoachRobot(robot, motions_dir=tmp_path, teach_parts=("right_arm",))
    coach_robot.teach_start()
    hands = Hands(robot, lambda t: {"r_shoulder_y": -40.0 * math.sin(math.pi * t / 1.5)}, 1.5)
    hands.start()
    hands.join()
    name = coach_robot.teach_stop()
    assert name.startswith("taught-")
    move = load_move(name, tmp_path)
    assert "r_shoulder_y" in move.motors and move.duration > 0.5


def test_nothing_taught_gives_no_name(robot, tmp_path):  # noqa: F811
    coach_robot = CoachRobot(robot, motions_dir=tmp_path)
    assert coach_robot.teach_stop() == ""
    coach_robot.teach_start()
    time.sleep(0.2)
    assert coach_robot.teach_stop() == "" and list(tmp_path.iterdir()) == []



def test_a_move_that_cannot_be_saved_gives_no_name(robot, tmp_path):  # noqa: F811
    not_a_dir = tmp_path / "motions"
    not_a_dir.write_text("a file where the motions directory should be")
    coach_robot = CoachRobot(robot, motions_dir=not_a_dir, teach_parts=("right_arm",))
    coach_robot.teach_start()
    hands = Hands(robot, lambda t: {"r_shoulder_y": -40.0 * math.sin(math.pi * t / 1.5)}, 1.5)
    hands.start()
    hands.join()
    assert coach_robot.teach_stop() == ""


def test_a_demonstration_that_does_not_end_is_stopped_after_its_timeout(robot):  # noqa: F811
    """Whatever holds a demonstration up (here a motion paused by mistake), the coach hears
    that it is done within its timeout, and the motion is stopped."""
    # Fast, and fast approaches: the test waits for the whole timeout (5 s, not 21 s).
    coach_robot = CoachRobot(robot, speed=16.0, approach_speed=2000.0)
    coach_robot.demo_margin = 0.5
    exercise = load_exercise("CTK")
    timeout = coach_robot.demonstration_timeout(exercise)
    assert exercise.duration() / 16.0 * 1.5 < timeout < exercise.duration() / 16.0 * 1.5 + 60
    done = threading.Event()
    coach_robot.demonstrate("CTK", lambda c: None, done.set)
    time.sleep(0.2)
    robot.motion.pause()
    t0 = time.monotonic()
    assert not done.wait(timeout - 0.5)
    assert done.wait(5.0)
    assert robot.motion is None and time.monotonic() - t0 < timeout + 5.0
