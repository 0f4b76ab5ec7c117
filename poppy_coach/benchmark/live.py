"""Benchmarks of the live assessor (``poppy-coach live-benchmark``).

1. Per-frame cost: recordings of the model's exercise streamed back to back (with rest
   between), several times over, through one LiveAssessor in this process; the wall time of
   each ``push`` (median, p99, max), frames per second on one core, memory.
2. End to end over zenoh on loopback (``loopback.loopback_run``): a ``poppy-coach host``
   process replays a recording at a given rate to a ``link.Receiver`` in this process, whose
   consumer thread feeds the assessor; latency from the host's publish (the frame's
   send_time) to the assessor's return with the frame's events, for every frame and for the
   frames that gave an event.

Composition of analysis and link, so it sits above both layers; numbers are printed by the
command, never asserted by tests.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from poppy_coach.analysis.live import LiveAssessor, RepetitionEnded
from poppy_coach.analysis.model import ExerciseModel
from poppy_coach.benchmark.stats import Spread, rss_mb
from poppy_coach.skeleton.recording import Recording

if TYPE_CHECKING:
    from poppy_coach.benchmark.loopback import LoopbackRun


@contextmanager
def one_core() -> Iterator[str]:
    """This thread pinned to one CPU in the block (so "frames per second on one core" means
    that), then back to its CPUs; yields what was done."""
    try:
        cpus = os.sched_getaffinity(0)
        os.sched_setaffinity(0, {min(cpus)})
    except (AttributeError, OSError):
        yield "not pinned (no sched_setaffinity here)"
        return
    try:
        yield f"pinned to CPU {min(cpus)}"
    finally:
        os.sched_setaffinity(0, cpus)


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
        return [
            f"frames: {len(self.costs)} ({self.pinning}); repetitions found {self.repetitions} "
            f"of {self.expected} streamed",
            f"push CPU time: {Spread.of(self.cpu, 1e6).text('us', 0)}; "
            f"{self.frames_per_second:.0f} frames/s on one core",
            f"push wall time: {Spread.of(self.costs, 1e6).text('us', 0)} (includes waiting for "
            f"the CPU on a shared machine)",
            f"memory: process RSS {self.rss_before_mb:.1f} MB -> {self.rss_after_mb:.1f} MB; "
            f"assessor's arrays {self.assessor_kb:.0f} kB (fixed, whatever the stream length)",
        ]

    @property
    def frames_per_second(self) -> float:
        return len(self.cpu) / self.cpu.sum()

    def to_json(self) -> dict:
        return {"frames": len(self.costs), "pinning": self.pinning,
                "repetitions": self.repetitions, "expected": self.expected,
                "cpu_us": Spread.of(self.cpu, 1e6).to_json(),
                "wall_us": Spread.of(self.costs, 1e6).to_json(),
                "frames_per_second": self.frames_per_second,
                "rss_mb": self.rss_after_mb, "assessor_kb": self.assessor_kb}


def frame_cost(model: ExerciseModel, recordings: list[Recording], passes: int = 3,
               rest_seconds: float = 2.0, pin: bool = False) -> FrameCostReport:
    if not pin:
        return _frame_cost(model, recordings, passes, rest_seconds, "one thread, not pinned")
    with one_core() as pinning:
        return _frame_cost(model, recordings, passes, rest_seconds, pinning)


def _frame_cost(model: ExerciseModel, recordings: list[Recording], passes: int,
                rest_seconds: float, pinning: str) -> FrameCostReport:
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
    # The stream ends, as a session does: the repetition in progress is scored (not timed).
    reps += sum(isinstance(e, RepetitionEnded) for e in assessor.finish())
    arrays = sum(v.nbytes for v in vars(assessor).values() if isinstance(v, np.ndarray))
    return FrameCostReport(np.array(costs), np.array(cpu), reps, passes * len(recordings),
                           before, rss_mb(), arrays / 1024, pinning)


@dataclass
class EndToEndReport:
    run: LoopbackRun  # flagged: the frames that gave at least one event
    repetitions: int
    rss_before_mb: float

    def lines(self) -> list[str]:
        run, stats = self.run, self.run.stats
        out = [f"zenoh loopback, host process at {run.rate:g} fps: {stats.received} frames "
               f"received, dropped {dict(stats.dropped) or 'none'}, {self.repetitions} "
               f"repetitions",
               f"publish -> assessor done, every frame: "
               f"{Spread.of(run.latencies, 1e3).text('ms', 2)}"]
        if run.flagged.any():
            # The frames that end a repetition carry its scoring (a few ms): at ~1.5 % of
            # the frames they make the p99 above; the others are the link and a plain push.
            out.append(f"publish -> event, {int(run.flagged.sum())} frames with events: "
                       f"{Spread.of(run.latencies[run.flagged], 1e3).text('ms', 2)}; "
                       f"the others: {Spread.of(run.latencies[~run.flagged], 1e3).text('ms', 2)}")
        out.append(f"receiving process: RSS {self.rss_before_mb:.1f} MB before the session, "
                   f"max {run.rss_max_mb:.1f} MB")
        return out

    def to_json(self) -> dict:
        run = self.run
        out = {"rate": run.rate, "received": run.stats.received,
               "dropped": dict(run.stats.dropped), "repetitions": self.repetitions,
               "latency_ms": Spread.of(run.latencies, 1e3).to_json(),
               "rss_max_mb": run.rss_max_mb}
        if run.flagged.any():
            out["event_latency_ms"] = Spread.of(run.latencies[run.flagged], 1e3).to_json()
            out["no_event_latency_ms"] = Spread.of(run.latencies[~run.flagged], 1e3).to_json()
        return out


def end_to_end(model: ExerciseModel, recording_path: Path, rate: float = 30.0,
               seconds: float = 20.0) -> EndToEndReport:
    """The host replays ``recording_path`` in a loop at ``rate`` frames per second."""
    from poppy_coach.benchmark.loopback import loopback_run
    from poppy_coach.recordings import read_recording

    native_rate = read_recording(recording_path).frame_rate
    before = rss_mb()
    assessor = LiveAssessor(model, frame_rate=rate)
    reps = 0

    def push(frame, n: int) -> bool:
        nonlocal reps
        # Stream time from the frame count at the nominal rate: a looping replay restarts
        # the capture clock.
        events = assessor.push(n / rate, frame.positions, frame.orientations, frame.tracking)
        reps += sum(isinstance(e, RepetitionEnded) for e in events)
        return bool(events)

    run = loopback_run(recording_path, frame_rate=native_rate, rate=rate, seconds=seconds,
                       site="livebench", work=push)
    return EndToEndReport(run, reps, before)
