"""Each repetition's result published as JSON on zenoh, one key per robot (docs/records.md).

    poppy-coach/<site>/<robot>/results/<session>/<n>        one repetition (n = 1, 2, ... in
                                                             the session, all exercises)
    poppy-coach/<site>/<robot>/results/<session>/summary    the session's summary

A zenoh router with a storage on ``poppy-coach/*/*/results/**`` keeps what every robot of a
clinic publishes, and answers queries for it, with no code on the robot beyond this. The
records on the robot's disk stay the reference; publishing is best effort and never raises.
"""

from __future__ import annotations

import logging
import re
from datetime import datetime, timezone
from typing import Any

from poppy_coach.link.keys import results_prefix
from poppy_coach.records import to_json

__all__ = ["FORMAT", "PublishedRecords", "ResultsPublisher", "VERSION", "results_prefix"]

FORMAT = "poppy-coach-result"
VERSION = 1
log = logging.getLogger(__name__)


class ResultsPublisher:
    """Publishes the coach's results on an open zenoh ``session`` (owned by the caller).

    ``publish(kind, payload)`` is what poppy_coach.session.coach calls: kind "repetition" for
    each repetition, "session" for the summary that closes the session. A session id is the
    one given to ``begin_session`` (the record file's name, so both can be matched), else the
    UTC time of its first result.
    """

    def __init__(self, session: Any, site: str, robot: str):
        self._zenoh = session
        self.site = site
        self.robot = robot
        self.prefix = results_prefix(site, robot)
        self.session_id: str | None = None
        self.patient: str | None = None
        self._count = 0

    def begin_session(self, session_id: str, patient: str | None = None) -> None:
        self.session_id = _chunk(session_id)
        self.patient = patient
        self._count = 0

    def publish(self, kind: str, payload: dict) -> str | None:
        """Put one result; returns its key (None if zenoh refused it, which is logged)."""
        if self.session_id is None:
            self.begin_session(f"{datetime.now(timezone.utc):%Y-%m-%dT%H%M%SZ}")
        if kind == "repetition":
            self._count += 1
            key = f"{self.prefix}/{self.session_id}/{self._count}"
        elif kind == "session":
            key = f"{self.prefix}/{self.session_id}/summary"
        else:
            raise ValueError(f"unknown result kind {kind!r}")
        message = {"format": FORMAT, "version": VERSION, "site": self.site,
                   "robot": self.robot, "session": self.session_id, "patient": self.patient,
                   "kind": kind, "n": self._count if kind == "repetition" else None,
                   "published": datetime.now(timezone.utc).isoformat(timespec="milliseconds"),
                   "result": payload}
        try:
            import zenoh  # imported here: the core installs without zenoh

            self._zenoh.put(key, to_json(message), encoding=zenoh.Encoding.APPLICATION_JSON)
        except Exception:  # the network is never a reason to stop coaching
            log.exception("could not publish %s", key)
            return None
        if kind == "session":
            self.session_id, self.patient = None, None
        return key


class PublishedRecords:
    """Session records that name the publisher's session after each new record file.

    Hand this to the coach instead of the ``SessionRecords`` it wraps: the results on zenoh
    then carry the record file's name (``<patient>_<date>_<time>``) as their session id.
    """

    def __init__(self, records: Any, publisher: ResultsPublisher):
        self.records = records
        self.publisher = publisher

    def open_session(self, patient: str, started: datetime) -> Any:
        session_log = self.records.open_session(patient, started)
        self.publisher.begin_session(session_log.path.stem, patient=patient)
        return session_log

    def __getattr__(self, name: str) -> Any:  # paths(), data_dir... of the wrapped records
        return getattr(self.records, name)


def _chunk(text: str) -> str:
    """A session id as one zenoh key chunk: separators and special characters become '-'."""
    chunk = re.sub(r"[/*$#?\s]+", "-", str(text)).strip("-")
    if not chunk:
        raise ValueError(f"{text!r} cannot name a zenoh key chunk")
    return chunk
