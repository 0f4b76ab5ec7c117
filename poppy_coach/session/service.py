"""``poppy-coach serve``: the coach as a headless systemd service on the robot's board.

Start-up checks the programme's exercise files, then opens, in order, the voice, the
records, the robot (with its safety monitor), the zenoh session with the skeleton receiver
and the results publisher, the exercise models (of the programme, which is the data
directory's programme.json once it exists, see session.programme), then the button, the
remote control and the keyboard; then READY=1. The main loop runs the coach
(``CoachRunner.step``), pings the watchdog and puts the health key (``session.health``).
SIGTERM or SIGINT: STOPPING=1, the session ends cleanly (motion stopped, records closed),
everything is closed, exit 0.

A part that fails while running never takes the process down: callbacks post to the
runner, which logs any error and ends the session safely. Start-up failures exit with one
clear line: 2 for a bad configuration, model or exercise file (the unit does not restart on
it), 1 for anything else (no robot on the bus, zenoh failing to open), which systemd's
Restart=on-failure retries.
"""

from __future__ import annotations

import logging
import signal
import threading
import time
from typing import Any, Callable

from poppy_coach.config import Config
from poppy_coach.errors import InputError
from poppy_coach.session.coach import (Coach, CoachSettings, HostBack, HostLost, Press, Remote,
                                       SafetyStop, State)
from poppy_coach.session.notify import SystemdNotifier
from poppy_coach.session.runner import CoachRunner

log = logging.getLogger(__name__)

LOOP_PERIOD = 0.05  # seconds: how often the coach checks its clock and the watchdog is fed
# Seconds the goodbye and the way to the rest posture may take when the service stops
# (together; the rest of the shutdown takes well under a second, the budget is 5 s).
STOP_GRACE = 2.0


class CoachService:
    """Everything the robot runs, composed. ``start``, ``run`` until ``stop`` is set, ``close``.

    ``pin_factory`` (gpiozero; MockFactory in the demo), ``voice`` (an already built Voice),
    ``settings`` (instead of those of config.session) and ``keyboard`` (read presses from a
    terminal) let the demo and the tests compose the same service.
    """

    def __init__(self, config: Config, *, notifier: SystemdNotifier | None = None,
                 pin_factory: Any = None, voice: Any = None,
                 settings: CoachSettings | None = None, keyboard: bool = True):
        self.config = config
        self.notifier = notifier or SystemdNotifier()
        self.pin_factory = pin_factory
        self.settings = settings or CoachSettings.from_config(config.session)
        self.keyboard = keyboard
        self.runner = CoachRunner()
        self.voice = voice
        self.zenoh = None
        self.robot = None
        self.receiver = None
        self.publisher = None
        self.health = None
        self.button = None
        self.programme: tuple = ()
        self._closers: list[tuple[str, Callable[[], Any]]] = []

    @property
    def coach(self) -> Coach:
        return self.runner.coach

    # -- start-up -------------------------------------------------------------------------

    def start(self) -> None:
        from poppy_coach.records import SessionRecords
        from poppy_coach.voice import Voice

        cfg = self.config
        workshop = self._workshop()
        self.programme = workshop.programme.entries_or_default()
        self._check_exercises(workshop)
        if self.voice is None:
            self.voice = Voice.from_config(cfg)
            self._closers.append(("voice", self.voice.close))
        if self.voice.mute:  # said at once: a start-up that fails later is mute too
            log.warning("%s", self.voice.phrases.text("mute_notice",
                                                      reason=self.voice.mute_reason))
        records = SessionRecords(cfg.records.data_dir, robot=cfg.link.robot)
        self.robot = self._open_robot()
        self._open_link()
        assessor_for = self._load_models(workshop)
        self._open_controls()

        from poppy_coach.session.robot_adapter import CoachRobot
        # The simulator has no inertia: there (the demo) the approaches to a posture are
        # sped up with the demonstration; a real robot always approaches gently.
        approach = self.robot.approach_speed * (max(1.0, cfg.robot.speed)
                                                if self.robot.simulated else 1.0)
        coach_robot = CoachRobot(self.robot, speed=cfg.robot.speed, after=cfg.robot.after_play,
                                 approach_speed=approach,
                                 teach_idle_stop=cfg.robot.teach_idle_stop,
                                 library=workshop.library)
        self.runner.coach = Coach(coach_robot, self.voice, assessor_for, records,
                                  self.settings, publisher=self.publisher,
                                  post=self.runner.post, on_state=self.notifier.status,
                                  link=self.health, workshop=workshop)
        if not self.voice.mute:
            self.voice.say_phrase("ready")
        self.notifier.ready(f"ready: {len(self.programme)} exercises, "
                            f"robot {'dummy' if self.robot.simulated else 'real'}")
        log.info("ready")

    def _check_exercises(self, workshop: Any) -> None:
        """A programme exercise without its file (or with a bad move) stops the start-up,
        named, rather than a session in front of the patient (``poppy-coach config`` says
        so too: session/preflight.py). A taught exercise is checked in the data directory."""
        from poppy_coach.session.preflight import exercise_problems

        library = workshop.library
        for plan in self.programme:
            problems = exercise_problems([plan.exercise], library.motions_dir(plan.exercise))
            if problems:
                raise problems[0]

    def _open_robot(self) -> Any:
        from poppy_coach.robot import open_robot

        r = self.config.robot
        robot = open_robot(r.simulator, port=r.port or "auto", wrists=r.wrist_motors,
                           rest_posture=r.rest_posture or None,
                           on_warning=self._on_motor_warning,
                           on_stop=lambda reason: self.runner.post(SafetyStop(reason)))
        self._closers.append(("robot", robot.close))
        robot.rest()  # idle, the robot rests (gently, from wherever the motors are)
        return robot

    def _on_motor_warning(self, motor: str, temperature: float) -> None:
        """The safety monitor's warning (52 C): said aloud; at 55 C it stops the robot."""
        log.warning("motor %s warm (%.0f C)", motor, temperature)
        self.voice.say_phrase("motor_warm")

    def _open_link(self) -> None:
        import zenoh

        from poppy_coach.link.keys import health_key
        from poppy_coach.link.receiver import Receiver, ReceiverSettings
        from poppy_coach.results_publisher import ResultsPublisher
        from poppy_coach.session.health import HealthReporter

        link = self.config.link
        post = self.runner.post
        # Frames whose capture times run ahead of the wall clock are no person moving.
        self.receiver = Receiver(
            link, on_frame=lambda frame, _: post(frame),
            on_host_lost=lambda: post(HostLost()), on_host_back=lambda: post(HostBack()),
            settings=ReceiverSettings(max_pace=link.max_pace))
        self.receiver.start()
        self._closers.append(("receiver", self.receiver.close))
        # One zenoh session per process, so that it listens on link.listen once: the
        # receiver opens it (and closes it); the remote control and the results use it too.
        self.zenoh = self.receiver.session
        if self.config.records.publish:
            self.publisher = ResultsPublisher(self.zenoh, link.site, link.robot)
        health = self.zenoh.declare_publisher(health_key(link.site, link.robot),
                                              congestion_control=zenoh.CongestionControl.DROP)
        self.health = HealthReporter(self.receiver, self.robot, health.put)

    def _workshop(self) -> Any:
        """The taught exercises of the data directory, the programme file, the learning."""
        from poppy_coach.session.library import ExerciseLibrary
        from poppy_coach.session.programme import Programme
        from poppy_coach.session.teaching import Workshop

        data_dir = self.config.records.data_dir
        programme = Programme(data_dir, self.settings.programme)
        return Workshop(ExerciseLibrary(data_dir), programme,
                        demos=self.config.session.expert_demos,
                        unlike_below=self.settings.praise_threshold,
                        repetitions=round(sum(p.repetitions for p in self.settings.programme)
                                          / max(1, len(self.settings.programme))))

    def _load_models(self, workshop: Any) -> Callable[[str], Any]:
        from poppy_coach.session.models import assessor_factory

        return assessor_factory([p.exercise for p in self.programme],
                                self.config.session.language,
                                path_of=workshop.library.model_path)

    def _open_controls(self) -> None:
        from poppy_coach.button import (KeyboardControl, PressHandlers, RemoteControl,
                                        SessionButton, control_key)

        post = self.runner.post
        handlers = PressHandlers(on_press=lambda kind: post(Press(kind.value)),
                                 on_remote=lambda command: post(Remote(command)))
        try:
            self.button = SessionButton.from_config(self.config.button, handlers,
                                                    pin_factory=self.pin_factory)
            self._closers.append(("button", self.button.close))
        except Exception as e:  # no GPIO here (a PC), or gpiozero missing: remote only
            log.warning("no session button (%s): use the remote control or the keyboard", e)
        if self.config.button.remote:
            link = self.config.link
            remote = RemoteControl(self.zenoh, control_key(link.site, link.robot), handlers)
            self._closers.append(("remote control", remote.close))
        if self.keyboard:
            keyboard = KeyboardControl(handlers)
            self._closers.append(("keyboard", keyboard.close))

    # -- running --------------------------------------------------------------------------

    def run(self, stop: threading.Event, *, until_idle: bool = False) -> None:
        """Run the coach until ``stop`` is set (or, with ``until_idle``, a session is over)."""
        started = False
        while not stop.is_set():
            self.runner.step(LOOP_PERIOD)
            self.notifier.watchdog()
            if self.health is not None:
                self.health.tick(self.coach.state.value, self.coach.status)
            if until_idle:
                started = started or self.coach.state is not State.IDLE
                if started and self.coach.state is State.IDLE:
                    return

    def close(self) -> None:
        """End the session cleanly and close every part, newest first. Never raises."""
        t0 = time.monotonic()
        self.notifier.stopping()
        if self.runner.coach is not None:
            try:
                self.runner.drain()  # what the parts posted last (a record to write)
                self.coach.shutdown()
            except Exception:
                log.exception("could not end the session cleanly")
        if self.voice is not None:
            # The goodbye may be heard; what is longer is cut (the stop must take < 5 s).
            try:
                self.voice.wait_idle(STOP_GRACE)
            except Exception:
                log.exception("the voice failed")
        motion = self.robot.motion if self.robot is not None else None
        if motion is not None:  # on its way to rest: let it get there, within the budget
            motion.wait(max(0.0, STOP_GRACE - (time.monotonic() - t0)))
        for name, close in reversed(self._closers):
            try:
                close()
            except Exception:
                log.exception("closing the %s failed", name)
        self._closers.clear()
        self.notifier.close()
        log.info("stopped")


def serve(config: Config) -> int:
    """Run the service until SIGTERM or SIGINT; 0 on a clean stop."""
    stop = threading.Event()

    def on_signal(signum: int, frame: Any) -> None:
        log.info("%s received: stopping", signal.Signals(signum).name)
        stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    service = CoachService(config)
    try:
        try:
            service.start()
        except InputError:
            raise  # a bad configuration or model: the CLI names it, exit 2, no restart
        except Exception as e:  # no robot on the bus, no network...: systemd retries
            log.error("start-up failed: %s", e)
            return 1
        service.run(stop)
    finally:
        t0 = time.monotonic()
        service.close()
        log.info("shut down in %.2f s", time.monotonic() - t0)
    return 0
