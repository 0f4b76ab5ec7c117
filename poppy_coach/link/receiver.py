"""The robot's receiver: skeleton frames from the Kinect host, checked, one body followed.

Zenoh delivers samples into a ring channel of a few frames and one consumer thread takes
them off: when the robot is briefly slow the oldest frames are dropped (seen as a gap in
the sequence numbers) instead of queueing up, so the assessor always works on the present.
Every frame that cannot be used is dropped and counted by reason, the counts logged each
minute; nothing a host sends can stop the thread, nor blind it for long: a stray sequence
number is dropped, a restarted numbering followed, and (with ``max_pace``) frames whose
capture times run ahead of the wall clock are not delivered (docs/link.md). Callbacks run
on the receiver's threads: ``on_frame`` and ``on_gap`` on the consumer thread,
``on_stall`` on the watchdog thread, ``on_host_lost`` and ``on_host_back`` on zenoh's
liveliness thread; keep them short.
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import zenoh

from poppy_coach.config import LinkConfig
from poppy_coach.link.keys import host_token_pattern, skeleton_key
from poppy_coach.link.wire import FrameError, WireFrame, decode
from poppy_coach.link.zenoh_session import open_session
from poppy_coach.skeleton.frame import Frame
from poppy_coach.skeleton.joints import Joint, Tracking

log = logging.getLogger(__name__)

DROP_REASONS = ("malformed", "duplicate", "out_of_order", "seq_jump", "too_late", "too_fast",
                "time_backwards", "no_body")


@dataclass(frozen=True)
class ReceiverSettings:
    """Tuning of the receiver; the defaults suit a 30 fps sensor."""

    ring_size: int = 4  # frames held for the consumer thread; older ones are dropped
    max_delay: float = 0.5  # s later than the quickest recent frame: too late to coach on
    stall_after: float = 1.0  # s without a frame while the host is alive: a stall
    switch_body_after: float = 1.0  # s without the followed body before following another
    delay_window: float = 10.0  # s over which the quickest delay is remembered
    # frames late (or out of sequence) in a row: the delay (or the numbering) itself changed
    rebase_after: int = 30
    max_gap: int = 10_000  # a sequence jump beyond this is no loss but a stray number
    # capture seconds per wall-clock second above which frames are no person moving (a
    # flood, a jump): None = not checked (recording a replay keeps every frame)
    max_pace: float | None = None
    pace_burst: float = 0.5  # capture seconds that may arrive at once (network bunching)
    log_every: float = 60.0  # s between two log lines of the counts (when they changed)


@dataclass
class ReceiverStats:
    """Counts since start(). ``lost``: frames missing from sequence gaps (network, ring
    overflow, frames the host refused); ``dropped``: received but not delivered, by reason;
    ``malformed``: by FrameError reason; ``rebased``: sequence restarts taken up."""

    received: int = 0
    delivered: int = 0
    dropped: Counter = field(default_factory=Counter)
    malformed: Counter = field(default_factory=Counter)
    lost: int = 0
    gaps: int = 0
    stalls: int = 0
    host_losses: int = 0
    callback_errors: int = 0
    rebased: int = 0

    def copy(self) -> "ReceiverStats":
        """A snapshot that later counts do not change."""
        return dataclasses.replace(self, dropped=Counter(self.dropped),
                                   malformed=Counter(self.malformed))

    def since(self, earlier: "ReceiverStats") -> "ReceiverStats":
        """The counts between ``earlier`` (a snapshot) and these."""
        values = {f.name: getattr(self, f.name) - getattr(earlier, f.name)
                  for f in dataclasses.fields(self)}
        return ReceiverStats(**values)  # Counter - Counter keeps the positive counts

    def to_dict(self) -> dict:
        """Plain JSON types, for the session record and the health key."""
        out = dataclasses.asdict(self)
        out["dropped"], out["malformed"] = dict(self.dropped), dict(self.malformed)
        return out

    def summary(self) -> str:
        """One line for the log."""
        dropped = ", ".join(f"{k} {v}" for k, v in sorted(self.dropped.items())) or "none"
        return (f"{self.received} received, {self.delivered} delivered, {self.lost} lost in "
                f"{self.gaps} gaps, dropped: {dropped}")


class _Pace:
    """Capture time against the wall clock: a person moves in real time.

    A bucket of capture seconds fills at ``max_pace`` per wall-clock second, up to
    ``burst`` (frames bunched by the network), and each frame takes its capture step out of
    it. A frame that finds it empty runs ahead of the wall clock (a flood, a replay far too
    fast, a jump forward): refused, and the next frames count from it, so a single jump
    costs one frame while a flood is refused as long as it lasts. A capture time that does
    not advance is refused too.
    """

    def __init__(self, max_pace: float, burst: float):
        self.max_pace, self.burst = max_pace, burst
        self.reset()

    def reset(self) -> None:
        self._last: tuple[float, float] | None = None
        self._credit = self.burst

    def check(self, capture: float, now: float) -> str | None:
        """None for a frame in pace, else the drop reason."""
        last, self._last = self._last, (capture, now)
        if last is None:
            return None
        step = capture - last[0]
        if step <= 0:
            return "time_backwards"
        self._credit = min(self.burst, self._credit + self.max_pace * (now - last[1])) - step
        if self._credit < 0:
            self._credit = 0.0
            return "too_fast"
        return None


class _DelayFloor:
    """The quickest one-way delay (receive - send) of recent frames, over two blocks.

    Host and robot clocks differ, so lateness is measured against the quickest recent
    delivery rather than the raw difference; two blocks of ``window`` seconds let the
    estimate follow clock drift without an unbounded history.
    """

    def __init__(self, window: float):
        self.window = window
        self.reset()

    def reset(self) -> None:
        self._previous = self._current = np.inf
        self._block_start: float | None = None

    def update(self, delay: float, now: float) -> float:
        if self._block_start is None or now - self._block_start > self.window:
            self._previous, self._current, self._block_start = self._current, np.inf, now
        self._current = min(self._current, delay)
        return min(self._previous, self._current)


def _pick_body(bodies: tuple[Frame, ...]) -> Frame:
    """The body to follow when none is: the most joints tracked, then the nearest."""
    return max(bodies, key=lambda b: (int(np.sum(b.tracking == Tracking.TRACKED)),
                                      -float(b.positions[Joint.SpineBase, 2])))


class Receiver:
    """Subscribes to ``poppy-coach/<site>/<robot>/skeleton`` and follows the host's
    liveliness; ``on_frame(frame, wire_frame)`` gets the ``Frame`` of the followed body in
    every usable wire frame, and that wire frame (sequence number, send time).

    ``on_host_lost()`` / ``on_host_back()``: the host's token went away / appeared (the
    first appearance included); ``on_stall(seconds)``: no frame for ``stall_after`` while
    the host is alive (once per stall); ``on_gap(missing)``: frames missing before this one.
    """

    def __init__(self, link: LinkConfig, on_frame: Callable[[Frame, WireFrame], object],
                 on_host_lost: Callable[[], object] | None = None,
                 on_host_back: Callable[[], object] | None = None,
                 on_stall: Callable[[float], object] | None = None, *,
                 on_gap: Callable[[int], object] | None = None,
                 settings: ReceiverSettings = ReceiverSettings()):
        self.link = link
        self.settings = settings
        self.key = skeleton_key(link.site, link.robot)
        self._token_pattern = host_token_pattern(link.site, link.robot)
        self._on_frame, self._on_gap = on_frame, on_gap
        self._on_host_lost, self._on_host_back = on_host_lost, on_host_back
        self._on_stall = on_stall
        self._stats = ReceiverStats()
        # Three threads count and another may read: a Counter copied while a thread adds a
        # new reason would fail ("dictionary changed size"), so the Counters take a lock.
        self._stats_lock = threading.Lock()
        self._session: zenoh.Session | None = None
        self._threads: list[threading.Thread] = []
        self._closing = threading.Event()
        self._hosts: set[str] = set()
        self._hosts_lock = threading.Lock()
        self._new_stream = False  # set when a host (re)appears: its sequence starts afresh
        self._last_seq: int | None = None
        self._strays_in_a_row = 0  # frames outside the sequence's window, in a row
        self._delay_floor = _DelayFloor(settings.delay_window)
        self._pace = None if settings.max_pace is None else _Pace(settings.max_pace,
                                                                   settings.pace_burst)
        self._late_in_a_row = 0
        self._body_id: int | None = None
        self._body_seen = 0.0
        self._last_activity = time.monotonic()
        self._stalled = False
        self._warned: set[str] = set()

    # -- public ---------------------------------------------------------------------------

    def start(self) -> "Receiver":
        """Open the zenoh session and start receiving."""
        self._session = open_session(self.link)
        self._last_activity = time.monotonic()
        try:
            self._session.liveliness().declare_subscriber(self._token_pattern, self._on_token,
                                                          history=True)
            subscriber = self._session.declare_subscriber(
                self.key, zenoh.handlers.RingChannel(self.settings.ring_size))
        except BaseException:  # no __exit__ follows a failed __enter__: close it here
            self._session.close()
            self._session = None
            raise
        self._threads = [threading.Thread(target=self._consume, args=(subscriber,),
                                          name="link-receiver", daemon=True),
                         threading.Thread(target=self._watch, name="link-watchdog",
                                          daemon=True)]
        for thread in self._threads:
            thread.start()
        log.info("receiver: listening on %s", self.key)
        return self

    def close(self) -> None:
        """Stop the threads and close the session (no callback runs after this returns)."""
        self._closing.set()
        if self._session is not None:
            self._session.close()  # ends the consumer's blocking recv()
        for thread in self._threads:
            thread.join()
        if self._threads:
            log.info("receiver: closed; since start: %s", self.stats.summary())
        self._threads = []
        self._session = None

    def __enter__(self) -> "Receiver":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def stats(self) -> ReceiverStats:
        """A snapshot of the counts."""
        with self._stats_lock:
            return self._stats.copy()

    @property
    def session(self) -> zenoh.Session | None:
        """The receiver's zenoh session, open between start() and close(): other parts of
        the process may declare on it (one session listens on link.listen once); close()
        closes it with everything declared on it."""
        return self._session

    @property
    def host_alive(self) -> bool:
        with self._hosts_lock:
            return bool(self._hosts)

    @property
    def body_id(self) -> int | None:
        """The id of the body followed, None before the first one."""
        return self._body_id

    # -- threads --------------------------------------------------------------------------

    def _consume(self, subscriber: zenoh.Subscriber) -> None:
        while True:
            try:
                sample = subscriber.recv()
            except zenoh.ZError:  # the session was closed
                return
            try:
                self._handle(sample.payload.to_bytes())
            except Exception:  # a bug must not silence the link; it is logged and counted
                self._count_callback_error()
                log.exception("receiver: frame handling failed")

    def _handle(self, data: bytes) -> None:
        now = time.time()
        stats = self._stats
        stats.received += 1
        try:
            frame = decode(data, source=self.key)
        except FrameError as e:
            self._drop("malformed", e)
            return
        if self._new_stream:
            self._new_stream = False
            self._restart_stream()
        if self._last_seq is not None:
            if frame.seq == self._last_seq:
                return self._drop("duplicate")
            stray = self._stray(frame.seq)
            if stray:
                self._strays_in_a_row += 1
                if self._strays_in_a_row < self.settings.rebase_after:
                    return self._drop(stray)
                # One stray number (a bit flip, a peer's frame) is dropped; this many in a
                # row is the host's own numbering that restarted: follow it.
                log.warning("receiver: sequence restarted at %d (was %d); re-based",
                            frame.seq, self._last_seq)
                stats.rebased += 1
                self._restart_stream()
            else:
                missing = frame.seq - self._last_seq - 1
                if missing:
                    stats.lost += missing
                    stats.gaps += 1
                    log.debug("receiver: %d frames missing before seq %d", missing, frame.seq)
                    self._call(self._on_gap, missing)
        self._strays_in_a_row = 0
        self._last_seq = frame.seq
        self._last_activity = time.monotonic()
        if self._stalled:
            self._stalled = False
            log.info("receiver: frames flow again")
        delay = now - frame.send_time
        if delay - self._delay_floor.update(delay, self._last_activity) > self.settings.max_delay:
            self._late_in_a_row += 1
            if self._late_in_a_row < self.settings.rebase_after:
                return self._drop("too_late")
            # A steady delay is the link's (or a clock stepped): coach on it, don't drop all.
            log.warning("receiver: frames steadily %.2f s later than before; re-based", delay)
            self._delay_floor.reset()
            self._delay_floor.update(delay, self._last_activity)
        self._late_in_a_row = 0
        if self._pace is not None:
            unpaced = self._pace.check(frame.capture_time, self._last_activity)
            if unpaced:
                return self._drop(unpaced)
        body = self._follow(frame)
        if body is None:
            return self._drop("no_body")
        stats.delivered += 1
        self._call(self._on_frame, body, frame)

    def _stray(self, seq: int) -> str | None:
        """Why ``seq`` is outside the window after the last one (None when inside)."""
        if seq < self._last_seq:
            return "out_of_order"
        if seq - self._last_seq > self.settings.max_gap:
            return "seq_jump"
        return None

    def _restart_stream(self) -> None:
        """A new numbering (a host appeared, or its sequence restarted): checks start afresh."""
        self._last_seq = None
        self._strays_in_a_row = 0
        self._delay_floor.reset()
        if self._pace is not None:
            self._pace.reset()

    def _follow(self, frame: WireFrame) -> Frame | None:
        now = self._last_activity
        for body in frame.bodies:
            if body.body_id == self._body_id:
                self._body_seen = now
                return body
        if not frame.bodies or (self._body_id is not None
                                and now - self._body_seen < self.settings.switch_body_after):
            return None
        body = _pick_body(frame.bodies)
        log.info("receiver: following body %d (was %s)", body.body_id, self._body_id)
        self._body_id, self._body_seen = body.body_id, now
        return body

    def _watch(self) -> None:
        period = min(0.1, self.settings.stall_after / 4)
        logged, logged_at = self.stats, time.monotonic()
        wait = period
        while not self._closing.wait(wait):
            if time.monotonic() - logged_at >= self.settings.log_every:
                now = self.stats
                if now != logged:  # drops are never silent: a line each period they change
                    log.info("receiver: in the last %g s: %s", self.settings.log_every,
                             now.since(logged).summary())
                logged, logged_at = now, time.monotonic()
            idle = time.monotonic() - self._last_activity
            if self.host_alive and not self._stalled and idle > self.settings.stall_after:
                self._stalled = True
                self._stats.stalls += 1
                log.warning("receiver: no frame for %.1f s while the host is alive", idle)
                self._call(self._on_stall, idle)
            # While frames flow, sleep until a stall could first be declared (stall_after
            # after the last frame) or the counts are due: about once a second rather than
            # ten times, each a chance to take the GIL from the consumer thread mid-frame.
            # Without frames (a stall, no host) poll every ``period`` for their return.
            wait = max(period, min(self.settings.stall_after - idle,
                                   logged_at + self.settings.log_every - time.monotonic()))

    def _on_token(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        with self._hosts_lock:
            had = bool(self._hosts)
            arrived = sample.kind == zenoh.SampleKind.PUT and key not in self._hosts
            if sample.kind == zenoh.SampleKind.PUT:
                self._hosts.add(key)
            else:
                self._hosts.discard(key)
            has = bool(self._hosts)
        if self._closing.is_set():
            return
        if arrived:
            # A new host process numbers its frames from 0, even while a frozen one's token
            # still waits for its lease to run out.
            self._new_stream = True
            self._last_activity = time.monotonic()  # a stall counts from the host's arrival
        if had == has:
            return
        if has:
            log.info("receiver: host %s present", key)
            self._call(self._on_host_back)
        else:
            log.warning("receiver: host %s gone", key)
            self._stats.host_losses += 1
            self._call(self._on_host_lost)

    # -- helpers --------------------------------------------------------------------------

    def _drop(self, reason: str, error: FrameError | None = None) -> None:
        with self._stats_lock:
            self._stats.dropped[reason] += 1
            if error is not None:
                self._stats.malformed[error.reason] += 1
        what = f"{reason}:{error.reason}" if error else reason
        if what not in self._warned:  # the first of each kind is worth a line; then count
            self._warned.add(what)
            log.warning("receiver: frame dropped (%s)%s", what, f": {error}" if error else "")

    def _call(self, callback: Callable | None, *args: object) -> None:
        if callback is None:
            return
        try:
            callback(*args)
        except Exception:  # exceptions in callbacks must not kill the receiver's threads
            self._count_callback_error()
            log.exception("receiver: callback %s failed", getattr(callback, "__name__", callback))

    def _count_callback_error(self) -> None:
        with self._stats_lock:  # callbacks fail on any of the threads
            self._stats.callback_errors += 1
