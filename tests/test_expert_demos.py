"""The therapist's workflow in the coach: teach -> demonstrations -> learned -> programme.

The coach, the workshop, the library and the programme are the real ones (files in a
temporary data directory); the robot and the voice are fakes, the frames are real KERAAL
recordings (tests/data). The learning is the real one where it matters (the unlike demo);
elsewhere a quick stand-in, so that the flow is tested in a second.
"""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

from poppy_coach.analysis.model import ExerciseModel
from poppy_coach.paths import PROJECT_DIR
from poppy_coach.recordings import read_recording
from poppy_coach.robot import Exercise, save_exercise
from poppy_coach.robot.exercise import Step
from poppy_coach.session import teaching
from poppy_coach.session.coach import (Coach, CoachSettings, ExercisePlan, HostBack,
                                       HostLost, Press, Remote, State, TeachDone)
from poppy_coach.session.expert_demos import Phase
from poppy_coach.session.library import ExerciseLibrary
from poppy_coach.session.models import model_path
from poppy_coach.session.programme import Programme
from poppy_coach.session.teaching import Learned, Workshop
from poppy_coach.skeleton.frame import Frame
from test_coach import Clock, FakeRecords, FakeVoice
from test_coach import FakeRobot as CoachFakeRobot

DATA = PROJECT_DIR / "tests" / "data" / "keraal"
CORRECT = [read_recording(DATA / f"G3-CTK-C-{i}.txt.gz") for i in range(3)]
WRONG_ARM = read_recording(DATA / "G3-CTK-E1B2-0.txt.gz")  # the right arm not raised
EXERCISE_SECONDS = 5.0  # the taught move: windows of 1.5 * 5 + 3 = 10.5 s


class FakeRobot(CoachFakeRobot):
    """Teaching saves EX<n> in the library, as CoachRobot does; demonstrations end when
    the test says so."""

    def __init__(self, library):
        super().__init__()
        self.library = library

    def demonstrate(self, exercise, on_cue, on_done):
        self.calls.append(f"demonstrate {exercise}")
        self.on_done = on_done

    def instructions(self, exercise):
        return []

    def duration(self, exercise):
        return EXERCISE_SECONDS

    def teach_stop(self):
        name, number = self.library.new_exercise()
        save_exercise(Exercise(name, (Step(pause=EXERCISE_SECONDS),), f"exercise {number}"),
                      self.library.taught_motions)
        return name


class Rig:
    def __init__(self, tmp_path, demos=3, quick=False):
        """``quick``: the learning is quick_learn's stand-in, not the real fit."""
        self.library = ExerciseLibrary(tmp_path)
        self.programme = Programme(tmp_path, (ExercisePlan("CTK", 3),))
        self.workshop = Workshop(self.library, self.programme, demos=demos)
        if quick:
            self.workshop.learn = quick_learn(self.workshop)
        self.robot, self.voice, self.clock = FakeRobot(self.library), FakeVoice(), Clock()
        self.inbox: list = []  # what the robot and the learning thread post
        self.coach = Coach(self.robot, self.voice, lambda *a, **k: None, FakeRecords(),
                           CoachSettings(patient_absent_timeout=30.0), clock=self.clock,
                           post=self.inbox.append, workshop=self.workshop)
        self.t = 0.0  # capture time of the frames

    def drain(self, wait: float = 0.0):
        """Hand the coach what was posted (waiting up to ``wait`` s for something)."""
        deadline = time.monotonic() + wait
        while not self.inbox and time.monotonic() < deadline:
            time.sleep(0.01)
        while self.inbox:
            self.coach.handle(self.inbox.pop(0))
        self.coach.tick()

    def teach(self):
        self.coach.handle(Press("long"))
        assert self.coach.state is State.TEACHING
        self.coach.handle(TeachDone())  # the Teacher ended on stillness
        assert self.coach.state is State.EXPERT_DEMOS
        self.robot.on_done()  # the robot's demonstration ends
        self.drain()  # "go" said; the voice is idle: the window opens
        return self.coach.expert

    def perform(self, recording, frames=None):
        """The therapist performs ``recording`` (its first ``frames``) in front of the camera."""
        n = len(recording.timestamps) if frames is None else frames
        for i in range(n):
            self.coach.handle(Frame(self.t, recording.positions[i], recording.orientations[i],
                                    recording.tracking[i]))
            self.t += 0.05
            if self.coach.expert is None or self.coach.expert.phase is not Phase.RECORDING:
                return

    def rest(self, seconds):
        """Sits still (the last posture) until the window closes."""
        while self.coach.expert is not None and self.coach.expert.phase is Phase.RECORDING \
                and seconds > 0:
            last = CORRECT[0]
            self.coach.handle(Frame(self.t, last.positions[-1], last.orientations[-1],
                                    last.tracking[-1]))
            self.t += 0.05
            seconds -= 0.05
        self.drain()

    def demonstrate(self, recording):
        self.perform(recording)
        self.rest(12.0)


def quick_learn(workshop):
    """A stand-in for the fit (seconds each): the same checks and files, no model fit."""
    def learn(exercise, demos):
        result = Learned(exercise, len(demos), used=list(range(1, len(demos) + 1)),
                         scores=[90.0] * len(demos))
        if len(demos) < 3:
            result.error = "too few"
            return result
        path = workshop.library.taught_model_path(exercise)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(b"model")
        workshop.programme.add(exercise, workshop.repetitions)
        result.model = path
        return result
    return learn


def said_after(voice, phrase):
    return voice.said[voice.said.index(phrase) + 1:]


def test_teach_demonstrate_record_learn_and_the_exercise_is_in_the_programme(tmp_path):
    rig = Rig(tmp_path, demos=3, quick=True)  # the real learning: below, and the demo's test
    expert = rig.teach()
    assert rig.robot.calls == ["teach_start", "demonstrate EX4"]
    assert expert.phase is Phase.RECORDING and expert.window_number == 1
    for k, rec in enumerate(CORRECT, 1):
        rig.demonstrate(rec)
        if k < 3:
            assert rig.coach.expert.window_number == k + 1  # the next "go"
    assert rig.voice.said[:5] == ["teach_start", "teach_saved_exercise", "demo_go",
                                  "demo_recorded", "demo_go"]
    assert "learning" in rig.voice.said and rig.coach.state is State.EXPERT_DEMOS
    rig.drain(wait=5.0)  # the learning, in its thread
    assert rig.coach.state is State.IDLE and rig.voice.said[-1] == "learned"
    # Everything is in the data directory: move, exercise, demos, model, programme.
    demos = sorted(p.name for p in rig.library.demos_dir("EX4").iterdir())
    assert demos == ["demo-1.jsonl", "demo-2.jsonl", "demo-3.jsonl"]
    saved = rig.workshop.saved_demos("EX4")
    # Each demo is the therapist's execution, its still end trimmed: about the recording.
    for rec, demo in zip(CORRECT, saved):
        assert abs(demo.timestamps[-1] - rec.timestamps[-1]) < 1.5
        np.testing.assert_allclose(demo.positions[:100], rec.positions[:100], atol=1e-6)
    assert rig.library.model_path("EX4").exists()
    assert [p.exercise for p in rig.programme.entries()] == ["CTK", "EX4"]


def test_a_press_discards_the_last_demonstration_and_it_is_recorded_again(tmp_path):
    rig = Rig(tmp_path, demos=3, quick=True)
    rig.teach()
    rig.demonstrate(CORRECT[0])
    rig.demonstrate(CORRECT[1])
    rig.coach.handle(Remote("start"))  # nothing to start: ignored
    rig.coach.handle(Remote("discard"))  # demonstration 2 was not good (or a short press)
    assert said_after(rig.voice, "demo_discarded") == ["demo_go"]
    assert len(rig.coach.expert.demos) == 1
    rig.drain()
    rig.demonstrate(CORRECT[2])
    rig.demonstrate(CORRECT[1])
    rig.drain(wait=5.0)
    assert rig.voice.said[-1] == "learned"
    names = sorted(p.name for p in rig.library.demos_dir("EX4").iterdir())
    assert names == ["demo-1.jsonl", "demo-3.jsonl", "demo-4.jsonl", "discarded-2.jsonl"]
    assert len(rig.workshop.saved_demos("EX4")) == 3


def test_too_few_demonstrations_keep_the_exercise_without_a_model(tmp_path):
    rig = Rig(tmp_path, demos=4, quick=True)
    rig.teach()
    rig.demonstrate(CORRECT[0])
    rig.demonstrate(CORRECT[1])
    rig.coach.handle(Press("long"))  # the therapist ends it after two
    assert rig.voice.said[-1] == "demos_too_few" and rig.coach.state is State.IDLE
    assert rig.library.exists("EX4") and not rig.library.model_path("EX4").exists()
    assert len(rig.workshop.saved_demos("EX4")) == 2  # kept
    assert [p.exercise for p in rig.programme.entries()] == ["CTK"]


def test_the_camera_lost_mid_demonstration_drops_it_and_records_it_again(tmp_path):
    rig = Rig(tmp_path, demos=3, quick=True)
    rig.teach()
    rig.demonstrate(CORRECT[0])
    rig.perform(CORRECT[1], frames=80)  # half way...
    rig.coach.handle(HostLost())
    assert rig.voice.said[-1] == "demo_host_lost"
    assert rig.coach.expert.phase is Phase.WAITING_HOST and len(rig.coach.expert.demos) == 1
    rig.coach.handle(HostBack())
    assert rig.voice.said[-2:] == ["demo_host_back", "demo_go"]
    rig.drain()
    rig.demonstrate(CORRECT[1])
    rig.demonstrate(CORRECT[2])
    rig.drain(wait=5.0)
    assert rig.voice.said[-1] == "learned"
    assert len(rig.workshop.saved_demos("EX4")[1].timestamps) > 150  # the whole one


def test_the_camera_gone_for_good_ends_the_demonstrations_keeping_them(tmp_path):
    rig = Rig(tmp_path, demos=3)
    rig.teach()
    rig.demonstrate(CORRECT[0])
    rig.coach.handle(HostLost())
    rig.clock.now += 31.0  # patient_absent_timeout
    rig.drain()
    assert rig.voice.said[-1] == "demos_too_few" and rig.coach.state is State.IDLE
    assert len(rig.workshop.saved_demos("EX4")) == 1


def test_a_full_disk_is_said_and_what_was_saved_survives(tmp_path, monkeypatch):
    rig = Rig(tmp_path, demos=3)
    rig.teach()
    rig.demonstrate(CORRECT[0])
    first = rig.workshop.demo_path("EX4", 1).read_bytes()

    def full(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", full)
    rig.demonstrate(CORRECT[1])
    monkeypatch.undo()
    assert "demo_not_saved" in rig.voice.said and rig.voice.said[-1] == "demos_too_few"
    assert rig.coach.state is State.IDLE
    assert rig.workshop.demo_path("EX4", 1).read_bytes() == first
    assert not rig.workshop.demo_path("EX4", 2).exists()
    assert not [p for p in rig.library.demos_dir("EX4").iterdir() if p.suffix == ".tmp"]


def test_remote_stop_ends_the_demonstrations_like_a_long_press(tmp_path):
    rig = Rig(tmp_path, demos=3)
    rig.teach()
    rig.coach.handle(Remote("stop"))
    assert rig.voice.said[-1] == "demos_too_few" and rig.coach.state is State.IDLE


def test_a_taught_move_that_cannot_be_saved_is_said(tmp_path):
    rig = Rig(tmp_path)
    rig.robot.teach_stop = lambda: ""
    rig.robot.teach_problem = "not_saved"  # CoachRobot's answer when the disk is full
    rig.coach.handle(Press("long"))
    rig.coach.handle(Press("short"))
    assert rig.coach.state is State.IDLE and rig.voice.said[-1] == "teach_not_saved"


def test_without_a_workshop_a_taught_move_is_only_a_move(tmp_path):
    rig = Rig(tmp_path)
    rig.coach.workshop = None
    rig.coach.handle(Press("long"))
    rig.coach.handle(TeachDone())
    assert rig.coach.state is State.IDLE and rig.voice.said[-1] == "teach_saved"


# -- the learning itself, on real recordings ------------------------------------------------

@pytest.mark.slow  # real fits
def test_a_demonstration_unlike_the_others_is_named_and_left_out(tmp_path):
    library = ExerciseLibrary(tmp_path)
    programme = Programme(tmp_path, (ExercisePlan("CTK", 3),))
    workshop = Workshop(library, programme, demos=4)
    assert "not an exercise taught" in workshop.learn("CTK", CORRECT).error  # shipped
    save_exercise(Exercise("EX4", (Step(pause=1.0),)), library.taught_motions)
    result = workshop.learn("EX4", [CORRECT[0], WRONG_ARM, CORRECT[1], CORRECT[2]])
    assert result.ok, result.error
    assert result.unlike == [2] and result.used == [1, 3, 4]
    # Scored by the others, its right arm (the one not raised) is below the praise level,
    # every part of the correct ones above it.
    assert result.weakest[1][0] == "right_arm" and result.weakest[1][1] < 80
    assert min(result.weakest[k][1] for k in (0, 2, 3)) >= 80
    model = ExerciseModel.load(result.model, "EX4")
    assert model.classifier is None  # learned from correct demonstrations only
    assert model.meta["correct"] == [r.source for r in (CORRECT[0], CORRECT[1], CORRECT[2])]
    assert [p.exercise for p in programme.entries()] == ["CTK", "EX4"]
    assert not model_path("EX4").exists()  # the shipped models are never written


@pytest.mark.slow  # real fits
def test_with_too_few_alike_the_robot_asks_for_another_one(tmp_path):
    rig = Rig(tmp_path, demos=3)
    rig.teach()
    for rec in (CORRECT[0], WRONG_ARM, CORRECT[1]):
        rig.demonstrate(rec)
    rig.drain(wait=120.0)
    assert rig.voice.said[-2:] == ["demo_unlike_again", "demo_go"]
    assert rig.coach.state is State.EXPERT_DEMOS and len(rig.coach.expert.demos) == 2
    assert (rig.library.demos_dir("EX4") / "discarded-2.jsonl").exists()
    assert not rig.library.model_path("EX4").exists()


@pytest.mark.slow  # real fits
def test_a_power_cut_while_saving_the_model_keeps_the_previous_one(tmp_path, monkeypatch):
    library = ExerciseLibrary(tmp_path)
    programme = Programme(tmp_path, (ExercisePlan("CTK", 3),))
    workshop = Workshop(library, programme, demos=3)
    save_exercise(Exercise("EX4", (Step(pause=1.0),)), library.taught_motions)
    ExerciseModel.fit("EX4", CORRECT[:2]).save(library.model_path("EX4"))  # the previous
    before = library.model_path("EX4").read_bytes()
    # The leave-one-out check is tested above: here only the save matters.
    monkeypatch.setattr(teaching, "leave_one_out", lambda exercise, demos: [
        {"global": 90.0, "left_arm": 90.0, "right_arm": 90.0, "spine": 90.0}] * len(demos))
    real_replace = os.replace

    def cut(src, dst):  # the model's write is interrupted; nothing after it happens
        if str(dst).endswith("EX4.npz") and "previous" not in str(dst):
            raise OSError(5, "Input/output error")
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", cut)
    result = workshop.learn("EX4", CORRECT)
    assert not result.ok and "Input/output error" in result.error
    assert library.model_path("EX4").read_bytes() == before
    ExerciseModel.load(library.model_path("EX4"), "EX4")
    assert programme.entries() == (ExercisePlan("CTK", 3),)  # not added without its model


# -- coaching a taught exercise: advice from the body-part scores -----------------------------

def test_a_taught_exercise_is_advised_on_its_lowest_body_part_below_the_pass_level():
    """(pass level 60 here, below the praise level: the lower of the two applies)"""
    from types import SimpleNamespace

    from poppy_coach.analysis.live import RepetitionEnded, RepetitionStarted
    from test_coach import SETTINGS
    from test_coach import Rig as SessionRig

    rig = SessionRig(settings=SETTINGS)
    taught = SimpleNamespace(classifier=None, calibration=SimpleNamespace(pass_score=60.0),
                             position_calibration=SimpleNamespace(pass_score=50.0))
    rig.coach.assessor_for = _with_model(rig, taught)
    rig.to_watching()

    def repetition(score, parts):
        rig.frame([RepetitionStarted(rig.clock.now, 0)])
        rig.clock.now += 1.0
        rig.frame([RepetitionEnded(rig.clock.now, 0, rig.clock.now - 1, rig.clock.now, score,
                                   parts, [], None)])

    repetition(55.0, {"left_arm": 55.0, "right_arm": 90.0, "spine": 80.0})
    assert "follow_left_arm" in rig.voice.said
    repetition(65.0, {"left_arm": 90.0, "right_arm": 85.0, "spine": 65.0})  # expert-like
    assert "follow_spine" not in rig.voice.said
    (first, second) = rig.records_of("repetition")[:2]
    assert first["error"]["body_part"] == "left_arm" and first["feedback"] == "advice"
    assert first["advice_given"] and second["error"] is None


def _with_model(rig, model):
    """The rig's fake assessors, carrying the model of a taught exercise."""
    def assessor_for(exercise, positions_only=False):
        assessor = rig._assessor_for(exercise, positions_only)
        assessor.model = model
        return assessor
    return assessor_for
