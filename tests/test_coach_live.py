"""The real Coach with the real LiveAssessor, fed real KERAAL frames (tests/data): the
contract between the two (events, errors, resets) as it is, not as a fake says it is."""

from __future__ import annotations

import numpy as np
import pytest

from poppy_coach.analysis.live import LiveAssessor
from poppy_coach.analysis.model import ExerciseModel
from poppy_coach.errors import ModelError
from poppy_coach.paths import MODELS_DIR
from poppy_coach.recordings import read_recording
from poppy_coach.session.coach import (Coach, CoachSettings, ExercisePlan, Press, State,
                                       choose_feedback)
from poppy_coach.skeleton.frame import Frame
from test_coach import Clock, FakeRecords, FakeRobot, FakeVoice

from pathlib import Path

KERAAL = Path(__file__).parent / "data" / "keraal"
DT = 1 / 20  # KERAAL's frame period


@pytest.fixture(scope="module")
def model():
    """The shipped CTK model, or one learned from the small copies if it cannot be read."""
    try:
        return ExerciseModel.load(MODELS_DIR / "CTK.npz", "CTK")
    except ModelError:  # from another version of the model code
        correct = [read_recording(KERAAL / f"G3-CTK-C-{i}.txt.gz") for i in range(3)]
        errors = [(read_recording(KERAAL / f"G3-CTK-E1B{b}-{i}.txt.gz"), "E1", part)
                  for b, part in ((1, "left_arm"), (2, "right_arm")) for i in (0, 1)]
        return ExerciseModel.fit("CTK", correct, errors)


class Patient:
    """Streams recordings into the coach at 20 Hz whatever the coach does, as a Kinect does
    during the robot's demonstration: the patient waits still in the first pose, performs
    the recording as soon as it is their turn (as ``SimulatedPatient`` does), then rests."""

    def __init__(self, coach: Coach, clock: Clock):
        self.coach, self.clock = coach, clock
        self.t = 0.0
        self.watched_from: list[float] = []  # stream time of the first frame of each watch

    def perform(self, recording, rest_s: float = 2.0) -> None:
        self.wait(recording, 0.0)
        frames = np.concatenate([np.arange(recording.n_frames),
                                 np.full(int(rest_s / DT), recording.n_frames - 1)])
        self._stream(recording, frames)

    def wait(self, recording, seconds: float) -> None:
        """Still in the recording's first pose for ``seconds`` (at least one frame)."""
        self._stream(recording, np.zeros(max(1, int(seconds / DT)), int))

    def _stream(self, recording, frames) -> None:
        for i in frames:
            if self.coach.state is State.WATCHING and (
                    not self.watched_from or self.watched_from[-1] is None):
                self.watched_from[-1:] = [self.t]
            self.coach.handle(Frame(self.t, recording.positions[i], recording.orientations[i],
                                    recording.tracking[i]))
            self.t += DT
            self.clock.now += DT

    def demonstration_ends(self, robot: FakeRobot) -> None:
        self.watched_from.append(None)
        robot.on_done()


def test_a_session_with_a_replayed_demonstration_on_real_frames(model):
    robot, voice, records, clock = FakeRobot(), FakeVoice(), FakeRecords(), Clock()
    coach = Coach(robot, voice,
                  lambda exercise, positions_only=False: LiveAssessor(
                      model, positions_only=positions_only),
                  # A recognised error replays the demonstration at once, whatever its score.
                  records, CoachSettings(programme=(ExercisePlan("CTK", 2),),
                                         same_error_replays=1), clock=clock)
    patient = Patient(coach, clock)
    coach.handle(Press("short"))
    coach.tick()
    assert coach.state is State.DEMONSTRATING
    low = read_recording(KERAAL / "G3-CTK-E1B1-0.txt.gz")  # the left arm too low
    patient.wait(low, 2.0)
    patient.demonstration_ends(robot)
    patient.perform(low)
    (first,) = [r for r in records.logs[-1].lines if r["type"] == "repetition"]
    assert first["error"]["label"] == "E1" and first["error"]["body_part"] == "left_arm"
    assert first["feedback"] == "replay"
    # The error's advice is said once, at the repetition's end, before the replay.
    advice = first["error"]["advice"]
    assert voice.said.count(f"text:{advice}") == 1 and first["advice_given"] == advice
    assert voice.said[-2:] == [f"text:{advice}", "replay_demo"]
    assert coach.state is State.DEMONSTRATING
    # While the robot demonstrates again, the patient moves on: none of it is assessed.
    patient.perform(read_recording(KERAAL / "G3-CTK-C-0.txt.gz"))
    good = read_recording(KERAAL / "G3-CTK-C-1.txt.gz")
    patient.wait(good, 10.0)
    patient.demonstration_ends(robot)
    patient.perform(good)
    reps = [r for r in records.logs[-1].lines if r["type"] == "repetition"]
    assert len(reps) == 2 and coach.state is State.IDLE
    second = reps[1]
    # The correct execution: no error, and the feedback the
    # coach's rule gives for its score (praise or encouragement, no advice, no replay).
    assert second["error"] is None and second["advice_given"] is None
    assert second["feedback"] == choose_feedback(second["global_score"], 0, False,
                                                 coach.settings).value
    # No repetition spans a demonstration: each lies within its own watching period, and
    # lasts about as long as the recording performed in it (9.8 s for C-1).
    for rep, since in zip(reps, patient.watched_from):
        assert rep["start"] >= since, (rep, patient.watched_from)
    assert second["end"] - second["start"] < 12.0, second


def test_advice_is_said_at_the_end_of_a_repetition_that_is_not_replayed(model):
    robot, voice, records, clock = FakeRobot(), FakeVoice(), FakeRecords(), Clock()
    # A replay threshold of 5 %: the low-arm repetition gets advice, not a replay.
    coach = Coach(robot, voice, lambda exercise, positions_only=False: LiveAssessor(model),
                  records, CoachSettings(programme=(ExercisePlan("CTK", 2),),
                                         replay_threshold=5.0), clock=clock)
    patient = Patient(coach, clock)
    coach.handle(Press("short"))
    coach.tick()
    low = read_recording(KERAAL / "G3-CTK-E1B2-0.txt.gz")  # the right arm too low
    patient.wait(low, 2.0)
    patient.demonstration_ends(robot)
    patient.perform(low)
    (rep,) = [r for r in records.logs[-1].lines if r["type"] == "repetition"]
    assert rep["feedback"] == "advice" and rep["error"]["body_part"] == "right_arm"
    assert rep["advice_given"] == rep["error"]["advice"]
    assert voice.said.count(f"text:{rep['advice_given']}") == 1
