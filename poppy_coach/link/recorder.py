"""``record``: the incoming skeleton stream saved in the project's recording format.

How the therapist records expert demonstrations for ``learn``: each frame is appended and
fsynced as it arrives (``RecordingWriter``), so a power cut keeps all but the last frame.
Times are the frames' capture times, from 0 at the first frame recorded.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from poppy_coach.config import LinkConfig
from poppy_coach.errors import InputError
from poppy_coach.link.receiver import Receiver, ReceiverSettings, ReceiverStats
from poppy_coach.link.wire import WireFrame
from poppy_coach.recordings.native import RecordingWriter
from poppy_coach.skeleton.frame import Frame

log = logging.getLogger(__name__)


@dataclass
class RecordResult:
    path: Path
    frames: int
    stats: ReceiverStats


# A recording wants every frame, not the freshest one: a ring of about 8 s at 30 fps rides
# out a busy moment of the recording machine.
RECORD_SETTINGS = ReceiverSettings(ring_size=256)
DRAIN = 0.2  # s for the frames already in the ring when the host left


def record(link: LinkConfig, out: str | Path, *, duration: float | None = None,
           until_host_leaves: bool = True, stop: threading.Event | None = None,
           settings: ReceiverSettings = RECORD_SETTINGS) -> RecordResult:
    """Record the stream of ``link`` into the new file ``out``.

    Stops after ``duration`` seconds from the first frame, when ``stop`` is set, or (with
    ``until_host_leaves``) when the host goes away after having sent frames.
    """
    out = Path(out)
    if out.exists():
        raise InputError(out, "already exists, not overwritten")
    stop = stop or threading.Event()
    state = {"first": None, "accepting": True, "frames": 0}

    def on_frame(frame: Frame, _: WireFrame) -> None:
        if not state["accepting"]:
            return
        now = time.monotonic()
        state["first"] = state["first"] or now
        if duration is not None and now - state["first"] >= duration:
            state["accepting"] = False
            stop.set()
            return
        state["frames"] += 1
        writer.pending.put(frame)

    def on_host_lost() -> None:
        if until_host_leaves and state["frames"]:
            stop.set()

    receiver = Receiver(link, on_frame, on_host_lost=on_host_lost, settings=settings)
    # fsync takes milliseconds (tens on an SD card): a writer thread does it, so that the
    # receiver's ring never overflows while recording.
    writer = _Writer(out, receiver.key, on_failure=stop.set)
    writer.start()
    try:
        with receiver:
            log.info("record: waiting for frames on %s", receiver.key)
            stop.wait()
            if state["frames"]:
                time.sleep(DRAIN)
    finally:  # Ctrl-C included: what was recorded stays a valid file
        writer.pending.put(None)
        writer.join()
    if writer.error is not None:
        raise InputError(out, f"recording stopped after {writer.frames} frames: "
                              f"{writer.error}") from writer.error
    log.info("record: %d frames written to %s", writer.frames, out)
    return RecordResult(out, writer.frames, receiver.stats)


class _Writer(threading.Thread):
    """Appends queued frames to the recording; None ends it. A write that fails (disk
    full, file removed) ends the recording: ``error`` holds why, ``on_failure()`` is called."""

    def __init__(self, out: Path, source: str, on_failure: Callable[[], object]):
        super().__init__(name="link-record")
        self.out, self.source = out, source
        self.pending: queue.Queue[Frame | None] = queue.Queue()
        self.frames = 0
        self.error: OSError | None = None
        self._on_failure = on_failure

    def run(self) -> None:
        try:
            self._write()
        except OSError as e:
            self.error = e
            log.error("record: writing %s failed: %s", self.out, e)
            self._on_failure()

    def _write(self) -> None:
        writer = None
        t0 = last = None
        try:
            while (frame := self.pending.get()) is not None:
                if writer is None:
                    writer = RecordingWriter(self.out, source=self.source,
                                             meta={"body_id": frame.body_id},
                                             orientations_derived=frame.orientations_derived)
                    t0 = frame.t
                t = frame.t - t0
                if last is not None and t <= last:
                    log.warning("record: frame at %.3f s does not advance in time, skipped",
                                t)
                    continue
                writer.add(t, frame.positions, frame.orientations, frame.tracking)
                last = t
                self.frames += 1
        finally:
            if writer is not None:
                writer.close()
