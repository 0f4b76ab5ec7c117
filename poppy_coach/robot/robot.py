"""The robot: pypot's motors behind a small, thread-safe interface.

All goal positions go through :meth:`Robot.set_goals`, which refuses any goal that is not a
finite number (NaN would pass a clip, and pypot's sync thread would raise on it), clips them
to each motor's angle limits (the dummy simulator does not enforce them) and turns any pypot
or bus exception into :class:`RobotError`. One motion runs at a time: starting one stops the
previous. Faults stop the motion, are logged and reported to the listeners (the safety
monitor's ``on_stop``); they never propagate out of a motion's thread.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable, Iterable, Mapping
from typing import TYPE_CHECKING, Any

from poppy_coach.robot.motion import PlayHandle, run_approach

if TYPE_CHECKING:
    from poppy_coach.robot.safety import SafetyMonitor

log = logging.getLogger(__name__)

# Degrees past a limit that clip() corrects without a warning: the float rounding of a goal
# interpolated between two samples at the limit itself (-90 may come out as -90.00000000001).
CLIP_ROUNDING = 1e-6


class RobotError(RuntimeError):
    """A motor or the bus failed (an exception from pypot, a motor error, a lost bus)."""


class GoalRefused(RobotError):
    """A goal that is not a finite number: refused before the bus (a motion ends on it)."""


class RobotBusy(RuntimeError):
    """A motion was refused: the robot is in a safety stop (overheated) or closed."""


class Robot:
    """A Poppy robot (real or pypot's dummy) opened by :func:`open_robot`.

    :param pypot_robot: the pypot robot object.
    :param simulated: True for pypot's dummy simulator.
    :param rest_posture: goal positions of the rest posture (default: every motor at 0,
        the Poppy Torso's own initial posture: upright, upper arms along the body, forearms
        forward).
    :param approach_speed: degrees/s at most when going to a posture (first frame, rest).
    :param rate: goal updates per second of every motion.
    :param port: the serial port it was opened on (None for a simulator), for messages.

    After an emergency or safety stop the motors are compliant; the next motion makes its
    own motors stiff again (a safety stop first refuses motions until it is cleared).
    """

    def __init__(self, pypot_robot: Any, *, simulated: bool,
                 rest_posture: Mapping[str, float] | None = None,
                 approach_speed: float = 30.0, rate: float = 50.0, port: str | None = None):
        self.pypot = pypot_robot
        self.simulated = simulated
        self.port = port
        self._motors = {m.name: m for m in pypot_robot.motors}
        self.motors: tuple[str, ...] = tuple(self._motors)
        self.limits: dict[str, tuple[float, float]] = {
            name: (float(min(m.angle_limit)), float(max(m.angle_limit)))
            for name, m in self._motors.items()}
        self.rest_posture = {m: 0.0 for m in self.motors}
        _check_finite(rest_posture or {}, "rest posture")
        unknown = sorted(set(rest_posture or {}) - set(self._motors))
        if unknown:  # a typo in the configuration would otherwise go unnoticed
            log.warning("rest posture: this robot has no motors %s; they are left out",
                        ", ".join(unknown))
        self.rest_posture.update({m: float(v) for m, v in (rest_posture or {}).items()
                                  if m in self._motors})
        self.approach_speed = float(approach_speed)
        self.rate = float(rate)
        self.safety: SafetyMonitor | None = None  # set by the monitor (open_robot starts one)
        self._lock = threading.RLock()
        self._motion: PlayHandle | None = None
        self._refusal: str | None = None
        self._closed = False
        self._fault_listeners: list[Callable[[str], None]] = []
        self._clipped: set[str] = set()

    # -- reading and writing motors ---------------------------------------------------------

    def positions(self, motors: Iterable[str] | None = None) -> dict[str, float]:
        """Present positions (degrees) of the given motors (all by default)."""
        names = self.motors if motors is None else list(motors)
        out = {}
        for name in names:
            try:
                out[name] = float(self._motors[name].present_position)
            except Exception as e:
                raise RobotError(f"reading motor {name}: {e}") from e
        return out

    def temperatures(self) -> dict[str, float]:
        """Present temperatures (C) of all motors (0 on the dummy, which has none)."""
        out = {}
        for name, m in self._motors.items():
            try:
                out[name] = float(m.present_temperature)
            except Exception as e:
                raise RobotError(f"reading the temperature of motor {name}: {e}") from e
        return out

    def clip(self, goals: Mapping[str, float]) -> dict[str, float]:
        """Goals clipped to each motor's angle limits (unknown motors left out).

        :raises GoalRefused: a goal is not a finite number (none of the goals is kept).
        """
        _check_finite(goals, "goal")
        out = {}
        for name, value in goals.items():
            if name not in self.limits:
                continue
            lo, hi = self.limits[name]
            v = min(max(float(value), lo), hi)
            if abs(v - value) > CLIP_ROUNDING and name not in self._clipped:
                self._clipped.add(name)  # once per motor and motion: no log flood at 50 Hz
                log.warning("goal %.1f of %s is beyond its limits [%.0f, %.0f]: clipped",
                            value, name, lo, hi)
            out[name] = v
        return out

    def set_goals(self, goals: Mapping[str, float]) -> dict[str, float]:
        """Send goal positions (degrees), clipped to the limits; returns what was sent.

        :raises GoalRefused: a goal is not a finite number; nothing is sent. In a motion's
            thread this is a fault: the motion stops and the posture is held.
        """
        clipped = self.clip(goals)
        for name, value in clipped.items():
            try:
                self._motors[name].goal_position = value
            except Exception as e:
                raise RobotError(f"setting the goal of motor {name}: {e}") from e
        return clipped

    def set_compliant(self, motors: Iterable[str], compliant: bool) -> None:
        """Make motors compliant (free to move by hand) or stiff (holding their posture)."""
        for name in motors:
            if name not in self._motors:
                continue
            try:
                if self._motors[name].compliant != compliant:
                    self._motors[name].compliant = compliant
            except Exception as e:
                raise RobotError(f"setting the compliance of motor {name}: {e}") from e

    def compliant(self) -> dict[str, bool]:
        """Whether each motor is compliant (free) or stiff."""
        return {name: bool(m.compliant) for name, m in self._motors.items()}

    # -- motions ----------------------------------------------------------------------------

    def run_motion(self, name: str, body: Callable[[PlayHandle], None],
                   rate: float | None = None, *, force: bool = False) -> PlayHandle:
        """Start ``body(handle)`` in its own thread, after stopping the current motion.

        Refused (RobotBusy) during a safety stop, unless ``force`` (the safety stop's own
        move to the safe posture).
        """
        self._check_allowed(force)
        self.stop_motion()  # outside the lock: the ending motion takes it to unregister
        with self._lock:
            self._check_allowed(force)
            if self._motion is not None:  # started meanwhile by another thread
                self._motion.stop()
            self._clipped = set()
            handle = PlayHandle(self, name, body, rate or self.rate)
            self._motion = handle
            return handle.start()

    def _check_allowed(self, force: bool) -> None:
        if self._closed:
            raise RobotBusy("the robot is closed")
        if self._refusal and not force:
            raise RobotBusy(f"the robot is in a safety stop: {self._refusal}")

    @property
    def motion(self) -> PlayHandle | None:
        """The motion running now, if any."""
        m = self._motion
        return m if m is not None and not m.done else None

    def stop_motion(self, timeout: float = 2.0) -> None:
        """Stop the current motion (the motors hold where they are)."""
        with self._lock:
            motion = self._motion
        if motion is not None and not motion.done:
            motion.stop()
            if threading.current_thread() is not motion._thread:
                motion.wait(timeout)

    def _motion_finished(self, handle: PlayHandle) -> None:
        with self._lock:
            if self._motion is handle:
                self._motion = None

    def goto(self, positions: Mapping[str, float], speed: float | None = None,
             name: str = "goto", *, force: bool = False) -> PlayHandle:
        """Go to a posture at ``speed`` degrees/s at most (default approach_speed).

        ``force``: even during a safety stop (its own way to the safe posture).
        """
        target = dict(positions)
        v = self.approach_speed if speed is None else float(speed)
        return self.run_motion(name, lambda h: run_approach(h, target, v, label=name),
                               force=force)

    def rest(self, speed: float | None = None) -> PlayHandle:
        """Go to the rest posture, gently; returns the motion's handle."""
        return self.goto(self.rest_posture, speed, name="rest")

    def emergency_stop(self) -> None:
        """Make every motor compliant at once, then stop the motion. Never raises."""
        motion = self._motion
        if motion is not None:
            motion.stop()  # only sets an event
        self._all_compliant()
        if motion is not None and threading.current_thread() is not motion._thread:
            # a segment starting at this very moment may have made its motors stiff again
            motion.wait(0.5)
            self._all_compliant()
        log.warning("emergency stop: all motors compliant")

    def _all_compliant(self) -> None:
        for name, m in self._motors.items():
            try:
                m.compliant = True
            except Exception as e:
                log.error("emergency stop: motor %s: %s", name, e)

    # -- faults and safety stops ------------------------------------------------------------

    def add_fault_listener(self, listener: Callable[[str], None]) -> None:
        """Call ``listener(reason)`` after a fault stopped the robot."""
        self._fault_listeners.append(listener)

    def remove_fault_listener(self, listener: Callable[[str], None]) -> None:
        if listener in self._fault_listeners:
            self._fault_listeners.remove(listener)

    def fault(self, reason: str, source: PlayHandle | None = None) -> None:
        """A motor or bus failure: stop the motion, hold the posture if possible, report.

        ``source`` is the motion that failed (from its own thread, so it is not waited for).
        Called from any thread; never raises.
        """
        log.error("robot fault: %s", reason)
        try:
            if source is None or source is not self._motion:
                self.stop_motion()
            self._hold()
        except Exception as e:
            log.error("could not hold the posture after the fault: %s", e)
        self._notify(reason)

    def _hold(self) -> None:
        stiff = [n for n, m in self._motors.items() if not m.compliant]
        self.set_goals(self.positions(stiff))

    def _notify(self, reason: str) -> None:
        for listener in list(self._fault_listeners):
            try:
                listener(reason)
            except Exception:
                log.exception("fault listener failed")

    def safety_stop(self, reason: str, timeout: float = 10.0) -> None:
        """Stop the motion, go to the rest posture, then make every motor compliant.

        New motions are refused until :meth:`clear_safety_stop`. Never raises.
        """
        log.error("safety stop: %s", reason)
        with self._lock:
            self._refusal = reason
        try:
            handle = self.goto(self.rest_posture, name="safe-posture", force=True)
            if not handle.wait(timeout):
                handle.stop()
        except Exception as e:
            log.error("could not reach the safe posture: %s", e)
        self.emergency_stop()
        self._notify(reason)

    def clear_safety_stop(self) -> None:
        """Accept motions again (the monitor calls it once every motor has cooled down)."""
        with self._lock:
            if self._refusal:
                log.info("safety stop cleared (was: %s)", self._refusal)
            self._refusal = None

    @property
    def safety_stopped(self) -> str | None:
        """The reason of the current safety stop, or None."""
        return self._refusal

    def close(self) -> None:
        """Stop the monitor and the motion, and release pypot (its threads and the port)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        if self.safety is not None:
            self.safety.stop()
        self.stop_motion()
        try:
            self.pypot.close()
        except Exception as e:
            log.error("closing pypot: %s", e)

    def __enter__(self) -> "Robot":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _check_finite(goals: Mapping[str, float], what: str) -> None:
    """Refuse NaN, infinities and non-numbers: ``min(max(nan, lo), hi)`` is NaN."""
    for name, value in goals.items():
        try:
            ok = not isinstance(value, bool) and math.isfinite(value)
        except TypeError:
            ok = False
        if not ok:
            log.error("%s %r of %s refused: not a finite number", what, value, name)
            raise GoalRefused(f"{what} of {name} is not a finite number ({value!r}): refused")
