"""The service's health on zenoh, and the link's counts per session (docs/session.md).

    poppy-coach/<site>/<robot>/health     JSON, put at once when the coach's state, the
                                          host's presence or the safety stop changes,
                                          and every ``period`` seconds (5) as a heartbeat

``{"format": "poppy-coach-health", "version": 1, "time": ISO-8601 UTC, "state": "watching",
"status": "watching: CTK, 2 of 5 repetitions done", "host_alive": true, "frame_rate": 29.9,
"link": {received, delivered, lost, gaps, dropped: {reason: n}, ...}, "temperatures":
{motor: C}, "safety_stop": reason or null, "temperature_glitches": n}``: a clinic's
dashboard (or any subscriber) sees at a glance whether the robot coaches, hears its
Kinect, drops frames, or runs hot; a subscriber that hears nothing for two periods knows
the service is gone. The frame rate is the frames delivered per second since the previous
put. The service calls ``tick`` at every turn of its main loop (the coach's own thread, so
reading the coach needs no lock): a tick compares three values and builds the document
(the coach's status line, the link's counts, the temperatures) only when it puts it. A put
never blocks the loop (congestion control DROP) and never raises.

``begin`` and ``end`` frame a session: ``end`` logs the link's counts during it and returns
them for the ``session_end`` record.
"""

from __future__ import annotations

import json
import logging
import time
from datetime import datetime, timezone
from typing import Any, Callable

log = logging.getLogger(__name__)

FORMAT = "poppy-coach-health"
VERSION = 1
PERIOD = 5.0  # seconds between two puts


class HealthReporter:
    """Builds and puts the health document; counts the link per session.

    :param receiver: the link's Receiver (``stats``, ``host_alive``).
    :param robot: the Robot (``safety``: its monitor's last temperatures and glitches).
    :param put: puts the JSON bytes on the health key (None: nothing is published).
    """

    def __init__(self, receiver: Any, robot: Any, put: Callable[[bytes], object] | None, *,
                 period: float = PERIOD, clock: Callable[[], float] = time.monotonic):
        self.receiver = receiver
        self.robot = robot
        self.put = put
        self.period = period
        self.clock = clock
        self._last_put: tuple[float, int] | None = None  # (clock, frames delivered)
        self._last_said: tuple[str, bool, str | None] | None = None  # what a change puts
        self._session_start: Any = None

    def tick(self, state: str, status: Callable[[], str]) -> None:
        """Put the health document if the coach's ``state``, the host's presence or the
        safety stop changed since the last put, or ``period`` has passed; ``status`` (the
        coach's status line) is asked only then."""
        if self.put is None:
            return
        now = self.clock()
        said = (state, self.receiver.host_alive, self.robot.safety_stopped)
        due = self._last_put is None or now - self._last_put[0] >= self.period
        if not due and said == self._last_said:
            return
        self._last_said = said
        try:
            self.put(json.dumps(self.document(state, status(), now, said[1:])).encode())
        except Exception as e:  # the network is never a reason to stop coaching
            log.warning("could not publish the health key: %s", e)

    def document(self, state: str, status: str, now: float | None = None,
                 alive_and_stopped: tuple[bool, bool] | None = None) -> dict:
        """The health document now (``now``: the clock's reading, for the frame rate;
        ``alive_and_stopped``: the host's presence and the safety stop, as just read)."""
        now = self.clock() if now is None else now
        host_alive, safety_stop = (alive_and_stopped if alive_and_stopped is not None
                                   else (self.receiver.host_alive, self.robot.safety_stopped))
        stats = self.receiver.stats
        rate = None
        if self._last_put is not None and now > self._last_put[0]:
            rate = round((stats.delivered - self._last_put[1]) / (now - self._last_put[0]), 1)
        self._last_put = (now, stats.delivered)
        safety = getattr(self.robot, "safety", None)
        return {"format": FORMAT, "version": VERSION,
                "time": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                "state": state, "status": status, "host_alive": host_alive,
                "frame_rate": rate, "link": stats.to_dict(),
                "temperatures": dict(safety.temperatures) if safety else {},
                "safety_stop": safety_stop,
                "temperature_glitches": safety.glitches if safety else 0}

    # -- per session (coach.LinkCounts) -------------------------------------------------

    def begin(self) -> None:
        """A session starts: its link counts start from now."""
        self._session_start = self.receiver.stats

    def end(self) -> dict:
        """The link's counts since ``begin``, logged, for the session record."""
        if self._session_start is None:
            return {}
        counts = self.receiver.stats.since(self._session_start)
        self._session_start = None
        log.info("link during the session: %s", counts.summary())
        return counts.to_dict()
