"""The real Teacher on the dummy robot, moved by the simulated therapist's hand along a
KERAAL Poppy move (motions/cacheTeteBras.json, shipped)."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from poppy_coach.robot import Teacher, load_move
from poppy_coach.robot.simulated_hand import SimulatedHand, chain

# A recorded posture lies within this many degrees (every motor) of the guide's path: the
# hand's tremor (0.15 degrees std) plus the path travelled between two samples at 50 Hz
# (the guide's fastest motor turns about 90 degrees/s: under 2 degrees a sample).
PATH_TOLERANCE = 3.0


def path_distance(recorded: np.ndarray, guide: np.ndarray) -> np.ndarray:
    """For each guide posture, the distance (degrees, worst motor) to the nearest recorded
    one: small everywhere when the recording went along the whole guide."""
    return np.array([np.min(np.max(np.abs(recorded - g), axis=1)) for g in guide])


@pytest.fixture
def guide():
    return load_move("cacheTeteBras")


@pytest.mark.slow  # real-time teaching
def test_the_teacher_records_the_guide_and_stops_on_stillness(robot, guide):
    teacher = Teacher(robot, ["both_arms"], idle_stop=0.8, max_duration=30)
    hand = SimulatedHand(robot, guide, reach_seconds=0.3, pauses=[(0.5, 0.6)], seed=1)
    with hand:
        t0 = time.monotonic()
        teacher.start()
        ended = teacher.wait(20.0)
        took = time.monotonic() - t0
        move = teacher.stop()
    assert ended, "recording should end by itself once the hand let go"
    assert hand.guided == 1
    # It ended on stillness: lead-in 1 s + guide + pause + idle 0.8 s, not at max_duration.
    assert took < 0.3 + 1.0 + guide.duration + 0.6 + 0.8 + 2.0
    motors = [m for m in guide.motors if m in move.motors]
    assert len(motors) == 8  # both arms (this dummy has no wrists)
    rec = move.only(motors).positions
    # The guide's path, densely (its keyframes are 0.2 s apart; replay interpolates them).
    only = guide.only(motors)
    ref = np.array([only.at(t) for t in np.linspace(0.0, only.duration, 2000)])
    assert path_distance(rec, ref).max() < PATH_TOLERANCE
    # It did not wander off the path either (the way from rest to the guide's start aside).
    lead_in_end = int(np.argmin(np.max(np.abs(rec - ref[0]), axis=1)))
    assert path_distance(ref, rec[lead_in_end:]).max() < PATH_TOLERANCE
    np.testing.assert_allclose(rec[-1], ref[-1], atol=1.0)
    # Trimmed to the motion: the lead-in, the guide and the pause, with small margins.
    assert 1.0 + guide.duration + 0.6 - 0.5 < move.duration < 1.0 + guide.duration + 0.6 + 1.0


def test_a_stop_mid_way_ends_the_recording_with_what_was_taught(robot, guide):
    teacher = Teacher(robot, ["both_arms"], idle_stop=30, max_duration=30)
    with SimulatedHand(robot, guide, reach_seconds=0.0, pauses=[]) as hand:
        teacher.start()
        time.sleep(1.0 + guide.duration / 2)  # the lead-in, then half of the guide
        assert not teacher.done  # still recording when the press comes
        move = teacher.stop()  # the therapist's second press
        assert hand.guided == 0
    assert teacher.done  # the press ended it (idle_stop is far off)
    assert move.duration < 1.0 + guide.duration / 2 + 0.5
    assert not any(robot.compliant()[m] for m in teacher.motors)  # held, the hand let go


def test_stiff_motors_resist_the_hand(robot, guide):
    before = robot.positions()
    with SimulatedHand(robot, guide, reach_seconds=0.0):
        time.sleep(0.5)
    after = robot.positions()
    assert max(abs(after[m] - before[m]) for m in robot.motors) < 0.5


def test_a_chained_guide_plays_its_moves_in_turn(guide):
    back = load_move("cacheTeteBrasRev")
    both = chain([guide, back])
    assert both.duration == pytest.approx(guide.duration + back.duration + 1 / guide.framerate)
    np.testing.assert_allclose(both.positions[-1], back.only(both.motors).positions[-1])


@pytest.mark.slow  # real-time teaching
def test_teach_with_a_guide_records_it_from_the_command_line(tmp_path, capsys, guide):
    from poppy_coach.cli import main

    assert main(["teach", "hiding", "--simulator", "dummy", "--guide", "cacheTeteBras",
                 "--idle-stop", "1", "--motions-dir", str(tmp_path)]) == 0
    assert "saved" in capsys.readouterr().out
    move = load_move("hiding", tmp_path)
    only = guide.only(move.motors)
    ref = np.array([only.at(t) for t in np.linspace(0.0, only.duration, 2000)])
    assert path_distance(move.positions, ref).max() < PATH_TOLERANCE
    assert main(["teach", "x", "--guide", "cacheTeteBras"]) == 2  # a real robot: real hands
    assert "needs --simulator dummy" in capsys.readouterr().err


@pytest.mark.slow  # real-time teaching
def test_the_coach_robot_saves_a_taught_move_as_a_new_exercise(robot, guide, tmp_path):
    from poppy_coach.robot import load_exercise
    from poppy_coach.robot.moves import move_path
    from poppy_coach.session.library import ExerciseLibrary
    from poppy_coach.session.robot_adapter import CoachRobot

    library = ExerciseLibrary(tmp_path)
    coach_robot = CoachRobot(robot, teach_idle_stop=1.0, library=library)
    coach_robot.teach_start()
    time.sleep(0.5)
    assert coach_robot.teach_stop() == "" and coach_robot.teach_problem == "nothing"
    ended = threading.Event()
    with SimulatedHand(robot, guide, reach_seconds=0.0, pauses=[]):
        coach_robot.teach_start(on_done=ended.set)
        assert ended.wait(15.0), "the Teacher's own end (stillness) is reported"
        assert coach_robot.teach_stop() == "EX4" and coach_robot.teach_problem == ""
    exercise = load_exercise("EX4", library.taught_motions)
    assert exercise.title == "exercise 4" and [s.move for s in exercise.steps] == ["EX4"]
    assert library.taught() == ["EX4"] and library.new_exercise() == ("EX5", 5)
    assert coach_robot.duration("EX4") == pytest.approx(
        load_move("EX4", library.taught_motions).duration)
    assert not move_path("EX4").exists()  # the shipped motions are not written
    # A second press while the hand still moves: what was taught so far is saved.
    with SimulatedHand(robot, guide, reach_seconds=0.0, pauses=[]) as hand:
        coach_robot.teach_start()
        time.sleep(1.0 + guide.duration / 2)
        assert coach_robot.teach_stop() == "EX5" and hand.guided == 0
    assert load_move("EX5", library.taught_motions).duration < 1.0 + guide.duration / 2 + 0.5
