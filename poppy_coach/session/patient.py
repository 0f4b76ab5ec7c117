"""A simulated patient for the demo and the tests: real KERAAL recordings, played on cue.

A skeleton source (for ``link.host.Host``) that sits still in front of the sensor (the
first frame of its next repetition, repeated) until the coach says it is the patient's
turn, then performs one recorded repetition, rests a moment, and performs the next while
the coach keeps watching. Capture times advance at the recordings' own rate (20 Hz for
KERAAL) whatever ``speed`` is; ``speed`` only shortens the wall-clock wait between frames.
"""

from __future__ import annotations

import threading
from typing import Callable, Iterator, Sequence

from poppy_coach.link.sources.base import Capture
from poppy_coach.skeleton.frame import Frame
from poppy_coach.skeleton.recording import Recording

PATIENT_BODY_ID = 7


class SimulatedPatient:
    live = True  # the source paces itself (it must react to the coach between frames)

    def __init__(self, repetitions: Sequence[Recording], turn: Callable[[], bool], *,
                 speed: float = 1.0, rest_seconds: float = 1.5, frame_rate: float = 20.0):
        if not repetitions:
            raise ValueError("the simulated patient needs at least one recording")
        self.repetitions = list(repetitions)
        self.turn = turn  # True while the coach watches the patient
        self.speed = float(speed)
        self.rest_seconds = rest_seconds
        self.frame_rate = frame_rate
        self.name = f"simulated patient ({len(self.repetitions)} recordings)"
        self.performed: list[str] = []  # sources of the repetitions done, in order
        self._stop = threading.Event()

    def captures(self) -> Iterator[Capture]:
        dt = 1.0 / self.frame_rate
        for i, (rec, k) in enumerate(self._poses()):
            t = i * dt
            yield Capture(t, (Frame(t, rec.positions[k], rec.orientations[k], rec.tracking[k],
                                    body_id=PATIENT_BODY_ID),))
            if self._stop.wait(dt / self.speed):
                return

    def _poses(self) -> Iterator[tuple[Recording, int]]:
        """The patient's pose at each frame (a recording's frame index): still until their
        turn, a repetition, a rest."""
        n = 0
        while True:
            rec = self.repetitions[n % len(self.repetitions)]
            while not self.turn():  # waiting, in view, still
                yield rec, 0
            self.performed.append(rec.source)
            for i in range(rec.n_frames):
                yield rec, i
            for _ in range(round(self.rest_seconds * self.frame_rate)):  # rest after it
                yield rec, rec.n_frames - 1
            n += 1

    def close(self) -> None:
        self._stop.set()

