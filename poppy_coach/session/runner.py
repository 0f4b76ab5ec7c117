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
from collections.abc import Callable

from poppy_coach.session.coach import Coach, Frame, Input

log = logging.getLogger(__name__)

# Frames wait at most this many in the inbox: past it the coach is behind, and an old frame
# is worth less than keeping up (the receiver's ring buffer drops on its side the same way).
MAX_QUEUED_FRAMES = 64


class CoachRunner:
    def __init__(self) -> None:
        self._inbox: queue.SimpleQueue[Input] = queue.SimpleQueue()
        # The receiver's thread counts up, the coach's counts down: a lost update would let
        # the count drift until every frame is dropped, hence the lock.
        self._frames_lock = threading.Lock()
        self._queued_frames = 0
        self.dropped_frames = 0
        self.errors = 0
        self.coach: Coach | None = None

    def post(self, item: Input) -> None:
        """Hand an input to the coach; any thread, never blocks."""
        if isinstance(item, Frame):
            with self._frames_lock:
                if self._queued_frames >= MAX_QUEUED_FRAMES:
                    self.dropped_frames += 1
                    return
                self._queued_frames += 1
        self._inbox.put(item)

    def step(self, timeout: float = 0.05) -> None:
        """Handle the inputs that arrive within ``timeout`` seconds, then tick the coach."""
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            try:
                item = self._inbox.get(timeout=left) if left > 0 else self._inbox.get_nowait()
            except queue.Empty:
                break
            if isinstance(item, Frame):
                with self._frames_lock:
                    self._queued_frames -= 1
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
