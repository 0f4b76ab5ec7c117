"""``record``: the incoming skeleton stream saved in the project's recording format.

How the therapist records expert demonstrations for ``learn``: each frame is appended and
fsynced as it arrives (``RecordingWriter``), so a power cut keeps all but the last frame.
Times are the frames' capture times, from 0 at the first frame recorded.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from poppy_coach.config import LinkConfig
from poppy_coach.errors import InputError
from poppy_coach.link.receiver import Receiver, ReceiverSettings, ReceiverStats
from poppy_coach.link.wire import SkeletonFrame
from poppy_coach.recordings.native import RecordingWriter

log = logging.getLogger(__name__)


@dataclass
class RecordResult:
    path: Path
    frames: int
    stats: ReceiverStats


def record(link: LinkConfig, out: str | Path, *, duration: float | None = None,
           until_host_leaves: bool = True, stop: threading.Event | None = None,
           settings: ReceiverSettings = ReceiverSettings()) -> RecordResult:
    """Record the stream of ``link`` into the new file ``out``.

    Stops after ``duration`` seconds from the first frame, when ``stop`` is set, or (with
    ``until_host_leaves``) when the host goes away after having sent frames.
    """
    out = Path(out)
    if out.exists():
        raise InputError(out, "already exists, not overwritten")
    stop = stop or threading.Event()
    lock = threading.Lock()
    state: dict = {"writer": None, "t0": None, "last": None, "first_wall": None}

    def on_frame(frame: SkeletonFrame) -> None:
        with lock:
            if stop.is_set():
                return
            if state["writer"] is None:
                state["writer"] = RecordingWriter(out, source=receiver.key,
                                                  meta={"body_id": frame.body_id})
                state["t0"], state["first_wall"] = frame.capture_time, time.monotonic()
            t = frame.capture_time - state["t0"]
            if state["last"] is not None and t <= state["last"]:
                log.warning("record: frame %d does not advance in time, skipped", frame.seq)
                return
            state["writer"].add(t, frame.positions, frame.orientations, frame.tracking)
            state["last"] = t
            if duration is not None and time.monotonic() - state["first_wall"] >= duration:
                stop.set()

    def on_host_lost() -> None:
        if until_host_leaves and state["writer"] is not None:
            stop.set()

    receiver = Receiver(link, on_frame, on_host_lost=on_host_lost, settings=settings)
    try:
        with receiver:
            log.info("record: waiting for frames on %s", receiver.key)
            stop.wait()
    finally:  # Ctrl-C included: what was recorded stays a valid file
        stop.set()
        with lock:
            writer = state["writer"]
            if writer is not None:
                writer.close()
    frames = writer.frames if writer is not None else 0
    log.info("record: %d frames written to %s", frames, out)
    return RecordResult(out, frames, receiver.stats)
