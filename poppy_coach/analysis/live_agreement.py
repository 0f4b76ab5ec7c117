"""The live assessor checked against the offline one: a recording streamed frame by frame
through a ``LiveAssessor`` (``stream_recording``) and assessed by ``assess``, with the same
model (``compare_with_offline``); used by ``poppy-coach live-agreement`` and the tests."""

from __future__ import annotations

from dataclasses import dataclass

from poppy_coach.analysis.assessment import Assessment, assess
from poppy_coach.analysis.classifier import UNKNOWN
from poppy_coach.analysis.live import LiveAssessor, LiveEvent, RepetitionEnded
from poppy_coach.analysis.model import ExerciseModel
from poppy_coach.skeleton.recording import Recording


@dataclass(frozen=True)
class Agreement:
    """One recording assessed offline (``assess``) and streamed through a LiveAssessor."""

    offline: Assessment
    events: list[LiveEvent]

    @property
    def repetitions(self) -> list[RepetitionEnded]:
        return [e for e in self.events if isinstance(e, RepetitionEnded)]

    @property
    def offline_error(self) -> tuple[str, str] | None:
        error = self.offline.error
        return None if error is None or error.label == UNKNOWN else (error.label,
                                                                     error.body_part)

    @property
    def live_error(self) -> tuple[str, str] | None:
        """The error of the (first) repetition found; None without one."""
        reps = self.repetitions
        error = reps[0].error if reps else None
        return None if error is None else (error["label"], error["body_part"])


def stream_recording(assessor: LiveAssessor, recording: Recording) -> list[LiveEvent]:
    """Every frame of ``recording`` pushed through ``assessor``, then ``finish``: the events."""
    events: list[LiveEvent] = []
    for i in range(recording.n_frames):
        events += assessor.push(float(recording.timestamps[i]), recording.positions[i],
                                recording.orientations[i], recording.tracking[i])
    return events + assessor.finish()


def compare_with_offline(model: ExerciseModel, recording: Recording,
                         positions_only: bool = False) -> Agreement:
    """Assess ``recording`` offline and live (frame by frame, then ``finish``), same model."""
    return Agreement(assess(model, recording),
                     stream_recording(LiveAssessor(model, positions_only=positions_only),
                                      recording))
