"""The Kinect host: publishes a source's captures as wire frames, with a liveliness token.

The token lets the robot notice the host leaving at once (a clean exit or a crash closes the
transport) and a frozen host after the session's lease: open the host's session with
``open_session(link, lease=link.host_lease)`` (2.5 s by default, zenoh's own is 10 s).
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass

import zenoh

from poppy_coach.link.keys import host_token_key, skeleton_key
from poppy_coach.link.sources.base import Source
from poppy_coach.link.wire import FrameError, encode, stamp_send_time

log = logging.getLogger(__name__)
LATE_AFTER = 0.05  # seconds behind a replay's schedule that count as late (CPU overload)
LOG_EVERY = 60.0  # seconds between two log lines of the refused and late counts


@dataclass
class HostStats:
    published: int = 0
    rejected: int = 0  # captures the codec refused (NaN, out of range...): logged periodically
    late: int = 0  # paced frames that left more than LATE_AFTER behind schedule


class Host:
    """Publishes ``source`` on ``poppy-coach/<site>/<robot>/skeleton``.

    ``speed``: replay speed of recorded (non-live) sources: 1 = real time, 2 = twice as fast,
    None = as fast as possible. Live sources are published as they come; ``run`` closes
    the source when it returns.
    ``wait_for_receiver``: seconds to wait for a subscriber before the first frame (a
    replay then starts when the robot listens); None = start at once. ``session`` stays
    the caller's (close it after ``run`` returns).
    """

    def __init__(self, session: zenoh.Session, source: Source, *, site: str = "clinic",
                 robot: str = "poppy", speed: float | None = 1.0,
                 wait_for_receiver: float | None = None):
        if speed is not None and speed <= 0:
            raise ValueError(f"speed must be positive, got {speed}")
        self.session = session
        self.source = source
        self.speed = speed
        self.wait_for_receiver = wait_for_receiver
        self.key = skeleton_key(site, robot)
        self.token_key = host_token_key(site, robot, str(session.zid()))
        self.stats = HostStats()
        self._stop = threading.Event()
        self._refusals: set[str] = set()  # FrameError reasons already logged
        self._logged = (0, 0, time.monotonic())  # (rejected, late, when) of the last log

    def run(self) -> HostStats:
        """Publish until the source ends or ``stop()``; returns the counts."""
        # Sent at once (express: no batching), ahead of other traffic. When the link is
        # congested a sensor's frame is dropped (the next one is due in 33 ms); a replay
        # waits instead, so that a recording made from it is complete.
        congestion = (zenoh.CongestionControl.DROP if self.source.live
                      else zenoh.CongestionControl.BLOCK)
        publisher = self.session.declare_publisher(
            self.key, congestion_control=congestion, priority=zenoh.Priority.REAL_TIME,
            express=True)
        token = self.session.liveliness().declare_token(self.token_key)
        log.info("host: publishing %s on %s", self.source.name, self.key)
        try:
            if self.wait_for_receiver is not None:
                self._wait_for_receiver(publisher)
            self._publish(publisher)
        finally:
            token.undeclare()
            publisher.undeclare()
            self.source.close()
        log.info("host: stopped after %d frames (%d rejected, %d late)", self.stats.published,
                 self.stats.rejected, self.stats.late)
        return self.stats

    def stop(self) -> None:
        """Make ``run`` return soon (from another thread or a signal handler)."""
        self._stop.set()

    def _log_counts(self) -> None:
        """A line each LOG_EVERY seconds in which captures were refused or sent late."""
        rejected, late, when = self._logged
        now = time.monotonic()
        if now - when < LOG_EVERY:
            return
        if (self.stats.rejected, self.stats.late) != (rejected, late):
            log.warning("host: in the last %g s: %d captures refused, %d frames late",
                        LOG_EVERY, self.stats.rejected - rejected, self.stats.late - late)
        self._logged = (self.stats.rejected, self.stats.late, now)

    def _wait_for_receiver(self, publisher: zenoh.Publisher) -> None:
        deadline = time.monotonic() + self.wait_for_receiver
        while not publisher.matching_status.matching and time.monotonic() < deadline:
            if self._stop.wait(0.01):
                return
        if not publisher.matching_status.matching:
            log.warning("host: no receiver after %.1f s, publishing anyway",
                        self.wait_for_receiver)

    def _publish(self, publisher: zenoh.Publisher) -> None:
        paced = not self.source.live and self.speed is not None
        start_wall = start_capture = None
        for seq, capture in enumerate(self.source.captures()):
            if self._stop.is_set():
                return
            if paced:
                if start_wall is None:
                    start_wall, start_capture = time.monotonic(), capture.time
                due = start_wall + (capture.time - start_capture) / self.speed
                delay = due - time.monotonic()
                if delay > 0 and self._stop.wait(delay):
                    return
                if delay < -LATE_AFTER:
                    self.stats.late += 1
            self._log_counts()
            try:
                data = bytearray(encode(seq, capture.time, 0.0, capture.bodies))
            except FrameError as e:
                self.stats.rejected += 1
                if e.reason not in self._refusals:  # the first of each kind, then counted
                    self._refusals.add(e.reason)
                    log.warning("host: capture %d not sent: %s", seq, e)
                continue
            stamp_send_time(data, time.time())
            publisher.put(data)  # put() takes the bytearray: no bytes() copy needed
            self.stats.published += 1
