"""The coaching state machine: one object that reacts to inputs and drives the parts.

States and what moves between them (inputs are the small dataclasses below and the
skeleton's ``Frame``):

    IDLE --short press / remote start--> INTRODUCING (intro + standing instructions spoken)
    IDLE --long press / remote teach--> TEACHING --press, or the Teacher's own end
             (stillness)--> IDLE (the taught move saved); with a ``workshop``, the move
             is a new exercise -> EXPERT_DEMOS (session.expert_demos: the therapist's
             demonstrations, the model learned, the exercise added to the programme) -> IDLE
    INTRODUCING --voice idle--> DEMONSTRATING (the robot plays the exercise, cues spoken)
    DEMONSTRATING --DemoDone--> WATCHING ("your turn"; frames go to the live assessor)
    WATCHING --repetition ended--> feedback; WATCHING again, DEMONSTRATING (replay),
             the next exercise's INTRODUCING, or the end of the session
    WATCHING --patient out of view / host lost--> PAUSED --patient back--> WATCHING
    PAUSED or WATCHING --timeout--> end of session (cleanly: summary, records closed)
    any session state --press, remote stop, very long press, safety stop--> end -> IDLE

Nothing here blocks: the robot plays in its own thread and calls back (``Cue``,
``DemoDone``), the voice speaks from its own queue, so speech never overlaps, and the
assessor is fed frame by frame. ``handle`` takes one input, ``tick`` checks the clock;
both are called from one thread (``session.runner.CoachRunner``), so the state needs no lock.
The parts are typed by the Protocols below so that the machine can be tested with fakes.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from enum import Enum
from pathlib import Path
from typing import Any, Callable, Iterable, Protocol

import numpy as np

from poppy_coach.analysis.live import LiveEvent, RepetitionEnded, RepetitionStarted
from poppy_coach.errors import InputError
from poppy_coach.skeleton.frame import Frame
from poppy_coach.skeleton.joints import UPPER_BODY

log = logging.getLogger(__name__)

_UPPER_BODY_INDEX = np.array([int(j) for j in UPPER_BODY])


# ---------------------------------------------------------------------------------------
# The parts the coach drives, as it needs them.

class Robot(Protocol):
    def demonstrate(self, exercise: str, on_cue: Callable[[str], None],
                    on_done: Callable[[], None]) -> None:
        """Start playing ``exercise`` and return at once; ``on_done`` when it has finished."""

    def instructions(self, exercise: str) -> list[str]:
        """Names of the phrases of the exercise's standing instructions."""

    def stop(self) -> None:
        """Stop any motion safely and go to the rest posture."""

    def rest(self) -> None:
        """Go to the rest posture (idle)."""

    def teach_start(self, on_done: Callable[[], None] | None = None) -> None:
        """Make the arms compliant and record what the therapist's hands do; ``on_done``
        when the recording ends by itself (the arms still for a while)."""

    def teach_stop(self) -> str:
        """Stop recording, save the move, return its name ("" when nothing was saved)."""

    def duration(self, exercise: str) -> float:
        """Seconds the exercise takes at speed 1."""


class Voice(Protocol):  # poppy_coach.voice.Voice
    def say_phrase(self, name: str, **fields: object) -> object:
        """Queue a sentence of the phrase book; returns at once."""

    def say(self, text: str) -> None:
        """Queue a sentence given as text (the assessor's advice); returns at once."""

    def busy(self) -> bool:
        """True while a sentence is being spoken or waits in the queue."""

    def cancel(self) -> None:
        """Drop the queued sentences and cut the one being spoken."""


class Assessor(Protocol):  # poppy_coach.analysis.live.LiveAssessor
    def push(self, t: float, positions: np.ndarray, orientations: np.ndarray,
             tracking: np.ndarray) -> list[LiveEvent]: ...

    def reset(self) -> None: ...


class SessionLog(Protocol):
    def append(self, record: dict) -> None:
        """Write one record durably (fsync) before returning."""

    def close(self) -> None: ...


class Records(Protocol):
    def open_session(self, patient: str, started: datetime) -> SessionLog: ...


class Publisher(Protocol):  # poppy_coach.results_publisher.ResultsPublisher
    def begin_session(self, session_id: str, patient: str | None = None) -> None: ...

    def publish(self, kind: str, payload: dict) -> object: ...


class LinkCounts(Protocol):  # poppy_coach.session.health.HealthReporter
    def begin(self) -> None:
        """A session starts: count the link's frames from now."""

    def end(self) -> dict:
        """The link's counts since ``begin`` (received, lost, dropped...), for the record."""


# ---------------------------------------------------------------------------------------
# Inputs.

@dataclass(frozen=True)
class Press:
    """A button press: "short", "long" or "very_long"."""
    kind: str


@dataclass(frozen=True)
class Remote:
    """A command from the remote control (a zenoh key): "start", "teach", "stop" or
    "discard" (the last expert demonstration)."""
    command: str


@dataclass(frozen=True)
class HostLost:
    pass


@dataclass(frozen=True)
class HostBack:
    pass


@dataclass(frozen=True)
class Cue:
    """The robot's demonstration reached a spoken cue (a phrase name)."""
    phrase: str


@dataclass(frozen=True)
class DemoDone:
    """The robot's demonstration ended; ``demo_id`` tells which one (None: the current)."""
    demo_id: int | None = None


@dataclass(frozen=True)
class SafetyStop:
    """The robot's safety monitor stopped the motion (overheating, lost bus)."""
    reason: str


@dataclass(frozen=True)
class TeachDone:
    """The teaching recording ended by itself (the arms were still for a while)."""


Input = Press | Remote | Frame | HostLost | HostBack | Cue | DemoDone | SafetyStop | TeachDone


# ---------------------------------------------------------------------------------------
# Settings and the feedback rule.

@dataclass(frozen=True)
class ExercisePlan:
    exercise: str
    repetitions: int


@dataclass(frozen=True)
class CoachSettings:
    """The session's rules; ``from_config`` takes them from the [session] section."""
    programme: tuple[ExercisePlan, ...] = (ExercisePlan("CTK", 3),)
    patient: str = "patient"
    praise_threshold: float = 80.0    # KERAAL's threshold for praise
    replay_threshold: float = 30.0    # ... and for replaying the demonstration
    same_error_replays: int = 3       # the same error this many times in a row: replay
    absent_after_s: float = 3.0       # no tracked body for this long: the patient has left
    patient_absent_timeout: float = 60.0     # paused for this long: the session ends
    no_repetition_timeout_s: float = 180.0   # watching without a repetition: the session ends

    @classmethod
    def from_config(cls, session: Any, **overrides: Any) -> "CoachSettings":
        """From a ``poppy_coach.config.SessionConfig``."""
        settings = dict(programme=tuple(ExercisePlan(e.exercise, e.repetitions)
                                        for e in session.programme),
                        patient=session.patient, praise_threshold=session.praise_threshold,
                        replay_threshold=session.replay_threshold,
                        same_error_replays=session.same_error_replays,
                        absent_after_s=session.patient_absent_after,
                        patient_absent_timeout=session.patient_absent_timeout,
                        no_repetition_timeout_s=session.no_repetition_timeout)
        return cls(**(settings | overrides))


class State(Enum):
    IDLE = "idle"
    TEACHING = "teaching"
    EXPERT_DEMOS = "expert demonstrations"
    INTRODUCING = "introducing"
    DEMONSTRATING = "demonstrating"
    WATCHING = "watching"
    PAUSED = "paused"


class Feedback(Enum):
    PRAISE = "praise"
    ADVICE = "advice"
    REPLAY = "replay"
    ENCOURAGE = "encourage"


def choose_feedback(score: float, error_streak: int, has_error: bool,
                    settings: CoachSettings) -> Feedback:
    """What to say after a repetition (KERAAL's rules, thresholds from the settings).

    ``error_streak`` counts the repetitions in a row, this one included, with the same error.
    """
    if score < settings.replay_threshold or error_streak >= settings.same_error_replays:
        return Feedback.REPLAY
    if has_error:
        return Feedback.ADVICE
    if score >= settings.praise_threshold:
        return Feedback.PRAISE
    return Feedback.ENCOURAGE


def body_in_view(tracking: np.ndarray) -> bool:
    """A frame shows the patient when most upper-body joints are tracked or inferred."""
    return int(np.count_nonzero(np.asarray(tracking)[_UPPER_BODY_INDEX])) * 2 > len(UPPER_BODY)


# ---------------------------------------------------------------------------------------

@dataclass
class _ExerciseProgress:
    plan: ExercisePlan
    scores: list[float] = field(default_factory=list)
    error_key: tuple[str, str] | None = None
    error_streak: int = 0
    encourage_left: int | None = None  # encouragement to say once the voice is silent
    repetition_started_wall: float | None = None


class Coach:
    """The coaching session; feed it inputs with ``handle`` and call ``tick`` often."""

    def __init__(self, robot: Robot, voice: Voice, assessor_for: Callable[..., Assessor],
                 records: Records, settings: CoachSettings = CoachSettings(),
                 publisher: Publisher | None = None,
                 post: Callable[[Input], None] | None = None,
                 on_state: Callable[[str], None] | None = None,
                 clock: Callable[[], float] = time.monotonic,
                 link: LinkCounts | None = None, workshop: Any = None):
        self.robot = robot
        self.voice = voice
        self.assessor_for = assessor_for
        self.records = records
        self.settings = settings
        self.publisher = publisher
        # Callbacks from the robot's thread come back through ``post`` (the runner's inbox);
        # without a runner (tests) they are handled at once.
        self.post = post or self.handle
        self.on_state = on_state  # called with ``status()`` at each change of state
        self.clock = clock
        self.link = link  # the link's counts go into each session_end record
        self.state = State.IDLE
        self.host_present = True
        self._log: SessionLog | None = None
        self._assessor: Assessor | None = None
        self._positions_only = False  # the assessor's mode, following the frames' source
        self._remaining: list[ExercisePlan] = []
        self._progress: _ExerciseProgress | None = None
        self._done: list[_ExerciseProgress] = []
        self._last_seen = 0.0
        self._last_progress = 0.0
        self._paused_since = 0.0
        self._demo_id = 0
        self._started = 0.0
        # session.teaching.Workshop: a taught move becomes an exercise (None: only a move).
        self.workshop = workshop
        self.expert = None  # session.expert_demos.ExpertDemos while in EXPERT_DEMOS

    # -- inputs ---------------------------------------------------------------------------

    def handle(self, item: Input) -> None:
        if isinstance(item, (HostLost, HostBack)):
            self.host_present = isinstance(item, HostBack)
        if self.state is State.EXPERT_DEMOS:
            self.expert.handle(item)
        elif isinstance(item, Frame):
            self._on_frame(item)
        elif isinstance(item, Press):
            self._on_press(item.kind)
        elif isinstance(item, Remote):
            self._on_remote(item.command)
        elif isinstance(item, Cue):
            if self.state is State.DEMONSTRATING:
                self.voice.say_phrase(item.phrase)
        elif isinstance(item, DemoDone):
            if item.demo_id in (None, self._demo_id):
                self._on_demo_done()
        elif isinstance(item, HostLost):
            if self.state is State.WATCHING:
                self._pause("host_lost")
        elif isinstance(item, HostBack):
            self._emit("host_back")
        elif isinstance(item, SafetyStop):
            if self.state is State.TEACHING:
                self._stop_teaching(then_demos=False)
            elif self.state is not State.IDLE:
                self._end("safety", detail=item.reason)
        elif isinstance(item, TeachDone):
            if self.state is State.TEACHING:
                self._stop_teaching()
        else:
            log.warning("ignored unknown input %r", item)

    def tick(self) -> None:
        now = self.clock()
        s = self.settings
        if self.state is State.EXPERT_DEMOS:
            self.expert.tick()
        elif self.state is State.INTRODUCING and not self.voice.busy():
            self._start_demo()
        elif self.state is State.WATCHING:
            if now - self._last_seen > s.absent_after_s:
                self._pause("patient_left")
            elif now - self._last_progress > s.no_repetition_timeout_s:
                self._end("timeout")
            elif self._progress.encourage_left is not None and not self.voice.busy():
                self.voice.say_phrase("encourage", left=self._progress.encourage_left)
                self._progress.encourage_left = None
        elif self.state is State.PAUSED and now - self._paused_since > s.patient_absent_timeout:
            self._end("timeout")

    def status(self) -> str:
        """One line for people: the state, and the exercise and repetition in progress."""
        p = self._progress
        if self.state is State.EXPERT_DEMOS:
            return f"{self.state.value}, {self.expert.status()}"
        if p is None or self.state is State.IDLE:
            return self.state.value
        return (f"{self.state.value}: {p.plan.exercise}, {len(p.scores)} of "
                f"{p.plan.repetitions} repetitions done")

    def shutdown(self, reason: str = "shutdown") -> None:
        """End any session cleanly (motion stopped, records closed): the service is stopping
        ("shutdown") or something failed ("error")."""
        if self.state is State.TEACHING:
            self._stop_teaching(then_demos=False)
        elif self.state is State.EXPERT_DEMOS:
            self.expert.abort()
        elif self.state is not State.IDLE:
            self._end(reason)

    # -- button and remote ----------------------------------------------------------------

    def _on_press(self, kind: str) -> None:
        if self.state is State.IDLE:
            if kind == "short":
                self._start_session()
            elif kind == "long":
                self._start_teaching()
            elif kind == "very_long":
                self.robot.stop()
        elif self.state is State.TEACHING:
            self._stop_teaching(then_demos=kind != "very_long")
            if kind == "very_long":
                self.robot.stop()
        else:
            self._end("stopped")

    def _on_remote(self, command: str) -> None:
        if command == "start" and self.state is State.IDLE:
            self._start_session()
        elif command == "teach" and self.state is State.IDLE:
            self._start_teaching()
        elif command == "stop":
            if self.state is State.TEACHING:
                self._stop_teaching()
            elif self.state is not State.IDLE:
                self._end("stopped")
        else:
            log.info("remote command %r ignored in state %s", command, self.state.value)

    def _start_teaching(self) -> None:
        self.robot.teach_start(on_done=lambda: self.post(TeachDone()))
        self.voice.say_phrase("teach_start")
        self._set(State.TEACHING)

    def _stop_teaching(self, then_demos: bool = True) -> None:
        name = self.robot.teach_stop()
        if name and self.workshop is not None:
            self._emit("exercise_taught", exercise=name)
            if then_demos:
                self._start_expert_demos(name)
                return
        elif name:
            self.voice.say_phrase("teach_saved", move=name)
            self._emit("move_taught", move=name)
        elif getattr(self.robot, "teach_problem", "") == "not_saved":  # a full disk
            self.voice.say_phrase("teach_not_saved")
            self._emit("nothing_taught", reason="not_saved")
        else:  # nothing moved, or the recording failed (the robot logged why)
            self.voice.say_phrase("teach_nothing")
            self._emit("nothing_taught")
        self._set(State.IDLE)

    def _start_expert_demos(self, exercise: str) -> None:
        from poppy_coach.session.expert_demos import ExpertDemos
        from poppy_coach.session.library import taught_number

        def end() -> None:
            self.expert = None
            self._set(State.IDLE)

        self.expert = ExpertDemos(exercise, taught_number(exercise), self.robot, self.voice,
                                  self.workshop, post=self.post, clock=self.clock,
                                  host_present=lambda: self.host_present, on_end=end,
                                  host_timeout=self.settings.patient_absent_timeout)
        self._set(State.EXPERT_DEMOS)
        self.expert.start()

    # -- the session ----------------------------------------------------------------------

    def _start_session(self) -> None:
        started = datetime.now(timezone.utc)
        try:
            self._log = self.records.open_session(self.settings.patient, started)
        except (OSError, InputError) as e:  # a full disk, a bad pseudonym: coach all the same
            log.error("this session is not recorded: %s", e)
            self._log = None
        if self.publisher is not None:
            # Results are published under the record file's name, so the two match.
            path = getattr(self._log, "path", None)
            session_id = Path(path).stem if path else f"{started:%Y-%m-%dT%H%M%SZ}"
            self._guarded_publish(self.publisher.begin_session, session_id,
                                  self.settings.patient)
        self._remaining = list(self._programme())
        self._done = []
        if self.link is not None:
            self._guarded("counting the link", self.link.begin)
        self._record("session_start", patient=self.settings.patient,
                     programme=[{"exercise": p.exercise, "repetitions": p.repetitions}
                                for p in self._remaining])
        self._started = self.clock()
        self.voice.say_phrase("session_start", count=len(self._remaining))
        self._next_exercise()

    def _next_exercise(self) -> None:
        if self._progress is not None:
            self._done.append(self._progress)
            self._progress = None
        if not self._remaining:
            self._end("completed")
            return
        plan = self._remaining.pop(0)
        self._progress = _ExerciseProgress(plan)
        self._assessor = self.assessor_for(plan.exercise, positions_only=self._positions_only)
        try:
            self.voice.say_phrase(f"intro_{plan.exercise.lower()}",
                                  repetitions=plan.repetitions)
        except InputError:  # an exercise taught on this robot has no introduction of its own
            self._introduce_taught(plan)
        for phrase in self.robot.instructions(plan.exercise):
            self.voice.say_phrase(phrase)
        self._record("exercise_start", exercise=plan.exercise, repetitions=plan.repetitions)
        self._set(State.INTRODUCING)

    def _start_demo(self) -> None:
        self._demo_id += 1
        demo_id = self._demo_id
        self._set(State.DEMONSTRATING)
        # The robot calls back from its own thread; the id drops a stale ``DemoDone`` of a
        # demonstration that was stopped.
        self.robot.demonstrate(self._progress.plan.exercise,
                               on_cue=lambda phrase: self.post(Cue(phrase)),
                               on_done=lambda: self.post(DemoDone(demo_id)))

    def _on_demo_done(self) -> None:
        if self.state is not State.DEMONSTRATING:
            return
        self.voice.say_phrase("your_turn")
        self._assessor.reset()
        now = self.clock()
        self._last_seen = self._last_progress = now
        self._set(State.WATCHING)
        if not self.host_present:
            self._pause("host_lost")

    def _on_frame(self, frame: Frame) -> None:
        if self.state not in (State.WATCHING, State.PAUSED):
            return
        if not body_in_view(frame.tracking):
            return
        self._last_seen = self.clock()
        if self.state is State.PAUSED:
            if not self.host_present:
                return
            self.voice.say_phrase("welcome_back")
            self._last_progress = self._last_seen
            self._set(State.WATCHING)
        if frame.orientations_derived != self._positions_only:
            # Orientations derived from positions lack the twist about each bone: such a
            # source is assessed on positions only (the model's own calibration for it).
            self._positions_only = frame.orientations_derived
            log.info("the sensor %s orientations: assessing on %s", "has no" if
                     self._positions_only else "gives", "positions only" if
                     self._positions_only else "positions and orientations")
            self._assessor = self.assessor_for(self._progress.plan.exercise,
                                               positions_only=self._positions_only)
        # Frames come checked (the wire decoder drops and counts malformed ones).
        events = self._assessor.push(frame.t, frame.positions, frame.orientations,
                                     frame.tracking)
        for event in events:
            self._on_assessment(event)
            if self.state is not State.WATCHING:
                break  # the exercise or the session ended: the rest of the events are moot

    def _on_assessment(self, event: LiveEvent) -> None:
        p = self._progress
        if isinstance(event, RepetitionStarted):
            p.encourage_left = None
            p.repetition_started_wall = time.time()
            self._last_progress = self.clock()
        elif isinstance(event, RepetitionEnded):
            self._on_repetition(event)

    def _on_repetition(self, event: RepetitionEnded) -> None:
        p = self._progress
        self._last_progress = self.clock()
        if not event.recognised:
            self._on_other_movement(event)
            return
        error = event.error or self._weakest_part(event)
        key = (error["label"], error["body_part"]) if error else None
        if key is not None and key == p.error_key:
            p.error_streak += 1
        else:
            p.error_key, p.error_streak = key, (1 if key else 0)
        score = float(event.global_score)
        feedback = choose_feedback(score, p.error_streak, key is not None, self.settings)
        # The error comes with the repetition's end (the classifier reads all of it): its
        # advice is said then, before a replayed demonstration too. A taught exercise's
        # weakest part (FOLLOW) names a phrase of the phrase book; its sentence is recorded.
        advice = None
        if key and key[0] == FOLLOW:
            advice = self.voice.say_phrase(error["advice"]) or error["advice"]
            error = {**error, "advice": advice}
        elif error and error.get("advice"):
            advice = error["advice"]
            self.voice.say(advice)
        p.scores.append(score)
        done = len(p.scores)
        left = p.plan.repetitions - done
        record = {
            "exercise": p.plan.exercise, "repetition": done,
            "start": event.start, "end": event.end,
            "started_at": p.repetition_started_wall, "ended_at": time.time(),
            "global_score": score, "body_parts": dict(event.body_parts),
            "segments": list(event.segments), "error": error,
            "occluded": dict(event.occluded),
            "feedback": feedback.value,
            "advice_given": advice,
        }
        self._record("repetition", **record)
        self._emit("repetition", exercise=p.plan.exercise, n=done, score=f"{score:.0f}",
                   feedback=feedback.value, error=f"{key[0]}/{key[1]}" if key else "none")
        if self.publisher is not None:
            self._publish("repetition", record)
        if feedback is Feedback.PRAISE:
            self.voice.say_phrase("praise")
        if left <= 0:
            self.voice.say_phrase("exercise_summary", count=done, score=round(_mean(p.scores)),
                                  best=round(max(p.scores)))
            self._record("exercise_end", exercise=p.plan.exercise, repetitions=done,
                         mean_score=_mean(p.scores))
            self._next_exercise()
        elif feedback is Feedback.REPLAY:
            p.error_key, p.error_streak = None, 0
            self.voice.say_phrase("replay_demo")
            self._assessor.reset()
            self._start_demo()
        elif feedback is Feedback.ENCOURAGE:
            self.voice.say_phrase("encourage", left=left)
        else:
            # After praise or advice, encouragement too, but only into silence and before
            # the next repetition starts: it never queues up nor talks over the movement.
            p.encourage_left = left

    def _on_other_movement(self, event: RepetitionEnded) -> None:
        """A movement that is not the exercise: not counted, no advice on a movement the
        patient did not try; the robot shows the exercise again."""
        p = self._progress
        self._record("repetition_not_recognised", exercise=p.plan.exercise,
                     start=event.start, end=event.end, global_score=float(event.global_score))
        self._emit("not_recognised", exercise=p.plan.exercise)
        p.error_key, p.error_streak = None, 0
        self.voice.say_phrase("not_this_exercise")
        self._assessor.reset()
        self._start_demo()

    def _weakest_part(self, event: RepetitionEnded) -> dict | None:
        """A model learned from correct demonstrations only (an exercise taught on this
        robot) recognises no error: the advice is about the body part that scored lowest
        (the part at fault scores lowest: docs/table1.md) when that part scores below both
        the praise level and the model's pass level (the worst held-out expert demo's
        score: an expert-like part gets no advice, as with a classifier)."""
        model = getattr(self._assessor, "model", None)
        if model is None or getattr(model, "classifier", True) is not None:
            return None
        calibration = model.position_calibration if self._positions_only else model.calibration
        parts = dict(event.body_parts)
        if not parts:
            return None
        part = min(parts, key=parts.get)
        if parts[part] >= min(calibration.pass_score, self.settings.praise_threshold):
            return None
        return {"label": FOLLOW, "body_part": part, "confidence": None,
                "advice": f"follow_{part}"}

    def _pause(self, reason: str) -> None:
        self._progress.encourage_left = None
        self._paused_since = self.clock()
        self._assessor.reset()  # the repetition in progress is lost, not half-scored
        self.voice.say_phrase(reason)
        self._set(State.PAUSED, reason=reason)

    def _end(self, reason: str, detail: str = "") -> None:
        """End the session from any state: motion stopped, summary spoken, records closed."""
        abrupt = reason in _ABRUPT_ENDS
        if self.state is State.DEMONSTRATING or abrupt:
            self._demo_id += 1  # a late DemoDone of the stopped demonstration is ignored
            self._guarded("stopping the robot", self.robot.stop)
        else:
            self._guarded("sending the robot to rest", self.robot.rest)
        if self._progress is not None:
            self._done.append(self._progress)
            self._progress = None
        scores = [s for p in self._done for s in p.scores]
        minutes = max(1, round((self.clock() - self._started) / 60))

        def speak() -> None:
            if abrupt:
                self.voice.cancel()  # what was still to be said no longer applies
            if reason != "completed":
                self.voice.say_phrase(f"session_{reason}")
            self.voice.say_phrase("session_summary", count=len(scores),
                                  score=round(_mean(scores)), minutes=minutes)

        self._guarded("speaking the end of the session", speak)
        summary = {
            "reason": reason, "detail": detail, "repetitions": len(scores),
            "mean_score": _mean(scores),
            "exercises": [{"exercise": p.plan.exercise, "repetitions": len(p.scores),
                           "mean_score": _mean(p.scores)} for p in self._done],
        }
        if self.link is not None:  # frames lost or refused are part of what the session was
            self._guarded("counting the link", lambda: summary.update(link=self.link.end()))
        self._record("session_end", **summary)
        if self.publisher is not None:
            self._publish("session", summary)
        if self._log is not None:
            self._log.close()
            self._log = None
        self._assessor = None
        self._remaining = []
        self._set(State.IDLE, reason=reason)

    def _programme(self) -> tuple[ExercisePlan, ...]:
        """The workshop's programme file (the configuration's until changed), read at the
        start of each session; a bad file is logged and the configuration's is used."""
        if self.workshop is None:
            return self.settings.programme
        return self.workshop.programme.entries_or_default()

    def _introduce_taught(self, plan: ExercisePlan) -> None:
        from poppy_coach.session.library import taught_number

        number = taught_number(plan.exercise)
        if number:
            self.voice.say_phrase("intro_taught_exercise", number=number,
                                  repetitions=plan.repetitions)
        else:
            self.voice.say_phrase("intro_taught", exercise=plan.exercise,
                                  repetitions=plan.repetitions)

    # -- helpers --------------------------------------------------------------------------

    def _guarded(self, what: str, action: Callable[[], object]) -> None:
        """Run ``action``; a failure is logged, so that the session's end is still recorded."""
        try:
            action()
        except Exception:
            log.exception("%s failed while ending the session", what)

    def _set(self, state: State, **fields: object) -> None:
        self.state = state
        self._emit(f"state={state.value}", **fields)
        if self.on_state is not None:
            try:
                self.on_state(self.status())
            except Exception:
                log.exception("state listener failed")

    def _emit(self, what: str, **fields: object) -> None:
        """One log line per event (journald keeps them): ``what key=value ...``."""
        log.info("%s", " ".join([what] + [f"{k}={v}" for k, v in fields.items()]))

    def _record(self, kind: str, **fields: object) -> None:
        if self._log is None:
            return
        try:
            self._log.append({"type": kind, **fields})
        except OSError:
            # A full or failing disk must not stop the coaching; the therapist loses the line.
            log.exception("could not write the session record %s", kind)

    def _publish(self, kind: str, payload: dict) -> None:
        self._guarded_publish(self.publisher.publish, kind, payload)

    @staticmethod
    def _guarded_publish(call: Callable, *args: object) -> None:
        try:
            call(*args)
        except Exception:  # the network is never a reason to stop coaching
            log.exception("could not publish (%s)", args[0])


# The "error" of a taught exercise's repetition: a body part to move more like the robot.
FOLLOW = "follow"

# Ends that stop the motion at once and drop what was still to be said.
_ABRUPT_ENDS = ("stopped", "safety", "shutdown", "error")


def _mean(values: Iterable[float]) -> float:
    values = list(values)
    return float(sum(values) / len(values)) if values else 0.0
