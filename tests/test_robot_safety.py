"""Faults simulated on the dummy robot, and the safety monitor's reaction to each."""

from __future__ import annotations

import logging
import subprocess
import sys
import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest

from poppy_coach.robot import (GoalRefused, Move, MovePlayer, RobotBusy, RobotError,
                               open_robot)
from poppy_coach.robot.connection import port_holder
from poppy_coach.robot.safety import FaultReportingHandler


@pytest.fixture
def watched():
    """A dummy robot whose monitor reports into lists."""
    warnings, stops = [], []
    r = open_robot("dummy", monitor_period=0.02, approach_speed=300.0, rate=100.0,
                   on_warning=lambda m, t: warnings.append((m, t)), on_stop=stops.append)
    yield r, warnings, stops
    r.close()


def long_move(seconds: float = 3.0) -> Move:
    times = np.linspace(0, seconds, int(seconds * 50) + 1)
    return Move(times, ("r_shoulder_x", "l_shoulder_x"),
                np.column_stack([-30 * times / seconds, 30 * times / seconds]))


def heat(robot, motor: str, celsius: float) -> None:
    robot.pypot.__getattribute__(motor).__dict__["present_temperature"] = celsius


def wait_for(condition, timeout=3.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.01)
    return False


def test_overheating_stops_goes_to_rest_then_compliant(watched):
    robot, warnings, stops = watched
    handle = MovePlayer(robot).play(long_move())
    time.sleep(0.5)
    heat(robot, "r_shoulder_x", 56)
    assert handle.wait(3) and handle.stopped
    assert wait_for(lambda: stops)
    assert "overheating" in stops[0] and "r_shoulder_x" in stops[0]
    assert all(robot.compliant().values())
    time.sleep(0.1)  # the dummy's present position lags its goal by one sync cycle
    assert max(abs(v) for v in robot.positions().values()) < 1.0  # reached the safe posture
    with pytest.raises(RobotBusy):
        MovePlayer(robot).play(long_move())
    heat(robot, "r_shoulder_x", 45)  # cooled down: motions allowed again
    assert wait_for(lambda: robot.safety_stopped is None)
    assert MovePlayer(robot).play(long_move(0.2)).wait(3)


def test_warning_once_from_52_without_stopping(watched):
    robot, warnings, stops = watched
    handle = MovePlayer(robot).play(long_move(1.0))
    heat(robot, "l_elbow_y", 53)
    assert handle.wait(3) and not handle.stopped
    assert wait_for(lambda: warnings)
    time.sleep(0.1)
    assert warnings == [("l_elbow_y", 53.0)] and not stops


def test_a_slow_warning_callback_does_not_delay_the_safety_stop(watched):
    robot, warnings, stops = watched
    speaking = threading.Event()
    release = threading.Event()
    robot.safety.on_warning = lambda m, t: (speaking.set(), release.wait(10))
    try:
        handle = MovePlayer(robot).play(long_move())
        heat(robot, "l_elbow_y", 53)
        assert speaking.wait(2)  # the warning is being "spoken" and will not return...
        heat(robot, "r_shoulder_x", 57)
        assert handle.wait(3) and handle.stopped  # ...yet the overheating stop happens
        assert wait_for(lambda: all(robot.compliant().values()))  # after the safe posture
        release.set()  # callbacks come in order: on_stop once the warning has been said
        assert wait_for(lambda: stops) and "overheating" in stops[0]
    finally:
        release.set()


def test_implausible_readings_are_bus_glitches(watched, caplog):
    robot, warnings, stops = watched
    handle = MovePlayer(robot).play(long_move(0.8))
    with caplog.at_level(logging.WARNING, logger="poppy_coach.robot.safety"):
        heat(robot, "head_z", 65)
        assert handle.wait(3) and not handle.stopped and handle.error is None
    assert not warnings and not stops and robot.safety.glitches > 0
    assert "glitch" in caplog.text


def test_a_stuck_implausible_reading_becomes_a_fault(watched, caplog):
    """A reading of 60 C or more at every check is no glitch: after glitch_fault_after
    seconds the robot stops safely, and stays stopped while the reading stays stuck."""
    robot, warnings, stops = watched
    robot.safety.glitch_fault_after = 0.3
    handle = MovePlayer(robot).play(long_move(3.0))
    heat(robot, "head_z", 65)
    t0 = time.monotonic()
    assert handle.wait(3) and handle.stopped
    assert time.monotonic() - t0 >= 0.3
    assert wait_for(lambda: stops)
    assert "head_z reads 65 C" in stops[0] and robot.safety_stopped
    time.sleep(0.2)  # the other motors are cool, but head_z still reads 65: still stopped
    assert robot.safety_stopped
    heat(robot, "head_z", 40)
    assert wait_for(lambda: robot.safety_stopped is None)


def test_intermittent_glitches_are_not_a_fault(watched):
    robot, warnings, stops = watched
    robot.safety.glitch_fault_after = 0.3
    handle = MovePlayer(robot).play(long_move(1.0))
    for _ in range(8):  # 65 C every other reading: a glitch run never lasts 0.3 s
        heat(robot, "head_z", 65)
        time.sleep(0.05)
        heat(robot, "head_z", 40)
        time.sleep(0.05)
    assert handle.wait(3) and not handle.stopped and not stops
    assert robot.safety.glitches > 0


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_goals_that_are_not_finite_never_reach_the_bus(watched, bad):
    robot, warnings, stops = watched
    before = robot.pypot.head_z.goal_position
    with pytest.raises(GoalRefused, match="head_z"):
        robot.set_goals({"head_z": bad, "head_y": 5.0})
    assert robot.pypot.head_z.goal_position == before
    assert robot.pypot.head_y.goal_position == pytest.approx(0.0, abs=0.01)  # nothing sent
    # from code, in a motion (a goto of a computed posture): the motion stops on a fault
    handle = robot.goto({"head_z": bad})
    assert handle.wait(3) and isinstance(handle.error, GoalRefused)
    assert wait_for(lambda: stops) and "not a finite number" in stops[0]
    time.sleep(0.1)
    assert abs(robot.positions(["head_z"])["head_z"]) < 1.0


def test_a_rest_posture_that_is_not_finite_is_refused():
    with pytest.raises(GoalRefused, match="rest posture of head_z"):
        open_robot("dummy", monitor=False, rest_posture={"head_z": float("nan")})


def test_an_exception_from_the_bus_stops_the_motion_and_is_survived(watched, caplog):
    robot, warnings, stops = watched
    motor = robot.pypot.r_shoulder_x
    original = type(motor)

    class Broken(original):  # the bus fails when this motor's goal is written
        @property
        def goal_position(self):
            return 0.0

        @goal_position.setter
        def goal_position(self, value):
            raise OSError("serial port vanished")

    handle = MovePlayer(robot).play(long_move())
    time.sleep(0.3)
    with caplog.at_level(logging.ERROR):
        motor.__class__ = Broken
        assert handle.wait(3)
    assert isinstance(handle.error, RobotError) and "serial port vanished" in str(handle.error)
    assert wait_for(lambda: stops) and "serial port vanished" in stops[0]
    assert "robot fault" in caplog.text
    motor.__class__ = original  # the bus is back: the robot still works
    assert MovePlayer(robot).play(long_move(0.2)).wait(3)


def test_motor_errors_reported_by_pypot_stop_the_robot_once(watched):
    robot, warnings, stops = watched
    handler = FaultReportingHandler(robot)
    handle = MovePlayer(robot).play(long_move())
    time.sleep(0.2)
    handler.handle_overload_error("packet")
    handler.handle_overload_error("packet")  # pypot repeats it at every sync cycle
    handler.handle_timeout("timeout")  # communication errors are only logged
    assert handle.wait(2) and handle.stopped
    assert wait_for(lambda: stops)
    time.sleep(0.1)
    assert len(stops) == 1 and "overload" in stops[0]


def test_unreadable_temperatures_are_a_fault_once_per_outage(watched):
    robot, warnings, stops = watched
    motor = robot.pypot.head_z
    original = type(motor)

    class Mute(original):  # the motor stops answering temperature reads
        @property
        def present_temperature(self):
            raise OSError("no status packet")

    motor.__class__ = Mute
    try:
        assert wait_for(lambda: stops)
        time.sleep(0.2)  # ten more checks
        assert len(stops) == 1 and "cannot read temperatures" in stops[0]
    finally:
        motor.__class__ = original
    time.sleep(0.1)  # read again: the next outage is reported anew
    motor.__class__ = Mute
    try:
        assert wait_for(lambda: len(stops) == 2)
    finally:
        motor.__class__ = original


@pytest.mark.parametrize("where", ["controller", "sub-controller"])
def test_a_dead_sync_loop_is_a_lost_bus(watched, where):
    robot, warnings, stops = watched
    controller = robot.pypot._controllers[0]
    if where == "controller":
        controller._crashed = True
    else:  # a real bus: one of MetaDxlController's register loops died
        controller.controllers = [SimpleNamespace(_crashed=False), SimpleNamespace(_crashed=True)]
    assert wait_for(lambda: stops)
    assert "bus is lost" in stops[0]


def test_goals_beyond_the_limits_are_clipped(watched, caplog):
    robot, warnings, stops = watched
    lo, hi = robot.limits["head_y"]
    times = np.linspace(0, 0.5, 26)
    move = Move(times, ("head_y",), np.linspace(0, -100, 26)[:, None])
    with caplog.at_level(logging.WARNING):
        assert MovePlayer(robot).play(move).wait(3)
    time.sleep(0.1)
    assert robot.positions(["head_y"])["head_y"] == pytest.approx(lo, abs=0.01)
    assert "beyond its limits" in caplog.text
    assert robot.set_goals({"l_shoulder_x": 500})["l_shoulder_x"] == robot.limits["l_shoulder_x"][1]
    # a goal interpolated between two samples at a limit may round past it: no warning
    caplog.clear()
    top = robot.limits["abs_z"][1]
    with caplog.at_level(logging.WARNING):
        assert robot.set_goals({"abs_z": top * (1 + 1e-15)}) == {"abs_z": top}
        assert not caplog.records
        robot.set_goals({"abs_z": top + 0.1})
    assert "goal 80.1 of abs_z is beyond its limits [-80, 80]: clipped" in caplog.text


def test_emergency_stop_makes_every_motor_compliant_at_once(watched):
    robot, warnings, stops = watched
    handle = MovePlayer(robot).play(long_move())
    time.sleep(0.3)
    robot.emergency_stop()
    assert all(robot.compliant().values())
    assert handle.wait(1) and handle.stopped
    time.sleep(0.1)
    assert all(robot.compliant().values())  # the motion did not stiffen them again


def test_another_process_holding_the_port_is_named(tmp_path):
    port = tmp_path / "ttyFAKE"
    port.write_text("")
    holder = subprocess.Popen([sys.executable, "-c",
                               f"f = open({str(port)!r}); import time; time.sleep(30)"])
    try:
        assert wait_for(lambda: port_holder(str(port)) is not None, 5)
        assert f"pid {holder.pid}" in port_holder(str(port))
        with pytest.raises(RobotError, match=f"held by .*pid {holder.pid}"):
            open_robot(None, port=str(port), retries=1)
    finally:
        holder.kill()
        holder.wait()
    assert port_holder(str(port)) is None


def test_failure_to_open_names_the_port_and_the_motors():
    with pytest.raises(RobotError) as e:
        open_robot(None, port="/dev/ttyNOPE", wrists=True, retries=2, retry_delay=0.0)
    message = str(e.value)
    assert "/dev/ttyNOPE" in message and "after 2 attempts" in message
    assert all(str(i) in message for i in (33, 44, 45, 46, 55, 56))


def test_a_new_monitor_replaces_the_one_started_with_the_robot(watched):
    from poppy_coach.robot import SafetyMonitor
    robot, warnings, stops = watched
    mine = []
    SafetyMonitor(robot, on_stop=mine.append, period=0.02).start()
    robot.fault("test fault")
    assert wait_for(lambda: mine)
    assert mine == ["test fault"] and stops == []


def test_a_bus_that_stops_answering_is_lost(watched):
    robot, warnings, stops = watched
    handler = FaultReportingHandler(robot, lost_after=20)
    for _ in range(5):  # a few timeouts happen on a healthy bus
        handler.handle_timeout(SimpleNamespace(ids=[41]))
    assert not stops
    for _ in range(30):  # a lost bus fails every cycle
        handler.handle_timeout(SimpleNamespace(ids=[41]))
    assert wait_for(lambda: stops)
    time.sleep(0.1)
    assert len(stops) == 1 and "does not answer" in stops[0]


def test_start_up_retries_the_bus_then_names_the_missing_motors(monkeypatch):
    import pypot.robot.config as pypot_config
    from pypot.dynamixel.io import DxlError
    real_from_config = pypot_config.from_config
    attempts = []

    def flaky_bus(config, strict=True, **kwargs):  # the bus answers on the third attempt
        attempts.append(config["controllers"])
        if len(attempts) < 3:
            raise DxlError("Could not find the motors (45, 46) on bus /dev/ttyFAKE.")
        return real_from_config(config, use_dummy_io=True)

    monkeypatch.setattr(pypot_config, "from_config", flaky_bus)
    robot = open_robot(None, port="/dev/ttyFAKE", wrists=True, retries=3, retry_delay=0.0,
                       monitor=False)
    try:
        assert len(attempts) == 3 and "l_wrist_y" in robot.motors
        assert all(c["port"] == "/dev/ttyFAKE" for c in attempts[0].values())
    finally:
        robot.close()
    attempts.clear()
    monkeypatch.setattr(pypot_config, "from_config",
                        lambda config, **kw: flaky_bus({"controllers": {}}, **kw))
    with pytest.raises(RobotError, match=r"/dev/ttyFAKE.*after 2 attempts.*motors \(45, 46\)"):
        open_robot(None, port="/dev/ttyFAKE", retries=2, retry_delay=0.0)


def test_a_rest_posture_naming_unknown_motors_says_so(caplog):
    with caplog.at_level(logging.WARNING):
        r = open_robot("dummy", monitor=False, rest_posture={"r_shouldr_y": 10.0,
                                                              "head_z": 5.0})
    try:
        assert "no motors r_shouldr_y" in caplog.text
        assert r.rest_posture["head_z"] == 5.0 and "r_shouldr_y" not in r.rest_posture
    finally:
        r.close()
