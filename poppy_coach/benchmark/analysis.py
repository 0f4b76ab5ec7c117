"""Learning and offline assessment, in this process (``poppy-coach benchmark``).

- learn one exercise from its indexed recordings, twice: the first fit of a process pays
  one-off costs (importing scikit-learn for the classifier), the second does not;
- assess every recording, read + assess and assess alone, several passes (after one
  warm-up assessment), and the peak allocations of one assessment;
- learn scaling: the time of ``ExerciseModel.fit`` on 5, 10, 20, 50 correct demonstrations
  of UI-PRMD movement m07 (different people: demos taken in turn from each subject, whose
  names the fit is given).
"""

from __future__ import annotations

import csv
import sys
import time
import tracemalloc
from dataclasses import dataclass, field
from pathlib import Path

from poppy_coach.benchmark.stats import Spread, peak_rss_mb
from poppy_coach.errors import InputError
from poppy_coach.paths import SHARED_DATA_DIR

UIPRMD = SHARED_DATA_DIR / "uiprmd"
UIPRMD_FRAME_RATE = 30.0  # the data README: about 30 Hz
SCALING_DEMOS = (5, 10, 20, 50)


@dataclass
class LearnAssessReport:
    exercise: str
    n_correct: int
    n_errors: int
    components: int
    first_fit_s: float
    first_fit_cpu_s: float  # its CPU seconds: comparable across loads, unlike the wall time
    second_fit_s: float
    second_fit_cpu_s: float  # CPU seconds of this thread: about the wall time on a quiet machine
    sklearn_was_imported: bool  # before the first fit (then it paid no import)
    read_assess_ms: Spread
    assess_ms: Spread
    assess_cpu_ms: Spread  # this thread's CPU time per assess
    frames: float
    peak_alloc_mib: float
    peak_rss_mib: float

    def lines(self) -> list[str]:
        note = "" if not self.sklearn_was_imported else " (scikit-learn already imported)"
        return [
            f"learn {self.exercise}: first fit in this process {self.first_fit_s:.2f} s, CPU "
            f"{self.first_fit_cpu_s:.2f} s{note}; "
            f"second {self.second_fit_s:.2f} s, CPU {self.second_fit_cpu_s:.2f} s "
            f"({self.n_correct} correct, {self.n_errors} erroneous recordings; "
            f"{self.components} components)",
            f"read + assess: {self.read_assess_ms.n} runs over recordings of {self.frames:.0f} "
            f"frames on average: {self.read_assess_ms.text('ms', 1)}",
            f"assess: {self.assess_ms.text('ms', 1)}; CPU {self.assess_cpu_ms.text('ms', 1)}",
            f"memory: peak allocations during one assess {self.peak_alloc_mib:.1f} MiB; "
            f"process peak RSS {self.peak_rss_mib:.0f} MiB",
        ]

    def to_json(self) -> dict:
        return {"exercise": self.exercise, "correct": self.n_correct, "errors": self.n_errors,
                "components": self.components, "first_fit_s": self.first_fit_s,
                "first_fit_cpu_s": self.first_fit_cpu_s,
                "second_fit_s": self.second_fit_s, "second_fit_cpu_s": self.second_fit_cpu_s,
                "sklearn_was_imported": self.sklearn_was_imported,
                "read_assess_ms": self.read_assess_ms.to_json(),
                "assess_ms": self.assess_ms.to_json(),
                "assess_cpu_ms": self.assess_cpu_ms.to_json(), "frames": self.frames,
                "peak_alloc_mib": self.peak_alloc_mib, "peak_rss_mib": self.peak_rss_mib}


def learn_and_assess(items: list[tuple[dict, object]], exercise: str,
                     repeat: int = 5) -> LearnAssessReport:
    """``items``: (index row, recording) of one exercise, as ``cli.options.read_rows`` reads
    them."""
    from poppy_coach.analysis.assessment import assess
    from poppy_coach.analysis.model import ExerciseModel
    from poppy_coach.recordings import read_recording

    correct = [rec for r, rec in items if r["label"] == "correct"]
    errors = [(rec, r["error"], r["body_part"]) for r, rec in items if r["label"] == "error"]
    imported = "sklearn" in sys.modules
    fits = []
    for _ in range(2):
        started, cpu = time.perf_counter(), time.thread_time()
        model = ExerciseModel.fit(exercise, correct, errors)
        fits.append((time.perf_counter() - started, time.thread_time() - cpu))
    recordings = [rec for _, rec in items]
    paths = [r["file"] for r, _ in items]
    assess(model, recordings[0])  # warm-up: the marginals' precision factors are cached
    whole, alone, cpu = [], [], []
    for _ in range(repeat):
        for path in paths:
            started = time.perf_counter()
            rec = read_recording(path)
            read, read_cpu = time.perf_counter(), time.thread_time()
            assess(model, rec)
            done = time.perf_counter()
            cpu.append(time.thread_time() - read_cpu)
            whole.append(done - started)
            alone.append(done - read)
    tracemalloc.start()
    assess(model, recordings[0])
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    frames = sum(r.n_frames for r in recordings) / len(recordings)
    return LearnAssessReport(exercise, len(correct), len(errors), model.gmm.n_components_,
                             fits[0][0], fits[0][1], fits[1][0], fits[1][1], imported,
                             Spread.of(whole, 1e3), Spread.of(alone, 1e3), Spread.of(cpu, 1e3),
                             frames, peak / 2**20, peak_rss_mb())


@dataclass
class ScalingReport:
    movement: str
    seconds: dict[int, float] = field(default_factory=dict)  # demos -> learn seconds
    frames: dict[int, int] = field(default_factory=dict)  # demos -> frames learned from
    skipped: str | None = None

    def lines(self) -> list[str]:
        if self.skipped:
            return [f"learn scaling: skipped ({self.skipped})"]
        return [f"learn scaling, UI-PRMD {self.movement} correct demos (ExerciseModel.fit):"] + [
            f"  {n:3d} demos ({self.frames[n]} frames): {s:.1f} s"
            for n, s in self.seconds.items()]

    def to_json(self) -> dict:
        if self.skipped:
            return {"skipped": self.skipped}
        return {"movement": self.movement,
                "seconds": {str(n): s for n, s in self.seconds.items()},
                "frames": {str(n): f for n, f in self.frames.items()}}


def scaling_demos(data: Path = UIPRMD, movement: str = "m07") -> list[tuple[Path, str]]:
    """(file, subject) of the correct repetitions of ``movement``, one from each subject in
    turn (s01 e01, s02 e01, ..., s01 e02, ...), so that any first n are as many people as
    possible."""
    index = data / "index.csv"
    try:
        with open(index, newline="", encoding="utf-8") as f:
            rows = [r for r in csv.DictReader(f)
                    if r.get("exercise") == movement and r.get("label") == "correct"]
    except FileNotFoundError:
        raise InputError(index, "no such file") from None
    by_subject: dict[str, list[Path]] = {}
    for r in rows:
        by_subject.setdefault(r["subject"], []).append(data / r["file"])
    turns = max((len(v) for v in by_subject.values()), default=0)
    return [(files[i], subject) for i in range(turns)
            for subject, files in sorted(by_subject.items()) if i < len(files)]


def learn_scaling(counts: tuple[int, ...] = SCALING_DEMOS, data: Path = UIPRMD,
                  movement: str = "m07") -> ScalingReport:
    """Learn time for each count of demos; skipped (with the reason) without the data or
    with fewer demos than asked."""
    from poppy_coach.analysis.model import ExerciseModel
    from poppy_coach.recordings.keraal import read_keraal

    report = ScalingReport(movement)
    if not (data / "index.csv").is_file():
        report.skipped = f"no UI-PRMD data in {data}"
        return report
    files = scaling_demos(data, movement)[:max(counts)]
    if len(files) < max(counts):
        report.skipped = f"{len(files)} correct {movement} demos in {data}, {max(counts)} asked"
        return report
    demos = [read_keraal(path, frame_rate=UIPRMD_FRAME_RATE) for path, _ in files]
    subjects = [subject for _, subject in files]
    for n in counts:
        started = time.perf_counter()
        # With the subjects, as learning from several people does (calibration folds by
        # subject).
        ExerciseModel.fit(movement, demos[:n], subjects=subjects[:n])
        report.seconds[n] = time.perf_counter() - started
        report.frames[n] = sum(d.n_frames for d in demos[:n])
    return report
