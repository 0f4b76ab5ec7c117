"""The therapist's demonstrations of a newly taught exercise, driven by the coach.

Once a move is saved as a new exercise, the coach hands its inputs to ``ExpertDemos``:

    DEMONSTRATING  the robot plays the new exercise (its cues spoken)
    CUEING         "Your turn: demonstration n of N. Go." is being said
    RECORDING      the frames of one window (teaching.DemoWindow) -> saved -> "Thank you"
                   -> CUEING for the next, or LEARNING when N are recorded
    WAITING_HOST   the Kinect host was lost: the window's frames are dropped; its return
                   opens the window again; a long absence ends the demonstrations
    LEARNING       teaching.Workshop.learn in a thread -> ``Learned`` -> said -> the end

A short press (or the remote's "discard") discards the last demonstration and records it
again; a long press or the remote's "stop" ends the demonstrations: the model is learned
from those recorded if there are enough, else the robot says how many are missing. Every
demonstration is on disk as soon as it is recorded, so nothing taught is lost.
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass
from enum import Enum
from typing import Any, Callable

from poppy_coach.errors import InputError
from poppy_coach.session.coach import (Cue, HostBack, HostLost, Press, Remote, SafetyStop,
                                       body_in_view)
from poppy_coach.session.teaching import MIN_DEMOS, DemoWindow, Learned, Workshop
from poppy_coach.skeleton.frame import Frame
from poppy_coach.skeleton.recording import Recording

log = logging.getLogger(__name__)

NO_FRAMES_GRACE = 10.0  # wall seconds past a window's length without frames: it is closed
MAX_EMPTY_WINDOWS = 3  # windows in a row without anybody in view: the demonstrations end


@dataclass(frozen=True)
class ExpertDemoDone:
    """The robot's demonstration for the therapist ended (``token`` tells which)."""
    token: int


class Phase(Enum):
    DEMONSTRATING = "demonstrating"
    CUEING = "cueing"
    RECORDING = "recording"
    WAITING_HOST = "waiting for the camera"
    LEARNING = "learning"


class ExpertDemos:
    """One exercise's demonstrations; ``on_end()`` when it is over (learned or not)."""

    def __init__(self, exercise: str, number: int, robot: Any, voice: Any, workshop: Workshop,
                 *, post: Callable[[object], None], clock: Callable[[], float],
                 host_present: Callable[[], bool], on_end: Callable[[], None],
                 host_timeout: float = 60.0):
        self.exercise = exercise
        self.number = number
        self.robot = robot
        self.voice = voice
        self.workshop = workshop
        self.post = post
        self.clock = clock
        self.host_present = host_present
        self.on_end = on_end
        self.host_timeout = host_timeout
        self.phase = Phase.DEMONSTRATING
        self.demos: list[tuple[int, Recording]] = []  # (file number, recording), in order
        self.window: DemoWindow | None = None
        self.window_number = 0  # counts every window opened: the therapist's cue to go
        self._file_number = 0
        self._window_seconds = workshop.window_seconds(robot.duration(exercise))
        self._since = 0.0
        self._empty_windows = 0
        self._token = 0
        self._finishing = False  # the therapist ended it: learn from what there is

    # -- inputs ---------------------------------------------------------------------------

    def start(self) -> None:
        self.voice.say_phrase("teach_saved_exercise", number=self.number,
                              demos=self.workshop.demos)
        self._demonstrate()

    def handle(self, item: object) -> None:
        if isinstance(item, Frame):
            if self.phase is Phase.RECORDING and body_in_view(item.tracking):
                if self.window.push(item.t, item.positions, item.orientations, item.tracking,
                                    item.orientations_derived):
                    self._close_window()
        elif isinstance(item, Cue):
            if self.phase is Phase.DEMONSTRATING:
                self.voice.say_phrase(item.phrase)
        elif isinstance(item, ExpertDemoDone):
            if item.token == self._token and self.phase is Phase.DEMONSTRATING:
                self._next_window()
        elif isinstance(item, Press):
            self._on_press(item.kind)
        elif isinstance(item, Remote):
            if item.command == "stop":
                self._on_press("long")
            elif item.command == "discard":
                self._on_press("short")
            else:
                log.info("remote command %r ignored while recording demonstrations",
                         item.command)
        elif isinstance(item, HostLost):
            if self.phase in (Phase.CUEING, Phase.RECORDING):
                log.warning("the camera was lost: demonstration %d of %s is not recorded",
                            self._current, self.exercise)
                self._wait_for_host()
        elif isinstance(item, HostBack):
            if self.phase is Phase.WAITING_HOST:
                self.voice.say_phrase("demo_host_back")
                self._next_window()
        elif isinstance(item, SafetyStop):
            if self.phase is not Phase.LEARNING:
                self._finish()
        elif isinstance(item, Learned):
            self._on_learned(item)

    def tick(self) -> None:
        now = self.clock()
        if self.phase is Phase.CUEING and not self.voice.busy():
            if not self.host_present():
                self._wait_for_host()
                return
            self.window_number += 1
            self.window = DemoWindow(self._window_seconds,
                                     f"{self.exercise} demonstration {self._current}")
            self._since = now
            self.phase = Phase.RECORDING
            log.info("demonstration %d of %s: recording for %.1f s", self._current,
                     self.exercise, self._window_seconds)
        elif self.phase is Phase.RECORDING and \
                now - self._since > self._window_seconds + NO_FRAMES_GRACE:
            self._close_window()  # the frames stopped coming: what there is, or nobody
        elif self.phase is Phase.WAITING_HOST and now - self._since > self.host_timeout:
            log.warning("the camera did not come back in %.0f s: demonstrations end",
                        self.host_timeout)
            self._finish()

    def abort(self) -> None:
        """The service stops: motion stopped; what is recorded stays on disk."""
        self._token += 1
        self.robot.stop()
        self.phase = Phase.LEARNING  # nothing more is recorded
        self.on_end()

    def status(self) -> str:
        return (f"{self.phase.value}: {self.exercise}, {len(self.demos)} of "
                f"{self.workshop.demos} demonstrations recorded")

    # -- steps ----------------------------------------------------------------------------

    @property
    def _current(self) -> int:
        """The number of the demonstration being (or next) recorded."""
        return len(self.demos) + 1

    def _demonstrate(self) -> None:
        self._token += 1
        token = self._token
        self.phase = Phase.DEMONSTRATING
        self.robot.demonstrate(self.exercise, on_cue=lambda phrase: self.post(Cue(phrase)),
                               on_done=lambda: self.post(ExpertDemoDone(token)))

    def _next_window(self) -> None:
        self.window = None
        self.phase = Phase.CUEING
        self.voice.say_phrase("demo_go", n=self._current, total=self.workshop.demos)

    def _wait_for_host(self) -> None:
        """The camera is gone: the demonstration is recorded again once it is back."""
        self.voice.say_phrase("demo_host_lost", n=self._current)
        self.window = None
        self._since = self.clock()
        self.phase = Phase.WAITING_HOST

    def _close_window(self) -> None:
        window, self.window = self.window, None
        n = self._current
        try:
            recording = window.recording()
        except InputError as e:
            log.warning("demonstration %d: %s", n, e)
            self._empty_windows += 1
            if self._empty_windows >= MAX_EMPTY_WINDOWS:
                self._finish()
                return
            self.voice.say_phrase("demo_nobody", n=n)
            self._next_window()
            return
        self._empty_windows = 0
        self._file_number += 1
        try:
            self.workshop.save_demo(self.exercise, self._file_number, recording)
        except OSError as e:  # a full disk: the demos recorded so far are kept
            log.error("cannot save demonstration %d of %s: %s", n, self.exercise, e)
            self.voice.say_phrase("demo_not_saved", n=n)
            self._finish()
            return
        self.demos.append((self._file_number, recording))
        self.voice.say_phrase("demo_recorded", n=n)
        if len(self.demos) < self.workshop.demos:
            self._next_window()
        else:
            self._learn()

    def _on_press(self, kind: str) -> None:
        if self.phase is Phase.LEARNING:
            log.info("press ignored while learning %s", self.exercise)
            return
        if kind != "short":
            if kind == "very_long":
                self.robot.stop()
            self._finish()
            return
        if self.phase is Phase.DEMONSTRATING:
            return  # the robot shows the exercise first; nothing to discard yet
        if self.demos:  # the last one recorded; else the one being recorded
            number, _ = self.demos.pop()
            self.workshop.discard_demo(self.exercise, number)
        self.voice.say_phrase("demo_discarded", n=self._current)
        log.info("demonstration %d of %s discarded", self._current, self.exercise)
        self._next_window()

    def _finish(self) -> None:
        """The therapist (or a failure) ended the demonstrations: learn from what there is."""
        self._finishing = True
        self.window = None
        if len(self.demos) >= MIN_DEMOS:
            self._learn()
            return
        log.warning("%s: %d demonstrations, %d needed: no model learned", self.exercise,
                    len(self.demos), MIN_DEMOS)
        self.voice.say_phrase("demos_too_few", count=len(self.demos), number=self.number,
                              needed=MIN_DEMOS)
        self.phase = Phase.LEARNING
        self.on_end()

    def _learn(self) -> None:
        self.phase = Phase.LEARNING
        self.voice.say_phrase("learning", number=self.number)
        recordings = [r for _, r in self.demos]

        def learn() -> None:
            try:
                result = self.workshop.learn(self.exercise, recordings)
            except Exception as e:  # never lost in a thread: the coach says it failed
                log.exception("learning %s failed", self.exercise)
                result = Learned(self.exercise, len(recordings), error=repr(e))
            self.post(result)

        threading.Thread(target=learn, name=f"learn-{self.exercise}", daemon=True).start()

    def _on_learned(self, result: Learned) -> None:
        if self.phase is not Phase.LEARNING or result.exercise != self.exercise:
            return
        for n in result.unlike:
            part, score = result.weakest[n - 1]
            log.warning("demonstration %d of %s is not like the others: scored by the model "
                        "of the others, its %s %.0f %% (below %.0f %%), global %.0f %%", n,
                        self.exercise, part.replace("_", " "), score,
                        self.workshop.unlike_below, result.scores[n - 1])
        if result.ok:
            for n in result.unlike:
                self.voice.say_phrase("demo_unlike", n=n)
            self.voice.say_phrase("learned", number=self.number, count=len(result.used))
        elif result.unlike and not self._finishing:
            # Too few alike: the unlike ones are discarded and the therapist shows more.
            for n in sorted(result.unlike, reverse=True):
                number, _ = self.demos.pop(n - 1)
                self.workshop.discard_demo(self.exercise, number)
            self.voice.say_phrase("demo_unlike_again", n=result.unlike[0])
            self._next_window()
            return
        elif result.unlike:
            self.voice.say_phrase("demo_unlike", n=result.unlike[0])
            self.voice.say_phrase("demos_too_few", count=len(result.used), number=self.number,
                                  needed=MIN_DEMOS)
        else:
            log.error("%s not learned: %s", self.exercise, result.error)
            self.voice.say_phrase("learn_failed", number=self.number)
        self.on_end()
