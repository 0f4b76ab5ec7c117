"""Benchmarks of the live assessor (``poppy-coach live-benchmark``).

1. Per-frame cost: recordings of the model's exercise streamed back to back (with rest
   between), several times over, through one LiveAssessor in this process; the wall time of
   each ``push`` (median, p99, max), frames per second on one core, memory.
2. End to end over zenoh on loopback: a ``poppy-coach host`` process replays a recording at
   a given rate to a ``link.Receiver`` in this process, whose consumer thread feeds the
   assessor; latency from the host's publish (the frame's send_time) to the assessor's
   return with the frame's events, for every frame and for the frames that gave an event.

Composition of analysis and link, so it sits above both layers; numbers are printed by the
command, never asserted by tests.
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from poppy_coach.analysis.live import LiveAssessor, RepetitionEnded
from poppy_coach.analysis.model import ExerciseModel
from poppy_coach.analysis.skeleton import Recording
from poppy_coach.measure import peak_rss_mb, rss_mb, spread


def one_core() -> str:
    """Pin this process to one CPU (so "frames per second on one core" means that)."""
    try:
        cpu = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpu})
        return f"pinned to CPU {cpu}"
    except (AttributeError, OSError):
        return "not pinned (no sched_setaffinity here)"


@dataclass
class FrameCostReport:
    costs: np.ndarray  # wall seconds per push
    cpu: np.ndarray  # CPU seconds of this thread per push (what the push costs, whatever
    #                  else the machine runs)
    repetitions: int
    expected: int
    rss_before_mb: float
    rss_after_mb: float
    assessor_kb: float
    pinning: str

    def lines(self) -> list[str]:
        us, cpu = self.costs * 1e6, self.cpu * 1e6
        return [
            f"frames: {len(us)} ({self.pinning}); repetitions found {self.repetitions} "
            f"of {self.expected} streamed",
            f"push CPU time: {spread(cpu, 'us', 0)}; {len(cpu) / self.cpu.sum():.0f} frames/s "
            f"on one core",
            f"push wall time: {spread(us, 'us', 0)} (includes waiting for the CPU on a shared "
            f"machine)",
            f"memory: process RSS {self.rss_before_mb:.1f} MB -> {self.rss_after_mb:.1f} MB; "
            f"assessor's arrays {self.assessor_kb:.0f} kB (fixed, whatever the stream length)",
        ]


def frame_cost(model: ExerciseModel, recordings: list[Recording], passes: int = 3,
               rest_seconds: float = 2.0, pin: bool = False) -> FrameCostReport:
    pinning = one_core() if pin else "one thread, not pinned"
    before = rss_mb()
    assessor = LiveAssessor(model)
    costs, cpu, reps, t = [], [], 0, 0.0
    for _ in range(passes):
        for rec in recordings:
            dt = 1.0 / rec.frame_rate
            still = int(rest_seconds * rec.frame_rate)
            frames = [(rec.timestamps[i], rec.positions[i], rec.orientations[i], rec.tracking[i])
                      for i in range(rec.n_frames)]
            frames += [(rec.duration + dt * (k + 1), rec.positions[-1], rec.orientations[-1],
                        rec.tracking[-1]) for k in range(still)]
            for ts, p, q, s in frames:
                start, start_cpu = time.perf_counter(), time.thread_time()
                events = assessor.push(t + ts, p, q, s)
                cpu.append(time.thread_time() - start_cpu)
                costs.append(time.perf_counter() - start)
                reps += sum(isinstance(e, RepetitionEnded) for e in events)
            t += rec.duration + dt * (still + 1)
    arrays = sum(v.nbytes for v in vars(assessor).values() if isinstance(v, np.ndarray))
    return FrameCostReport(np.array(costs), np.array(cpu), reps, passes * len(recordings),
                           before, rss_mb(), arrays / 1024, pinning)


@dataclass
class EndToEndReport:
    rate: float
    latencies: np.ndarray  # seconds, publish -> push returned, every frame
    event_latencies: np.ndarray  # the same, frames that gave at least one event
    received: int
    dropped: dict
    repetitions: int
    rss_before_mb: float
    rss_max_mb: float

    def lines(self) -> list[str]:
        ms, ev = self.latencies * 1e3, self.event_latencies * 1e3
        out = [f"zenoh loopback, host process at {self.rate:g} fps: {self.received} frames "
               f"received, dropped {self.dropped or 'none'}, {self.repetitions} repetitions",
               f"publish -> assessor done, every frame: {spread(ms, 'ms', 2)}"]
        if len(ev):
            out.append(f"publish -> event, {len(ev)} frames with events: "
                       f"{spread(ev, 'ms', 2)}")
        out.append(f"receiving process: RSS {self.rss_before_mb:.1f} MB before the session, "
                   f"max {self.rss_max_mb:.1f} MB")
        return out


def end_to_end(model: ExerciseModel, recording_path: Path, rate: float = 30.0,
               seconds: float = 20.0) -> EndToEndReport:
    """The host replays ``recording_path`` in a loop at ``rate`` frames per second."""
    from poppy_coach.link.benchmark import replay_host
    from poppy_coach.link.receiver import Receiver
    from poppy_coach.link.zenoh_session import free_tcp_port, loopback_link
    from poppy_coach.recordings import read_recording

    native_rate = read_recording(recording_path).frame_rate
    before = rss_mb()
    assessor = LiveAssessor(model, frame_rate=rate)
    latencies, event_latencies = [], []
    reps = 0
    n_frames = int(rate * seconds)
    done = threading.Event()

    def on_frame(frame) -> None:
        nonlocal reps
        # Stream time from the frame count at the nominal rate: a looping replay restarts
        # the capture clock.
        t = len(latencies) / rate
        events = assessor.push(t, frame.positions, frame.orientations, frame.tracking)
        latency = time.time() - frame.send_time
        latencies.append(latency)
        if events:
            event_latencies.append(latency)
            reps += sum(isinstance(e, RepetitionEnded) for e in events)
        if len(latencies) >= n_frames:
            done.set()

    port = free_tcp_port()
    link = loopback_link(port, listen=True, site="livebench")
    with Receiver(link, on_frame) as receiver:
        with replay_host(recording_path, rate=rate, frame_rate=native_rate, port=port,
                         site=link.site):
            finished = done.wait(seconds * 2 + 15)
        stats = receiver.stats
    if not finished:
        raise RuntimeError(f"only {len(latencies)} of {n_frames} frames arrived")
    return EndToEndReport(rate, np.array(latencies), np.array(event_latencies),
                          stats.received, dict(stats.dropped), reps, before,
                          peak_rss_mb())
