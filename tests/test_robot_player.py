"""Replay on the dummy robot, measured on its present positions."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from poppy_coach.robot import (ExercisePlayer, Move, MovePlayer, RobotBusy, save_exercise,
                               save_move)
from poppy_coach.robot.exercise import Cue, Exercise, Step
from robot_helpers import Sampler, best_shift_error, smooth_step

MOTORS = ("r_shoulder_y", "r_elbow_y", "abs_z")


def recorded(amplitude: float = 40.0, length: float = 1.6, declared: float = 50.0) -> Move:
    """A move as teaching records it: jittered timestamps, here sampled at 25 Hz while it
    declares 50 (pypot's MovePlayer would play it in half the time)."""
    rng = np.random.default_rng(7)
    times = np.cumsum(np.r_[0.0, 0.04 + rng.uniform(-0.005, 0.005, int(length / 0.04))])
    s = np.array([smooth_step(t, 0.1, length - 0.2) for t in times])
    pos = np.column_stack([-amplitude * s, amplitude * 0.8 * s, -amplitude * 0.5 * s])
    return Move(times, MOTORS, pos, declared)


def replay_and_measure(robot, move, speed):
    sampler = Sampler(robot, list(move.motors))
    sampler.start()
    handle = MovePlayer(robot).play(move, speed)
    assert handle.wait(10)
    time.sleep(0.1)
    t, rows = sampler.finish()
    start = dict(handle.segments)["move"]
    return handle, start, t, rows


@pytest.mark.parametrize("speed, amplitude", [(1.0, 40.0), (2, 20.0), (0.5, 40.0)])
def test_replay_reproduces_the_recording(robot, speed, amplitude):
    move = recorded(amplitude)
    handle, start, t, rows = replay_and_measure(robot, move, speed)
    assert handle.error is None and not handle.stopped
    frame = 1.0 / move.framerate
    expected_times = start + move.times / speed
    shift, err = best_shift_error(expected_times, move.positions, t, rows, frame)
    assert err <= 1.0, f"worst error {err:.2f} degrees (shift {shift * 1000:.0f} ms)"
    assert abs(shift) <= frame  # so the last sample too came at duration / speed


def test_gentle_approach_to_the_first_frame(robot):
    robot.set_goals({"r_shoulder_y": -60.0})
    time.sleep(0.3)
    move = recorded()
    move = Move(move.times, move.motors, move.positions + [20.0, 0, 0])  # starts at +20
    sampler = Sampler(robot, ["r_shoulder_y"])
    sampler.start()
    handle = MovePlayer(robot, approach_speed=100.0).play(move)
    assert handle.wait(10)
    t, rows = sampler.finish()
    approach = dict(handle.segments)
    a, b = approach["approach"], approach["move"]
    grid = np.arange(a, b, 0.1)  # the dummy updates at 50 Hz: look at 0.1 s windows
    speeds = np.abs(np.diff(np.interp(grid, t, rows[:, 0]))) / 0.1
    assert b - a == pytest.approx(80 / 100.0, abs=0.05)  # 80 degrees at 100 degrees/s
    assert speeds.max() < 120


def test_mirror_and_reverse_on_the_robot(robot):
    move = recorded()
    handle = MovePlayer(robot).play(move, 4, mirror=True)
    assert handle.wait(10)
    time.sleep(0.1)
    pos = robot.positions()
    assert pos["l_shoulder_y"] == pytest.approx(move.positions[-1, 0], abs=0.5)  # pitch kept
    assert pos["l_elbow_y"] == pytest.approx(move.positions[-1, 1], abs=0.5)
    assert pos["abs_z"] == pytest.approx(-move.positions[-1, 2], abs=0.5)  # rotation flipped
    assert pos["r_shoulder_y"] == pytest.approx(0.0, abs=0.5)  # the other arm did not move
    handle = MovePlayer(robot).play(move, 4.0, reverse=True)
    assert handle.wait(10)
    time.sleep(0.1)
    assert robot.positions(["r_shoulder_y"])["r_shoulder_y"] == \
        pytest.approx(move.positions[0, 0], abs=0.5)


def test_parts_plays_only_those_body_parts(robot):
    move = recorded()
    handle = MovePlayer(robot).play(move, 4, parts=["trunk"])
    assert handle.wait(10)
    time.sleep(0.1)
    pos = robot.positions()
    assert pos["abs_z"] == pytest.approx(move.positions[-1, 2], abs=0.5)
    assert pos["r_shoulder_y"] == pytest.approx(0.0, abs=0.5)
    with pytest.raises(ValueError):
        MovePlayer(robot).play(move, parts=["head"])


def test_after_rest_goes_back_to_the_rest_posture(robot):
    handle = MovePlayer(robot, after="rest").play(recorded(), 4)
    assert handle.wait(10)
    time.sleep(0.1)
    assert max(abs(v) for v in robot.positions().values()) < 0.5


def test_pause_resume_stop_return_at_once_and_act(robot):
    move = recorded(length=3.0)
    handle = MovePlayer(robot).play(move)
    time.sleep(0.8)
    handle.pause()
    assert not handle.done and handle.paused  # pause() returned with the motion under way
    time.sleep(0.15)
    held = robot.positions(MOTORS)
    time.sleep(0.4)
    assert robot.positions(MOTORS) == pytest.approx(held, abs=0.05)  # frozen while paused
    handle.resume()
    time.sleep(0.4)
    assert robot.positions(MOTORS) != pytest.approx(held, abs=0.5)  # moving again
    handle.stop()
    assert handle.wait(1.0) and handle.stopped and handle.error is None
    time.sleep(0.1)
    stopped_at = robot.positions(MOTORS)
    assert stopped_at["r_shoulder_y"] > move.positions[-1, 0] + 1  # did not finish
    time.sleep(0.3)
    assert robot.positions(MOTORS) == pytest.approx(stopped_at, abs=0.05)


def test_pause_called_from_other_threads_while_playing(robot):
    handle = MovePlayer(robot).play(recorded(length=2.0))
    calls = [threading.Thread(target=f) for f in (handle.pause, handle.resume, handle.pause)]
    for c in calls:
        c.start()
    for c in calls:
        c.join(1.0)
        assert not c.is_alive()
    handle.resume()
    assert handle.wait(10) and handle.error is None


def test_exercise_plays_steps_with_cues_in_order(robot, tmp_path):
    save_move(recorded(), "lift", tmp_path)
    ex = Exercise("T", (Step("lift", speed=2.0, cues=(Cue(0.0, "raise_right_arm_straight"),
                                                      Cue(0.8, "breathe_in"))),
                        Step(pause=0.3, cues=(Cue(0.1, "breathe_out"),)),
                        Step("lift", reverse=True, speed=4)),
                  instructions=("back_straight",))
    save_exercise(ex, tmp_path)
    heard: list[tuple[float, str]] = []

    def slow_speaker(phrase):  # speech takes time: the motion must not wait for it
        heard.append((time.monotonic(), phrase))
        time.sleep(0.2)

    handle = ExercisePlayer(robot, tmp_path, after="hold").play("T", 2, on_cue=slow_speaker)
    assert handle.wait(10) and handle.error is None
    time.sleep(0.5)
    assert [p for _, p in heard] == ["back_straight", "raise_right_arm_straight", "breathe_in",
                                     "breathe_out"]
    seg = dict(handle.segments)
    # step 0 at speed 2 x 2: its 0.8 s cue at 0.2 s; the motion did not wait for the speaker
    assert seg["step 1"] - seg["step 0"] == pytest.approx(recorded().duration / 4, abs=0.05)
    assert seg["step 2"] - seg["step 1"] == pytest.approx(0.15, abs=0.05)
    mirrored = []
    h = ExercisePlayer(robot, tmp_path).play("T", 8, on_cue=mirrored.append, mirror=True,
                                             instructions=False)
    assert h.wait(10)
    time.sleep(0.1)
    assert mirrored[0] == "raise_left_arm_straight"


def test_no_motion_during_a_safety_stop(robot):
    robot._refusal = "test"
    with pytest.raises(RobotBusy):
        MovePlayer(robot).play(recorded())
    robot.clear_safety_stop()
    assert MovePlayer(robot).play(recorded(), 8).wait(5)


def test_a_new_motion_stops_the_running_one(robot):
    first = MovePlayer(robot).play(recorded(length=3.0))
    time.sleep(0.3)
    second = robot.rest()
    assert first.wait(1.0) and first.stopped
    assert second.wait(5.0) and not second.stopped and robot.motion is None


def test_motors_the_robot_lacks_are_reported_once_per_process(robot, caplog):
    """The shipped moves carry the KERAAL robot's wrists: on a standard Poppy Torso that is
    expected (INFO, once), not a warning at every play; another missing motor warns."""
    import logging

    from poppy_coach.robot import motion

    motion._MISSING_REPORTED.clear()
    wrists = Move(np.array([0.0, 0.2]), ("l_shoulder_y", "l_wrist_y", "r_wrist_x"),
                  np.zeros((2, 3)), 50.0)
    other = Move(np.array([0.0, 0.2]), ("l_shoulder_y", "abs_y"), np.zeros((2, 2)), 50.0)
    with caplog.at_level(logging.INFO, logger="poppy_coach.robot.motion"):
        for move in (wrists, wrists, other, other):
            assert MovePlayer(robot, approach_speed=300.0).play(move).wait(10.0)
    lines = [(r.levelname, r.getMessage()) for r in caplog.records if "no" in r.getMessage()]
    assert [level for level, _ in lines] == ["INFO", "WARNING"], lines
    assert "l_wrist_y" in lines[0][1] and "abs_y" in lines[1][1]
