"""The coaching state machine with fakes of the robot, voice, assessor and records."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest

from poppy_coach.phrases import LANGUAGES, PhraseBook
from poppy_coach.session.coach import (
    Coach, CoachSettings, Cue, DemoDone, ExercisePlan, Feedback, HostBack, HostLost,
    Press, Remote, SafetyStop, State, body_in_view, choose_feedback)
from poppy_coach.session.runner import MAX_QUEUED_FRAMES, CoachRunner
from poppy_coach.skeleton.frame import Frame
from poppy_coach.skeleton.joints import N_JOINTS

from poppy_coach.analysis.live import RepetitionEnded, RepetitionStarted
from poppy_coach.errors import InputError


class FakeRobot:
    PHRASES = ("back_straight", "breathe_in", "raise_arms", "late_cue")

    def __init__(self):
        self.calls: list[str] = []
        self.on_cue = self.on_done = None
        self.demonstrations: list[str] = []

    def demonstrate(self, exercise, on_cue, on_done):
        self.demonstrations.append(exercise)
        self.on_cue, self.on_done = on_cue, on_done

    def instructions(self, exercise):
        return ["back_straight", "breathe_in"]

    def stop(self):
        self.calls.append("stop")

    def rest(self):
        self.calls.append("rest")

    def teach_start(self, on_done=None):
        self.calls.append("teach_start")
        self.teach_done = on_done

    def teach_stop(self):
        self.calls.append("teach_stop")
        return "taught-1"


class FakeVoice:
    """Keeps what was said; checks each phrase against the real phrase book, in every language,
    with the fields given (the robot's cues and instructions come from the robot's files)."""

    BOOKS = [PhraseBook.load(language) for language in LANGUAGES]

    def __init__(self):
        self.said: list[str] = []
        self.is_busy = False
        self.cancelled = 0

    def say_phrase(self, name, **fields):
        if name not in FakeRobot.PHRASES:
            for book in self.BOOKS:
                if name not in book and f"{name}_1" not in book:
                    raise InputError(None, f"no phrase named {name!r}")
                book.text(name if name in book else f"{name}_1", **fields)
        self.said.append(name)

    def say(self, text):
        assert text
        self.said.append(f"text:{text}")

    def busy(self):
        return self.is_busy

    def cancel(self):
        self.cancelled += 1


class FakeAssessor:
    """Returns the events the test queued for the next pushed frame."""

    def __init__(self):
        self.next: list = []
        self.pushed = 0
        self.resets = 0

    def push(self, t, positions, orientations, tracking):
        self.pushed += 1
        events, self.next = self.next, []
        return events

    def reset(self):
        self.resets += 1


@dataclass
class FakeLog:
    lines: list = field(default_factory=list)
    closed: bool = False
    fail: bool = False

    def append(self, record):
        if self.fail:
            raise OSError("disk full")
        self.lines.append(record)

    def close(self):
        self.closed = True


class FakeRecords:
    def __init__(self):
        self.logs: list[FakeLog] = []

    def open_session(self, patient, started):
        self.logs.append(FakeLog())
        return self.logs[-1]


class FakePublisher:
    def __init__(self, fail=False):
        self.published: list[tuple[str, dict]] = []
        self.sessions: list[tuple[str, str]] = []
        self.fail = fail

    def begin_session(self, session_id, patient=None):
        if self.fail:
            raise RuntimeError("network down")
        self.sessions.append((session_id, patient))

    def publish(self, kind, payload):
        if self.fail:
            raise RuntimeError("network down")
        self.published.append((kind, payload))


class Clock:
    def __init__(self):
        self.now = 1000.0

    def __call__(self):
        return self.now


SETTINGS = CoachSettings(programme=(ExercisePlan("CTK", 3), ExercisePlan("RTK", 1)),
                         absent_after_s=2.0, patient_absent_timeout=30.0,
                         no_repetition_timeout_s=60.0)


class Rig:
    def __init__(self, settings=SETTINGS, publisher=None):
        self.robot, self.voice, self.records = FakeRobot(), FakeVoice(), FakeRecords()
        self.assessors: list[FakeAssessor] = []
        self.clock = Clock()
        self.repetitions_done = 0
        self.publisher = publisher or FakePublisher()
        self.coach = Coach(self.robot, self.voice, self._assessor_for, self.records,
                           settings, publisher=self.publisher, clock=self.clock)

    def _assessor_for(self, exercise, positions_only=False):
        self.assessors.append(FakeAssessor())
        self.assessors[-1].positions_only = positions_only
        return self.assessors[-1]

    @property
    def assessor(self):
        return self.assessors[-1]

    @property
    def log(self):
        return self.records.logs[-1]

    def frame(self, events=(), tracked=True, derived=False):
        self.assessor.next = list(events)
        tracking = np.full(N_JOINTS, 2 if tracked else 0, dtype=np.uint8)
        self.coach.handle(Frame(self.clock.now, np.zeros((N_JOINTS, 3)),
                                np.tile([1.0, 0, 0, 0], (N_JOINTS, 1)), tracking, derived))

    def to_watching(self):
        self.coach.handle(Press("short"))
        self.coach.tick()
        assert self.coach.state is State.DEMONSTRATING
        self.robot.on_done()
        assert self.coach.state is State.WATCHING

    def repetition(self, score, error=None):
        index = self.repetitions_done
        self.repetitions_done += 1
        self.frame([RepetitionStarted(self.clock.now, index)])
        self.clock.now += 1.0
        self.frame([RepetitionEnded(self.clock.now, index, self.clock.now - 1, self.clock.now,
                                    score, {"left_arm": score, "right_arm": score,
                                            "spine": 100.0}, [], error)])

    def records_of(self, kind):
        return [r for r in self.log.lines if r["type"] == kind]


LEFT_LOW = {"label": "E1", "body_part": "left_arm", "confidence": 0.9,
            "advice": "Raise your left arm higher."}
RIGHT_LOW = {"label": "E1", "body_part": "right_arm", "confidence": 0.9,
             "advice": "Raise your right arm higher."}


# -- the feedback rule ----------------------------------------------------------------------

@pytest.mark.parametrize("score, streak, has_error, expected", [
    (95.0, 0, False, Feedback.PRAISE),
    (80.0, 0, False, Feedback.PRAISE),      # the threshold itself is praised
    (79.9, 0, False, Feedback.ENCOURAGE),
    (50.0, 1, True, Feedback.ADVICE),
    (90.0, 1, True, Feedback.ADVICE),       # an error recognised is said even on a good score
    (50.0, 2, True, Feedback.ADVICE),
    (50.0, 3, True, Feedback.REPLAY),       # the same error three times in a row
    (30.0, 0, False, Feedback.ENCOURAGE),   # the threshold itself does not replay
    (29.9, 0, False, Feedback.REPLAY),
    (10.0, 1, True, Feedback.REPLAY),
])
def test_choose_feedback(score, streak, has_error, expected):
    assert choose_feedback(score, streak, has_error, CoachSettings()) is expected


def test_thresholds_come_from_the_settings():
    strict = CoachSettings(praise_threshold=95, replay_threshold=60, same_error_replays=2)
    assert choose_feedback(90, 0, False, strict) is Feedback.ENCOURAGE
    assert choose_feedback(55, 0, False, strict) is Feedback.REPLAY
    assert choose_feedback(70, 2, True, strict) is Feedback.REPLAY


def test_body_in_view_needs_most_upper_body_joints():
    tracking = np.zeros(N_JOINTS, dtype=np.uint8)
    assert not body_in_view(tracking)
    tracking[:] = 1  # inferred joints still show the patient
    assert body_in_view(tracking)


# -- a whole session ------------------------------------------------------------------------

def test_short_press_introduces_then_demonstrates_when_the_voice_is_free():
    rig = Rig()
    rig.voice.is_busy = True
    rig.coach.handle(Press("short"))
    assert rig.coach.state is State.INTRODUCING
    assert rig.voice.said == ["session_start", "intro_ctk", "back_straight", "breathe_in"]
    assert rig.records_of("session_start")[0]["programme"][0] == {"exercise": "CTK",
                                                                  "repetitions": 3}
    rig.coach.tick()
    assert rig.coach.state is State.INTRODUCING and rig.robot.demonstrations == []
    rig.voice.is_busy = False
    rig.coach.tick()
    assert rig.coach.state is State.DEMONSTRATING and rig.robot.demonstrations == ["CTK"]


def test_cues_are_spoken_during_the_demonstration_only():
    rig = Rig()
    rig.coach.handle(Press("short"))
    rig.coach.tick()
    rig.robot.on_cue("raise_arms")
    assert rig.voice.said[-1] == "raise_arms"
    rig.robot.on_done()
    assert rig.voice.said[-1] == "your_turn" and rig.coach.state is State.WATCHING
    rig.coach.handle(Cue("late_cue"))
    assert "late_cue" not in rig.voice.said


def test_frames_are_assessed_only_while_watching():
    rig = Rig()
    rig.coach.handle(Press("short"))
    rig.coach.tick()
    rig.frame()
    assert rig.assessor.pushed == 0
    rig.robot.on_done()
    rig.frame()
    assert rig.assessor.pushed == 1


def test_whole_programme_praise_advice_summary_and_records():
    rig = Rig()
    rig.to_watching()
    rig.repetition(92.0)
    assert rig.voice.said[-1] == "praise"
    rig.coach.tick()  # the voice is silent: encouragement between the repetitions
    assert rig.voice.said[-2:] == ["praise", "encourage"]
    rig.repetition(55.0, LEFT_LOW)
    assert rig.voice.said.count("text:Raise your left arm higher.") == 1
    rig.repetition(85.0)
    assert "exercise_summary" in rig.voice.said
    assert rig.coach.state is State.INTRODUCING and rig.voice.said[-3:] == [
        "intro_rtk", "back_straight", "breathe_in"]
    rig.coach.tick()
    assert rig.robot.demonstrations == ["CTK", "RTK"]
    rig.robot.on_done()
    rig.repetition(40.0)
    assert rig.coach.state is State.IDLE
    assert rig.voice.said[-1] == "session_summary"
    assert rig.robot.calls[-1] == "rest" and rig.voice.cancelled == 0
    reps = rig.records_of("repetition")
    assert [(r["exercise"], r["repetition"], r["global_score"], r["feedback"]) for r in reps] \
        == [("CTK", 1, 92.0, "praise"), ("CTK", 2, 55.0, "advice"), ("CTK", 3, 85.0, "praise"),
            ("RTK", 1, 40.0, "encourage")]
    assert reps[1]["advice_given"] == "Raise your left arm higher."
    assert reps[0]["advice_given"] is None
    assert reps[1]["error"] == LEFT_LOW and reps[1]["body_parts"]["spine"] == 100.0
    end = rig.records_of("session_end")[0]
    assert end["reason"] == "completed" and end["repetitions"] == 4
    assert end["mean_score"] == pytest.approx((92 + 55 + 85 + 40) / 4)
    assert [e["exercise"] for e in end["exercises"]] == ["CTK", "RTK"]
    assert rig.log.closed
    kinds = [k for k, _ in rig.publisher.published]
    assert kinds == ["repetition"] * 4 + ["session"]
    assert len(rig.publisher.sessions) == 1 and rig.publisher.sessions[0][1] == "patient"


def test_another_movement_is_not_counted_nor_advised_and_the_robot_shows_it_again():
    rig = Rig()
    rig.to_watching()
    rig.frame([RepetitionStarted(rig.clock.now, 0)])
    rig.clock.now += 1.0
    rig.frame([RepetitionEnded(rig.clock.now, 0, rig.clock.now - 1, rig.clock.now, 30.0,
                               {"left_arm": 30.0, "right_arm": 30.0, "spine": 30.0}, [],
                               RIGHT_LOW, recognised=False)])
    assert rig.voice.said[-1] == "not_this_exercise"
    assert f"text:{RIGHT_LOW['advice']}" not in rig.voice.said
    assert rig.coach.state is State.DEMONSTRATING and rig.robot.demonstrations == ["CTK", "CTK"]
    assert rig.records_of("repetition") == []
    (other,) = rig.records_of("repetition_not_recognised")
    assert other["exercise"] == "CTK" and other["global_score"] == 30.0
    rig.robot.on_done()
    rig.repetition(92.0)  # the next one counts as the first
    assert [r["repetition"] for r in rig.records_of("repetition")] == [1]


def test_advice_is_said_once_at_the_end_of_the_repetition():
    rig = Rig()
    rig.to_watching()
    rig.repetition(60.0, RIGHT_LOW)
    assert rig.voice.said.count("text:Raise your right arm higher.") == 1
    assert rig.records_of("repetition")[0]["advice_given"] == RIGHT_LOW["advice"]


def test_a_replayed_repetition_gets_its_advice_then_the_demonstration():
    rig = Rig()
    rig.to_watching()
    rig.repetition(12.0, LEFT_LOW)
    (rep,) = rig.records_of("repetition")
    assert rep["feedback"] == "replay" and rep["advice_given"] == LEFT_LOW["advice"]
    assert rig.voice.said[-2:] == [f"text:{LEFT_LOW['advice']}", "replay_demo"]
    rig.robot.on_done()
    rig.repetition(12.0)  # no error: the replay alone
    assert rig.records_of("repetition")[1]["advice_given"] is None


def test_encouragement_after_praise_waits_for_silence_and_not_for_the_next_repetition():
    rig = Rig()
    rig.to_watching()
    rig.voice.is_busy = True
    rig.repetition(90.0)
    rig.coach.tick()
    assert rig.voice.said[-1] == "praise"
    rig.voice.is_busy = False
    rig.coach.tick()
    assert rig.voice.said[-1] == "encourage"
    rig.coach.tick()
    assert rig.voice.said.count("encourage") == 1
    rig.voice.is_busy = True
    rig.repetition(90.0)
    rig.frame([RepetitionStarted(rig.clock.now, 2)])  # the patient goes on at once
    rig.voice.is_busy = False
    rig.coach.tick()
    assert rig.voice.said.count("encourage") == 1


def test_a_middling_repetition_is_encouraged_at_once():
    rig = Rig()
    rig.to_watching()
    rig.voice.is_busy = True
    rig.repetition(60.0)
    assert rig.voice.said[-1] == "encourage"


def test_very_low_score_replays_the_demonstration():
    rig = Rig()
    rig.to_watching()
    resets = rig.assessor.resets
    rig.repetition(12.0)
    assert rig.voice.said[-1] == "replay_demo"
    assert rig.coach.state is State.DEMONSTRATING and rig.robot.demonstrations == ["CTK", "CTK"]
    assert rig.assessor.resets > resets
    rig.robot.on_done()
    assert rig.coach.state is State.WATCHING and rig.voice.said[-1] == "your_turn"
    assert rig.records_of("repetition")[0]["feedback"] == "replay"


def test_the_same_error_three_times_in_a_row_replays():
    settings = CoachSettings(programme=(ExercisePlan("CTK", 10),))
    rig = Rig(settings)
    rig.to_watching()
    rig.repetition(60.0, LEFT_LOW)
    rig.repetition(60.0, RIGHT_LOW)  # another error breaks the streak
    rig.repetition(60.0, RIGHT_LOW)
    assert rig.coach.state is State.WATCHING
    rig.repetition(60.0, RIGHT_LOW)
    assert rig.coach.state is State.DEMONSTRATING
    rig.robot.on_done()
    rig.repetition(60.0, RIGHT_LOW)  # the streak starts again after the replay
    assert rig.coach.state is State.WATCHING
    assert [r["feedback"] for r in rig.records_of("repetition")] == [
        "advice", "advice", "advice", "replay", "advice"]


# -- the patient leaves, the host goes away, timeouts ---------------------------------------

def test_patient_leaves_and_comes_back():
    rig = Rig()
    rig.to_watching()
    rig.clock.now += 1.0
    rig.frame(tracked=False)
    rig.clock.now += 1.5
    rig.coach.tick()  # 2.5 s since a body was seen
    assert rig.coach.state is State.PAUSED and rig.voice.said[-1] == "patient_left"
    assert rig.assessor.resets >= 2  # the repetition in progress is forgotten
    rig.frame(tracked=False)
    assert rig.coach.state is State.PAUSED
    rig.frame()
    assert rig.coach.state is State.WATCHING and rig.voice.said[-1] == "welcome_back"
    assert rig.assessor.pushed == 1  # frames without the patient are not assessed, this one is


def test_host_lost_pauses_until_it_is_back_and_the_patient_seen():
    rig = Rig()
    rig.to_watching()
    rig.coach.handle(HostLost())
    assert rig.coach.state is State.PAUSED and rig.voice.said[-1] == "host_lost"
    rig.frame()  # a stray frame while the host is reported gone does not resume
    assert rig.coach.state is State.PAUSED
    rig.coach.handle(HostBack())
    rig.frame()
    assert rig.coach.state is State.WATCHING and rig.voice.said[-1] == "welcome_back"


def test_host_lost_during_the_demonstration_pauses_at_your_turn():
    rig = Rig()
    rig.coach.handle(Press("short"))
    rig.coach.tick()
    rig.coach.handle(HostLost())
    assert rig.coach.state is State.DEMONSTRATING
    rig.robot.on_done()
    assert rig.coach.state is State.PAUSED


def test_absence_timeout_ends_the_session_cleanly():
    rig = Rig()
    rig.to_watching()
    rig.repetition(90.0)
    rig.clock.now += 3.0
    rig.coach.tick()
    assert rig.coach.state is State.PAUSED
    rig.clock.now += 29.0
    rig.coach.tick()
    assert rig.coach.state is State.PAUSED
    rig.clock.now += 2.0
    rig.coach.tick()
    assert rig.coach.state is State.IDLE
    assert rig.voice.said[-2:] == ["session_timeout", "session_summary"]
    end = rig.records_of("session_end")[0]
    assert end["reason"] == "timeout" and end["repetitions"] == 1 and rig.log.closed


def test_no_repetition_timeout_ends_the_session():
    rig = Rig()
    rig.to_watching()
    for _ in range(61):
        rig.clock.now += 1.0
        rig.frame()  # the patient is there but does nothing the assessor counts
        rig.coach.tick()
    assert rig.coach.state is State.IDLE
    assert rig.records_of("session_end")[0]["reason"] == "timeout"


# -- stopping -------------------------------------------------------------------------------

@pytest.mark.parametrize("stop", [Press("short"), Press("long"), Press("very_long"),
                                  Remote("stop"), SafetyStop("overheating")])
def test_any_stop_during_a_session_stops_the_motion_and_closes_the_records(stop):
    rig = Rig()
    rig.coach.handle(Press("short"))
    rig.coach.tick()
    assert rig.coach.state is State.DEMONSTRATING
    rig.coach.handle(stop)
    assert rig.coach.state is State.IDLE and rig.robot.calls[-1] == "stop"
    assert rig.records_of("session_end")[0]["reason"] == (
        "safety" if isinstance(stop, SafetyStop) else "stopped")
    assert rig.log.closed
    assert rig.voice.cancelled == 1  # the intro still queued is dropped, then it says why
    assert rig.voice.said[-2:] == [f"session_{rig.records_of('session_end')[0]['reason']}",
                                   "session_summary"]


def test_a_robot_and_a_voice_failing_at_the_end_still_leave_the_session_recorded():
    rig = Rig()
    rig.to_watching()
    rig.repetition(90.0)

    def broken(*args, **kwargs):
        raise RuntimeError("bus lost")

    rig.robot.stop = rig.voice.say_phrase = broken
    rig.coach.handle(Remote("stop"))
    assert rig.coach.state is State.IDLE
    assert rig.records_of("session_end")[0]["repetitions"] == 1 and rig.log.closed


def test_a_source_without_orientations_is_assessed_on_positions_only():
    rig = Rig()
    rig.to_watching()
    rig.frame()
    assert not rig.assessor.positions_only and rig.assessor.pushed == 1
    rig.frame(derived=True)  # a webcam took over from the Kinect
    assert rig.assessor.positions_only and rig.assessor.pushed == 1
    rig.frame(derived=True)
    assert len(rig.assessors) == 2 and rig.assessor.pushed == 2


def test_a_late_demo_done_of_a_stopped_demonstration_is_ignored():
    rig = Rig()
    rig.coach.handle(Press("short"))
    rig.coach.tick()
    stale_done = rig.robot.on_done
    rig.coach.handle(Press("short"))  # stop
    rig.coach.handle(Press("short"))  # a new session
    rig.coach.tick()
    stale_done()
    assert rig.coach.state is State.DEMONSTRATING
    rig.robot.on_done()
    assert rig.coach.state is State.WATCHING
    rig.coach.handle(DemoDone())  # a DemoDone outside a demonstration changes nothing
    assert rig.coach.state is State.WATCHING


def test_stop_while_watching_keeps_the_finished_repetitions():
    rig = Rig()
    rig.to_watching()
    rig.repetition(90.0)
    rig.frame([RepetitionStarted(rig.clock.now, 1)])
    rig.coach.handle(Remote("stop"))
    assert len(rig.records_of("repetition")) == 1
    assert rig.records_of("session_end")[0]["repetitions"] == 1


def test_remote_start_and_commands_out_of_place():
    rig = Rig()
    rig.coach.handle(Remote("stop"))
    assert rig.coach.state is State.IDLE and rig.records.logs == []
    rig.coach.handle(Remote("start"))
    assert rig.coach.state is State.INTRODUCING
    rig.coach.handle(Remote("start"))  # already running: ignored
    rig.coach.handle(Remote("teach"))
    assert rig.coach.state is State.INTRODUCING and len(rig.records.logs) == 1
    rig.coach.handle(Remote("stop"))
    rig.coach.handle(Remote("teach"))
    assert rig.coach.state is State.TEACHING
    rig.coach.handle(Remote("stop"))
    assert rig.coach.state is State.IDLE and rig.robot.calls[-1] == "teach_stop"


def test_shutdown_ends_the_session_and_idle_shutdown_does_nothing():
    rig = Rig()
    rig.coach.shutdown()
    assert rig.robot.calls == []
    rig.to_watching()
    rig.coach.shutdown()
    assert rig.coach.state is State.IDLE and rig.log.closed
    assert rig.records_of("session_end")[0]["reason"] == "shutdown"


# -- teach mode -----------------------------------------------------------------------------

def test_long_press_teaches_and_a_press_saves():
    rig = Rig()
    rig.coach.handle(Press("long"))
    assert rig.coach.state is State.TEACHING and rig.robot.calls == ["teach_start"]
    rig.coach.tick()
    assert rig.coach.state is State.TEACHING
    rig.coach.handle(Press("short"))
    assert rig.coach.state is State.IDLE and rig.robot.calls == ["teach_start", "teach_stop"]
    assert rig.voice.said == ["teach_start", "teach_saved"]
    assert rig.records.logs == []  # teaching is not a patient session


def test_teaching_that_recorded_nothing_says_so():
    rig = Rig()
    rig.robot.teach_stop = lambda: ""  # CoachRobot's answer when nothing moved
    rig.coach.handle(Press("long"))
    rig.coach.handle(Press("short"))
    assert rig.coach.state is State.IDLE
    assert rig.voice.said == ["teach_start", "teach_nothing"]


def test_very_long_press_while_teaching_saves_and_stops():
    rig = Rig()
    rig.coach.handle(Press("long"))
    rig.coach.handle(Press("very_long"))
    assert rig.coach.state is State.IDLE and rig.robot.calls == ["teach_start", "teach_stop",
                                                                 "stop"]


def test_very_long_press_when_idle_stops_the_robot():
    rig = Rig()
    rig.coach.handle(Press("very_long"))
    assert rig.coach.state is State.IDLE and rig.robot.calls == ["stop"]


# -- failures never stop the coaching -------------------------------------------------------

def test_a_failing_disk_or_network_does_not_stop_the_session():
    rig = Rig(publisher=FakePublisher(fail=True))
    rig.to_watching()
    rig.log.fail = True
    rig.repetition(90.0)
    assert rig.coach.state is State.WATCHING and "praise" in rig.voice.said


def test_runner_serialises_inputs_and_survives_a_failing_part():
    rig = Rig()
    runner = CoachRunner()
    runner.coach = rig.coach
    rig.coach.post = runner.post
    runner.post(Press("short"))
    runner.drain()
    assert rig.coach.state is State.DEMONSTRATING
    rig.robot.on_done()  # from the robot's thread: goes through the inbox
    assert rig.coach.state is State.DEMONSTRATING
    runner.drain()
    assert rig.coach.state is State.WATCHING

    def broken(*args):
        raise RuntimeError("assessor bug")
    rig.assessor.push = broken
    runner.post(Frame(0.0, np.zeros((N_JOINTS, 3)), np.zeros((N_JOINTS, 4)),
                      np.full(N_JOINTS, 2, np.uint8)))
    runner.drain()
    assert runner.errors == 1 and rig.coach.state is State.IDLE
    assert rig.records_of("session_end")[0]["reason"] == "error" and rig.robot.calls[-1] == "stop"


def test_runner_drops_the_oldest_frames_beyond_its_bound_and_keeps_other_inputs():
    rig = Rig()
    runner = CoachRunner()
    runner.coach = rig.coach
    rig.to_watching()
    handled = []
    rig.coach.handle = lambda item: handled.append(item)

    def frame(t):
        return Frame(t, np.zeros((N_JOINTS, 3)), np.zeros((N_JOINTS, 4)),
                     np.zeros(N_JOINTS, np.uint8))
    for n in range(MAX_QUEUED_FRAMES + 5):
        runner.post(frame(float(n)))
        if n == 9:
            runner.post(Press("short"))  # never dropped, still in its place
    assert runner.dropped_frames == 5
    runner.drain()
    times = [item.t for item in handled if isinstance(item, Frame)]
    assert times == [float(n) for n in range(5, MAX_QUEUED_FRAMES + 5)]  # the newest kept
    assert handled.index(Press("short")) == 5  # after frames 5-9, the first ones kept
    runner.post(frame(100.0))
    runner.drain()
    assert runner.dropped_frames == 5 and handled[-1].t == 100.0


def test_settings_from_the_configuration():
    from poppy_coach.config import parse_config
    config, errors = parse_config({"session": {
        "praise_threshold": 85.0, "replay_threshold": 25.0, "same_error_replays": 2,
        "patient_absent_timeout": 90.0, "patient": "P-017", "patient_absent_after": 4.0,
        "no_repetition_timeout": 120.0,
        "programme": [{"exercise": "ELK", "repetitions": 4}]}})
    assert errors == []
    expected = CoachSettings(programme=(ExercisePlan("ELK", 4),), patient="P-017",
                             praise_threshold=85.0, replay_threshold=25.0, same_error_replays=2,
                             patient_absent_timeout=90.0, absent_after_s=4.0,
                             no_repetition_timeout_s=120.0)
    assert CoachSettings.from_config(config.session) == expected
    overridden = CoachSettings.from_config(config.session, absent_after_s=1.0)
    assert overridden.absent_after_s == 1.0 and overridden.no_repetition_timeout_s == 120.0


def test_records_written_by_the_real_session_records_read_back(tmp_path):
    from poppy_coach.records import SessionRecords, read_session
    rig = Rig()
    rig.coach.records = SessionRecords(tmp_path)
    rig.coach.settings = CoachSettings(programme=(ExercisePlan("CTK", 2),), patient="P-01")
    rig.to_watching()
    rig.repetition(91.0)
    rig.repetition(45.0, LEFT_LOW)
    (path,) = SessionRecords(tmp_path).paths("P-01")
    session = read_session(path)
    assert session.complete and session.patient == "P-01"
    assert [r["global_score"] for r in session.repetitions] == [91.0, 45.0]
    assert session.repetitions[1]["error"]["body_part"] == "left_arm"
    assert rig.publisher.sessions == [(path.stem, "P-01")]


def test_a_taught_exercise_without_an_introduction_of_its_own():
    rig = Rig(CoachSettings(programme=(ExercisePlan("taught-20261213-101500", 1),)))
    rig.coach.handle(Press("short"))
    assert rig.voice.said[1] == "intro_taught" and rig.coach.state is State.INTRODUCING


def test_a_session_that_cannot_be_recorded_is_coached_all_the_same():
    rig = Rig()

    def full_disk(patient, started):
        raise OSError(28, "No space left on device")
    rig.records.open_session = full_disk
    rig.coach.handle(Press("short"))
    rig.coach.tick()
    rig.robot.on_done()
    rig.repetition(90.0)
    assert rig.coach.state is State.WATCHING and "praise" in rig.voice.said


def test_status_line_at_each_change_of_state():
    rig = Rig()
    lines = []
    rig.coach.on_state = lines.append
    assert rig.coach.status() == "idle"
    rig.to_watching()
    rig.repetition(90.0)
    assert lines == ["introducing: CTK, 0 of 3 repetitions done",
                     "demonstrating: CTK, 0 of 3 repetitions done",
                     "watching: CTK, 0 of 3 repetitions done"]
    assert rig.coach.status() == "watching: CTK, 1 of 3 repetitions done"
    rig.coach.on_state = lambda line: 1 / 0  # a failing listener changes nothing
    rig.coach.handle(Press("short"))
    assert rig.coach.state is State.IDLE
