"""One thread runs the coach: inputs from every other thread go through one inbox.

The button, the receiver, the robot's player and the remote control call ``post`` from
their own threads; ``step`` (called by the service's main loop, which also pings the
watchdog) hands them to the coach one at a time and lets it check its clock.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections import deque
from collections.abc import Callable

from poppy_coach.session.coach import Coach, Input
from poppy_coach.skeleton.frame import Frame

log = logging.getLogger(__name__)

# Frames wait at most this many in the inbox (about 2 s at 30 frames/s: a brief stall loses
# nothing). Past it the coach is behind and the oldest waiting frame is dropped, as the
# receiver's ring drops its oldest: a live coach needs the patient's latest pose. Other
# inputs (presses, callbacks) are never dropped and keep their order with the frames.
MAX_QUEUED_FRAMES = 64


class _QueuedFrame:
    """A frame's place in the inbox; emptied (``frame`` None) when the frame is dropped."""

    __slots__ = ("frame",)

    def __init__(self, frame: Frame):
        self.frame: Frame | None = frame


class CoachRunner:
    def __init__(self) -> None:
        self._inbox: queue.SimpleQueue = queue.SimpleQueue()  # inputs, frames as _QueuedFrame
        # The frames waiting, oldest first. The receiver's thread adds, the coach's takes:
        # the lock keeps this deque in the inbox's order.
        self._frames_lock = threading.Lock()
        self._waiting: deque[_QueuedFrame] = deque()
        self.dropped_frames = 0
        self.errors = 0
        self.coach: Coach | None = None

    def post(self, item: Input) -> None:
        """Hand an input to the coach; any thread, never blocks."""
        if not isinstance(item, Frame):
            self._inbox.put(item)
            return
        slot = _QueuedFrame(item)
        with self._frames_lock:
            self._waiting.append(slot)
            self._inbox.put(slot)
            if len(self._waiting) > MAX_QUEUED_FRAMES:
                self._waiting.popleft().frame = None
                self.dropped_frames += 1

    def step(self, timeout: float = 0.05) -> None:
        """Handle the inputs that arrive within ``timeout`` seconds, then tick the coach."""
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            try:
                item = self._inbox.get(timeout=left) if left > 0 else self._inbox.get_nowait()
            except queue.Empty:
                break
            if isinstance(item, _QueuedFrame):
                with self._frames_lock:
                    if item.frame is None:
                        continue  # dropped while waiting: a newer frame came in its place
                    self._waiting.popleft()  # it is the oldest still waiting
                    item = item.frame
            self._guarded(self.coach.handle, item)
        self._guarded(self.coach.tick)

    def drain(self) -> None:
        """Handle whatever is waiting, without waiting for more."""
        self.step(0.0)

    def _guarded(self, call: Callable[..., None], *args: Input) -> None:
        # Nothing an input does may kill the service: log it, end the session safely.
        try:
            call(*args)
        except Exception:
            self.errors += 1
            log.exception("coach failed on %r; ending the session safely", args or "tick")
            try:
                self.coach.shutdown("error")
            except Exception:
                log.exception("could not end the session cleanly")
