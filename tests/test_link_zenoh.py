"""Host -> receiver over zenoh on loopback (tcp/127.0.0.1, a free port, scouting off)."""

from __future__ import annotations

import dataclasses
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest
import zenoh

from poppy_coach.errors import InputError
from poppy_coach.link.host import Host
from poppy_coach.link.keys import skeleton_key
from poppy_coach.link.receiver import Receiver, ReceiverSettings
from poppy_coach.link.recorder import record
from poppy_coach.link.sources import RecordingSource
from poppy_coach.link.wire import WireFrame, encode
from poppy_coach.link.zenoh_session import free_tcp_port, loopback_link, open_session
from poppy_coach.paths import PROJECT_DIR, SHARED_DATA_DIR
from poppy_coach.recordings import read_recording
from poppy_coach.skeleton.frame import Frame
from poppy_coach.skeleton.joints import N_JOINTS, Tracking

KERAAL = SHARED_DATA_DIR / "keraal" / "kinect" / "RTK" / "G3-RTK-C-1.txt"
WAIT = 10.0  # generous bound for events that normally take milliseconds


@pytest.fixture(scope="module")
def recording():
    if not KERAAL.exists():
        pytest.skip(f"{KERAAL} absent (shared data not installed)")
    return read_recording(KERAAL)


@pytest.fixture
def port():
    return free_tcp_port()


class Events:
    """Collects the receiver's callbacks for the test to wait on."""

    def __init__(self):
        self.frames: list[Frame] = []  # the followed body's, as delivered
        self.wire_frames: list[WireFrame] = []  # the wire frame each came in
        self.received_at: list[float] = []  # UNIX time of each delivery
        self.queue: queue.Queue = queue.Queue()

    def on_frame(self, frame: Frame, wire_frame: WireFrame) -> None:
        self.received_at.append(time.time())
        self.frames.append(frame)
        self.wire_frames.append(wire_frame)
        self.queue.put(("frame", time.monotonic()))

    @property
    def seqs(self) -> list[int]:
        return [w.seq for w in self.wire_frames]

    def on_host_lost(self) -> None:
        self.queue.put(("lost", time.monotonic()))

    def on_host_back(self) -> None:
        self.queue.put(("back", time.monotonic()))

    def on_stall(self, seconds: float) -> None:
        self.queue.put(("stall", time.monotonic()))

    def wait_for(self, kind: str, timeout: float = WAIT) -> float:
        deadline = time.monotonic() + timeout
        while True:
            try:
                got, at = self.queue.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                raise AssertionError(f"no {kind!r} within {timeout} s") from None
            if got == kind:
                return at

    def receiver(self, link, **settings) -> Receiver:
        return Receiver(link, self.on_frame, self.on_host_lost, self.on_host_back,
                        self.on_stall, settings=ReceiverSettings(**settings))


def _run_host(port: int, source, **kwargs) -> tuple[Host, threading.Thread, object]:
    link = loopback_link(port, listen=False)
    session = open_session(link, lease=link.host_lease)
    host = Host(session, source, site=link.site, robot=link.robot, wait_for_receiver=WAIT,
                **kwargs)
    thread = threading.Thread(target=host.run)
    thread.start()
    return host, thread, session


def test_frames_arrive_in_order_and_equal(recording, port):
    events = Events()
    # a ring as long as the recording: a busy test machine must not drop frames here
    with events.receiver(loopback_link(port, listen=True), ring_size=256) as receiver:
        host, thread, session = _run_host(port, RecordingSource([recording]), speed=10.0)
        thread.join(WAIT * 3)
        session.close()  # the host leaves: its token goes with its session
        events.wait_for("lost")
        stats = receiver.stats
    assert host.stats.published == recording.n_frames
    assert stats.delivered == stats.received == recording.n_frames, stats
    assert stats.lost == 0 and not stats.dropped
    assert events.seqs == list(range(recording.n_frames))
    for f, w, received, t, p, q, s in zip(events.frames, events.wire_frames, events.received_at,
                                          recording.timestamps, recording.positions,
                                          recording.orientations, recording.tracking):
        assert f.t == w.capture_time == t and w.send_time <= received
        assert f in w.bodies  # the decoded frame itself, not a copy
        np.testing.assert_array_equal(f.positions, p.astype(np.float32))
        np.testing.assert_array_equal(f.orientations, q.astype(np.float32))
        np.testing.assert_array_equal(f.tracking, s)


def test_a_slow_consumer_loses_old_frames_instead_of_lagging(recording, port):
    ages = []

    def slow(frame: Frame, wire_frame: WireFrame) -> None:
        ages.append(time.time() - wire_frame.send_time)
        time.sleep(0.02)  # 50 frames per second at most, the host sends 200

    lost = threading.Event()
    receiver = Receiver(loopback_link(port, listen=True), slow, on_host_lost=lost.set)
    with receiver:
        source = RecordingSource([recording, recording])
        host, thread, session = _run_host(port, source, speed=10.0)
        thread.join(WAIT * 3)
        session.close()
        assert lost.wait(WAIT)
        time.sleep(0.2)  # the last frames still in the ring
        stats = receiver.stats
    published = host.stats.published
    assert published == 2 * recording.n_frames
    assert stats.lost > published / 2  # most frames were never taken off the ring
    assert stats.received + stats.lost == published  # every frame delivered or counted
    print(f"slow consumer: {stats.delivered} of {published} delivered, max age "
          f"{max(ages) * 1000:.0f} ms")
    assert max(ages) < 1.0  # a FIFO would lag by seconds by the end


def _body(body_id: int, tracked: int = N_JOINTS, z: float = 2.0) -> Frame:
    p = np.zeros((N_JOINTS, 3))
    p[:, 2] = z
    p[:, 1] = np.arange(N_JOINTS) * 0.01
    q = np.zeros((N_JOINTS, 4))
    q[:, 0] = 1.0
    s = np.full(N_JOINTS, Tracking.INFERRED, dtype=np.uint8)
    s[:tracked] = Tracking.TRACKED
    return Frame(0.0, p, q, s, body_id=body_id)


class RawPublisher:
    """Publishes hand-made frames (or bytes) on the skeleton key, after a receiver matches."""

    def __init__(self, port: int):
        link = loopback_link(port, listen=False)
        self.session = open_session(link)
        self.publisher = self.session.declare_publisher(skeleton_key(link.site, link.robot))
        deadline = time.monotonic() + WAIT
        while not self.publisher.matching_status.matching:
            assert time.monotonic() < deadline, "no receiver matched"
            time.sleep(0.01)

    def put(self, seq: int | bytes, bodies=(), send_delay: float = 0.0) -> None:
        data = seq if isinstance(seq, bytes) else encode(seq, seq / 30, time.time() - send_delay,
                                                          list(bodies))
        self.publisher.put(data)
        time.sleep(0.003)

    def close(self) -> None:
        self.session.close()


def _wait_received(receiver: Receiver, n: int) -> None:
    deadline = time.monotonic() + WAIT
    while receiver.stats.received < n and time.monotonic() < deadline:
        time.sleep(0.01)


def test_bad_duplicate_out_of_order_and_late_frames_are_dropped_and_counted(port):
    events = Events()
    gaps = []
    receiver = Receiver(loopback_link(port, listen=True), events.on_frame,
                        on_gap=gaps.append, settings=ReceiverSettings(ring_size=64))
    with receiver:
        raw = RawPublisher(port)
        try:
            body = [_body(3)]
            for seq in (0, 1, 1, 0):
                raw.put(seq, body)
            raw.put(b"not a frame, though as long as a frame header is")
            raw.put(encode(2, 0.1, time.time(), body)[:-5])  # truncated
            raw.put(5, body)  # 2, 3, 4 missing
            raw.put(6, body, send_delay=5.0)  # five seconds late
            raw.put(7, [])  # nobody in view
            raw.put(8, body)
            _wait_received(receiver, 10)
        finally:
            raw.close()
        stats = receiver.stats
    assert events.seqs == [0, 1, 5, 8]
    assert stats.received == 10 and stats.delivered == 4
    assert stats.dropped == {"duplicate": 1, "out_of_order": 1, "malformed": 2,
                             "too_late": 1, "no_body": 1}
    assert stats.malformed == {"magic": 1, "length": 1}
    assert stats.lost == 3 and stats.gaps == 1 and gaps == [3]


def test_the_tracked_body_is_followed_by_id(port):
    events = Events()
    receiver = Receiver(loopback_link(port, listen=True), events.on_frame,
                        settings=ReceiverSettings(ring_size=64, switch_body_after=0.3))
    with receiver:
        raw = RawPublisher(port)
        try:
            raw.put(0, [_body(11, tracked=10), _body(22, tracked=20)])  # 22: better tracked
            raw.put(1, [_body(22, tracked=5), _body(11, tracked=25)])  # still 22, by id
            raw.put(2, [_body(11, tracked=25)])  # 22 out of view: not switched yet
            time.sleep(0.5)
            raw.put(3, [_body(11, tracked=25)])  # 22 gone long enough: follow 11
            raw.put(4, [_body(33, tracked=25, z=1.0), _body(11, tracked=3)])
            _wait_received(receiver, 5)
        finally:
            raw.close()
        stats = receiver.stats
    assert [(w.seq, f.body_id) for f, w in zip(events.frames, events.wire_frames)] == [
        (0, 22), (1, 22), (3, 11), (4, 11)]
    assert stats.dropped == {"no_body": 1}
    assert receiver.body_id == 11


def _host_process(port: int, path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(PROJECT_DIR))
    return subprocess.Popen(
        [sys.executable, "-m", "poppy_coach.cli", "host", str(path), "--loop", "--speed", "1",
         "--site", "test", "--connect", f"tcp/127.0.0.1:{port}", "--config", os.devnull],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def test_host_liveliness_exit_freeze_and_return(recording, port):
    events = Events()
    link = loopback_link(port, listen=True)
    with events.receiver(link, stall_after=0.5) as receiver:
        host = _host_process(port, KERAAL)
        try:
            events.wait_for("back", timeout=30)
            events.wait_for("frame")
            host.send_signal(signal.SIGSTOP)  # frozen: only the lease can tell
            frozen = time.monotonic()
            stalled = events.wait_for("stall")
            lost = events.wait_for("lost")
            host.send_signal(signal.SIGCONT)  # it comes back and resumes
            events.wait_for("back")
            events.wait_for("frame")
            host.terminate()  # a clean exit: noticed at once
            exited = time.monotonic()
            lost_after_exit = events.wait_for("lost")
            host.wait(WAIT)
        finally:
            host.kill()
            host.wait()
        stats = receiver.stats
    print(f"frozen host: stall after {stalled - frozen:.2f} s, lost after {lost - frozen:.2f} s "
          f"(lease {link.host_lease} s); exited host lost after "
          f"{(lost_after_exit - exited) * 1000:.0f} ms")
    assert stalled < lost  # frames stop before the lease runs out
    assert lost - frozen <= 2 * link.host_lease  # noticed within the host's lease, not 10 s
    assert lost_after_exit - exited < link.host_lease / 2  # an exit does not wait for it
    assert stats.host_losses == 2 and stats.stalls >= 1
    assert not stats.dropped.get("out_of_order")  # the resumed stream continues in order


@pytest.mark.parametrize("derived", [False, True])
def test_record_saves_the_stream_in_the_native_format(recording, port, tmp_path, derived):
    """Also whether the host's orientations were measured or derived (a webcam's)."""
    recording = dataclasses.replace(recording, orientations_derived=derived)
    out = tmp_path / "demo.jsonl"
    result = {}
    recorder = threading.Thread(
        target=lambda: result.update(r=record(loopback_link(port, listen=True), out)))
    recorder.start()
    host, thread, session = _run_host(port, RecordingSource([recording]), speed=10.0)
    thread.join(WAIT * 3)
    session.close()
    recorder.join(WAIT)
    assert not recorder.is_alive()
    assert result["r"].frames == recording.n_frames
    saved = read_recording(out)
    np.testing.assert_allclose(saved.timestamps, recording.timestamps, atol=1e-6)
    np.testing.assert_allclose(saved.positions, recording.positions, atol=1e-6)
    np.testing.assert_allclose(saved.orientations, recording.orientations, atol=1e-6)
    np.testing.assert_array_equal(saved.tracking, recording.tracking)
    assert saved.orientations_derived == derived


def test_record_that_cannot_write_stops_with_an_error_naming_the_file(recording, port,
                                                                      tmp_path):
    (tmp_path / "file").write_text("")
    out = tmp_path / "file" / "demo.jsonl"  # its directory is a file: the first write fails
    result = {}

    def run() -> None:
        try:
            record(loopback_link(port, listen=True), out)
        except InputError as e:
            result["error"] = e

    recorder = threading.Thread(target=run)
    recorder.start()
    host, thread, session = _run_host(port, RecordingSource([recording]), speed=10.0)
    recorder.join(WAIT)
    host.stop()
    thread.join(WAIT)
    session.close()
    assert not recorder.is_alive()
    assert str(out) in str(result["error"]) and "stopped after 0 frames" in str(result["error"])


def test_a_steady_delay_is_accepted_after_a_while(port):
    """A host clock stepped back by 5 s: a few frames count as late, then the receiver
    takes the new delay as the link's and delivers again."""
    events = Events()
    receiver = Receiver(loopback_link(port, listen=True), events.on_frame,
                        settings=ReceiverSettings(ring_size=64, rebase_after=3))
    with receiver:
        raw = RawPublisher(port)
        try:
            body = [_body(3)]
            raw.put(0, body)
            for seq in (1, 2, 3, 4):
                raw.put(seq, body, send_delay=5.0)
            _wait_received(receiver, 5)
        finally:
            raw.close()
    assert events.seqs == [0, 3, 4]
    assert receiver.stats.dropped == {"too_late": 2}


def test_a_new_host_restarts_the_numbering_while_a_frozen_ones_token_lingers():
    """A frozen host is replaced by a new process before its lease runs out: the new
    host's frames (from seq 0) are delivered, not dropped as out of order."""
    events = Events()
    receiver = Receiver(loopback_link(free_tcp_port(), listen=True), events.on_frame)
    token = "poppy-coach/test/poppy/host/"
    receiver._on_token(SimpleNamespace(key_expr=token + "old", kind=zenoh.SampleKind.PUT))
    receiver._handle(encode(500, 0.0, time.time(), [_body(1)]))
    receiver._on_token(SimpleNamespace(key_expr=token + "new", kind=zenoh.SampleKind.PUT))
    receiver._handle(encode(0, 0.0, time.time(), [_body(1)]))
    assert events.seqs == [500, 0] and not receiver.stats.dropped


class FakeClock:
    """The receiver's wall and monotonic clocks, moved by the test."""

    def __init__(self):
        self.now = 1000.0

    def time(self) -> float:
        return self.now

    def monotonic(self) -> float:
        return self.now


@pytest.fixture
def clock(monkeypatch):
    import poppy_coach.link.receiver as receiver_module
    fake = FakeClock()
    monkeypatch.setattr(receiver_module, "time", fake)
    return fake


def _feed(receiver: Receiver, clock: FakeClock, seqs, *, capture=lambda seq: seq / 30,
          wall_step: float = 1 / 30) -> None:
    """Frames handed to the receiver as its consumer thread would, on the fake clock."""
    for seq in seqs:
        receiver._handle(encode(seq, capture(seq), clock.now, [_body(1)]))
        clock.now += wall_step


def test_one_frame_with_a_wild_sequence_number_blinds_no_one(clock):
    """seq 2**63 in the middle of a stream (a bit flip, a stray peer): that frame is
    dropped and the stream goes on; as the first frame of a stream it is delivered, then
    the real numbering is followed again after rebase_after frames."""
    events = Events()
    receiver = events.receiver(loopback_link(free_tcp_port(), listen=True))
    _feed(receiver, clock, range(10))
    _feed(receiver, clock, [2**63], capture=lambda seq: 10 / 30)
    _feed(receiver, clock, range(10, 100))
    assert events.seqs == list(range(100))
    assert receiver.stats.dropped == {"seq_jump": 1} and receiver.stats.lost == 0

    events = Events()
    receiver = events.receiver(loopback_link(free_tcp_port(), listen=True))
    _feed(receiver, clock, [2**63], capture=lambda seq: 0.0)
    _feed(receiver, clock, range(1, 100))
    rebase = ReceiverSettings().rebase_after
    assert events.seqs == [2**63] + list(range(rebase, 100))
    assert receiver.stats.dropped == {"out_of_order": rebase - 1}
    assert receiver.stats.rebased == 1


def test_frames_faster_than_the_wall_clock_are_not_delivered(clock):
    """A flood (capture times 90 times faster than the wall clock) is refused after the
    first pace_burst of capture time; real time, with jitter, is delivered in full; a
    capture time that jumps forward or back costs one frame."""
    events = Events()
    receiver = events.receiver(loopback_link(free_tcp_port(), listen=True), max_pace=1.5)
    _feed(receiver, clock, range(3000), wall_step=1 / 30 / 90)
    delivered = [f.t for f in events.frames]
    assert delivered[-1] - delivered[0] <= ReceiverSettings().pace_burst
    assert receiver.stats.dropped["too_fast"] == 3000 - len(delivered)
    print(f"\nflood at 90x: {len(delivered)} of 3000 frames delivered "
          f"({delivered[-1] - delivered[0]:.2f} s of capture time)")

    events = Events()
    receiver = events.receiver(loopback_link(free_tcp_port(), listen=True), max_pace=1.5)
    rng = np.random.default_rng(1)
    for seq in range(600):  # 20 s at 30 fps, arrivals jittered by up to 30 ms
        clock.now = 1000.0 + seq / 30 + rng.uniform(0, 0.03)
        receiver._handle(encode(seq, 50.0 + seq / 30, clock.now, [_body(1)]))
    assert len(events.frames) == 600 and not receiver.stats.dropped

    jumps = {300: 1e6, 400: -1e6}  # the capture clock steps forward, then back
    events = Events()
    receiver = events.receiver(loopback_link(free_tcp_port(), listen=True), max_pace=1.5)
    offset = 0.0
    for seq in range(600):
        offset += jumps.get(seq, 0.0)
        clock.now = 1000.0 + seq / 30
        receiver._handle(encode(seq, 1e6 + seq / 30 + offset, clock.now, [_body(1)]))
    assert receiver.stats.dropped == {"too_fast": 1, "time_backwards": 1}
    assert len(events.frames) == 598


def test_the_counts_are_logged_each_period_and_at_close(port, caplog):
    import logging
    events = Events()
    with caplog.at_level(logging.INFO, logger="poppy_coach.link.receiver"):
        with events.receiver(loopback_link(port, listen=True), log_every=0.2) as receiver:
            receiver._handle(b"garbage")
            time.sleep(0.5)
    assert "receiver: in the last 0.2 s: 1 received, 0 delivered, 0 lost in 0 gaps, " \
           "dropped: malformed 1" in caplog.text
    assert "receiver: closed; since start: 1 received" in caplog.text


def test_injected_faults_never_blind_the_receiver_for_long(clock):
    """A bounded fault run: a 30 fps stream into which faults are injected at random (a
    wild sequence number, a renumbering, garbage bytes, a duplicate, a capture-time jump
    forward or back, a burst 50 times too fast). After each fault the stream must be
    delivered again within rebase_after frames, and nothing may raise."""
    rng = np.random.default_rng(10)
    events = Events()
    receiver = events.receiver(loopback_link(free_tcp_port(), listen=True), max_pace=1.5)
    rebase = ReceiverSettings().rebase_after
    seq, capture, injected, worst = 0, 0.0, 0, 0
    kinds = ("wild_seq", "renumber", "garbage", "duplicate", "jump", "back", "flood")
    counts = dict.fromkeys(kinds, 0)

    def send(s: int, c: float, wall_step: float = 1 / 30) -> None:
        receiver._handle(encode(s, c, clock.now, [_body(1)]))
        clock.now += wall_step

    for _ in range(300):
        kind = kinds[rng.integers(len(kinds))]
        counts[kind] += 1
        injected += 1
        if kind == "wild_seq":
            send(int(rng.integers(2**62, 2**64 - 1, dtype=np.uint64)), capture)
        elif kind == "renumber":
            seq = int(rng.integers(0, 2**40))
        elif kind == "garbage":
            receiver._handle(rng.bytes(int(rng.integers(0, 2000))))
        elif kind == "duplicate":
            send(seq - 1, capture)
        elif kind in ("jump", "back"):
            capture += float(rng.uniform(10, 1e6)) * (1 if kind == "jump" else -1)
        else:
            for _ in range(int(rng.integers(20, 200))):
                seq, capture = seq + 1, capture + 1 / 30
                send(seq, capture, wall_step=1 / 30 / 50)
        before, lag = len(events.frames), 0
        while len(events.frames) < before + 30:  # then the stream goes on, in real time
            seq, capture = seq + 1, capture + 1 / 30
            send(seq, capture)
            lag += 1
            assert lag <= rebase + 30, f"blinded by {kind}"
        worst = max(worst, lag - 30)
    stats = receiver.stats
    assert stats.callback_errors == 0
    print(f"\n{injected} faults injected ({', '.join(f'{k} {v}' for k, v in counts.items())}), "
          f"{stats.received} frames: delivered again after at most {worst} frames; "
          f"dropped {dict(stats.dropped)}")


def test_refused_captures_are_logged_once_per_kind_then_counted(port, caplog, monkeypatch):
    """A sensor giving NaN at every frame would write a warning 30 times a second: the
    host logs the first of each kind, counts the rest and logs the counts periodically."""
    import logging
    from poppy_coach.link import host as host_module
    bad = _body(1)
    bad.positions[3, 0] = np.nan
    source = SimpleNamespace(name="nan sensor", live=True, close=lambda: None,
                             captures=lambda: (SimpleNamespace(time=i / 30, bodies=(bad,))
                                               for i in range(200)))
    monkeypatch.setattr(host_module, "LOG_EVERY", 0.0)
    session = open_session(loopback_link(port, listen=True))
    try:
        with caplog.at_level(logging.WARNING, logger="poppy_coach.link.host"):
            stats = Host(session, source, site="test", robot="poppy").run()
    finally:
        session.close()
    assert stats.rejected == 200 and stats.published == 0
    assert caplog.text.count("not sent") == 1
    assert "captures refused" in caplog.text
