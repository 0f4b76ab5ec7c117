"""The health key's document and when it is put (the service's own use: test_service.py)."""

import json
from collections import Counter
from types import SimpleNamespace

from poppy_coach.link.receiver import ReceiverStats
from poppy_coach.session.health import HealthReporter


def reporter(clock):
    receiver = SimpleNamespace(stats=ReceiverStats(), host_alive=True)
    robot = SimpleNamespace(safety=SimpleNamespace(temperatures={"head_z": 41.0}, glitches=2),
                            safety_stopped=None)
    puts = []
    health = HealthReporter(receiver, robot, lambda data: puts.append(json.loads(data)),
                            period=5.0, clock=lambda: clock[0])
    return health, receiver, puts


def test_put_every_period_and_at_each_change_of_state():
    clock = [100.0]
    health, receiver, puts = reporter(clock)
    watching = "watching: CTK, 0 of 2 repetitions done"
    health.tick("idle", lambda: "idle")  # the first at once
    clock[0] = 102.0
    receiver.stats = ReceiverStats(received=65, delivered=60, dropped=Counter(too_fast=5))
    health.tick("idle", lambda: "idle")  # within the period, same state: nothing
    health.tick("watching", lambda: watching)  # a change: at once
    clock[0] = 106.0
    health.tick("watching", lambda: watching)
    clock[0] = 107.0
    receiver.stats = ReceiverStats(received=95, delivered=90, dropped=Counter(too_fast=5))
    health.tick("watching", lambda: watching)  # period passed
    assert [p["state"] for p in puts] == ["idle", "watching", "watching"]
    assert puts[1]["status"] == watching
    assert puts[0]["frame_rate"] is None and puts[1]["frame_rate"] == 30.0
    assert puts[2]["frame_rate"] == 6.0  # 30 frames in the 5 s since the previous put
    assert puts[1]["link"]["dropped"] == {"too_fast": 5} and puts[1]["host_alive"]
    assert puts[1]["temperatures"] == {"head_z": 41.0} and puts[1]["temperature_glitches"] == 2


def test_session_counts_and_a_failing_put():
    clock = [0.0]
    health, receiver, _ = reporter(clock)
    receiver.stats = ReceiverStats(received=10, delivered=10)
    health.begin()
    receiver.stats = ReceiverStats(received=25, delivered=20, lost=3,
                                   dropped=Counter(too_late=5))
    counts = health.end()
    assert counts["received"] == 15 and counts["delivered"] == 10 and counts["lost"] == 3
    assert counts["dropped"] == {"too_late": 5}
    health.put = lambda data: (_ for _ in ()).throw(OSError("network down"))
    health.tick("idle", lambda: "idle")  # logged, never raised


def test_the_host_and_a_safety_stop_are_put_at_once_and_the_status_asked_only_then():
    clock = [0.0]
    health, receiver, puts = reporter(clock)
    asked = []

    def status():
        asked.append(clock[0])
        return "idle"

    for t in range(100):  # 10 s of a 10 Hz loop, the host leaving at 2 s, a stop at 3.5 s
        clock[0] = t / 10
        receiver.host_alive = clock[0] < 2.0
        health.robot.safety_stopped = "overheating: head_z 56 C" if clock[0] >= 3.5 else None
        health.tick("idle", status)
    assert [(p["host_alive"], p["safety_stop"]) for p in puts] == [
        (True, None), (False, None), (False, "overheating: head_z 56 C"),
        (False, "overheating: head_z 56 C")]
    assert asked == [0.0, 2.0, 3.5, 8.5]  # the heartbeat: 5 s after the last put
