"""Results published on zenoh, one key per robot, session and repetition."""

import json
import time

import numpy as np
import pytest

from poppy_coach.errors import ConfigError
from poppy_coach.records import SessionRecords
from poppy_coach.results_publisher import (FORMAT, PublishedRecords, ResultsPublisher,
                                          results_prefix)

zenoh = pytest.importorskip("zenoh")


@pytest.fixture
def session():
    config = zenoh.Config()
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("listen/endpoints", "[]")
    s = zenoh.open(config)
    yield s
    s.close()


def test_repetitions_and_summary_on_their_keys(session):
    received = []
    # what a clinic's storage subscribes to: every site, every robot
    sub = session.declare_subscriber(
        "poppy-coach/*/*/results/**",
        lambda s: received.append((str(s.key_expr), str(s.encoding),
                                   json.loads(s.payload.to_string()))))
    try:
        publisher = ResultsPublisher(session, "lyon", "poppy2")
        publisher.begin_session("p042_2026-03-14_093005", patient="p042")
        keys = [publisher.publish("repetition", {"exercise": "CTK", "repetition": n,
                                                 "global_score": np.float64(s)})
                for n, s in ((1, 90.5), (2, 25.0))]
        keys.append(publisher.publish("session", {"reason": "completed", "repetitions": 2}))
        deadline = time.monotonic() + 3
        while len(received) < 3 and time.monotonic() < deadline:
            time.sleep(0.02)
    finally:
        sub.undeclare()
    prefix = "poppy-coach/lyon/poppy2/results/p042_2026-03-14_093005"
    assert keys == [f"{prefix}/1", f"{prefix}/2", f"{prefix}/summary"]
    assert [k for k, _, _ in received] == keys
    assert all(e.startswith("application/json") for _, e, _ in received)
    first = received[0][2]
    assert first["format"] == FORMAT and first["patient"] == "p042" and first["n"] == 1
    assert first["result"]["global_score"] == 90.5
    assert received[2][2]["kind"] == "session"
    # the summary closes the session: the next result starts a new one, named by time
    key = publisher.publish("repetition", {"exercise": "ELK"})
    assert key.startswith(results_prefix("lyon", "poppy2")) and key.endswith("/1")
    assert "p042" not in key


def test_publishing_never_raises():
    class Broken:
        def put(self, *args, **kwargs):
            raise RuntimeError("network down")

    publisher = ResultsPublisher(Broken(), "site", "robot")
    assert publisher.publish("repetition", {"global_score": 50.0}) is None
    with pytest.raises(ValueError):
        publisher.publish("bogus", {})


def test_bad_site_or_robot_names_are_refused_as_on_every_key():
    # the same rule as the skeleton and control keys: a robot's keys all share one prefix
    assert results_prefix("a", "r1") == "poppy-coach/a/r1/results"
    for site, robot in (("a/b", "r1"), ("a", "r*1"), ("", "x"), ("a", "poppy 2")):
        with pytest.raises(ConfigError, match="link.site|link.robot"):
            results_prefix(site, robot)


def test_published_records_name_the_session_after_the_record_file(tmp_path):
    class Recorder:
        def __init__(self):
            self.keys = []

        def put(self, key, payload, **kwargs):
            self.keys.append(key)

    from datetime import datetime, timezone

    zenoh_session = Recorder()
    publisher = ResultsPublisher(zenoh_session, "site", "robot")
    records = PublishedRecords(SessionRecords(tmp_path), publisher)
    with records.open_session("p9", datetime(2026, 5, 1, 8, 0, 0, tzinfo=timezone.utc)) as log:
        publisher.publish("repetition", {"global_score": 70.0})
    assert zenoh_session.keys == [f"{results_prefix('site', 'robot')}/{log.path.stem}/1"]
    assert publisher.patient == "p9" and records.paths() == [log.path]
