#!/usr/bin/env python3
"""Can a background import hide the first fit's scikit-learn import? The measurement behind
docs/benchmarks.md's "first-fit penalty".

    OPENBLAS_NUM_THREADS=1 .venv/bin/python scripts/first_fit_background_import.py [RUNS]

Each run (default 3 rounds, the modes in turn) is a fresh interpreter that reads KERAAL CTK
(3 correct + 9 erroneous recordings, as ``poppy-coach benchmark``) and then fits its model
once, in one of three modes:

- ``inline``: as the code does it, the classifier's fit imports scipy.optimize and
  scikit-learn;
- ``overlap``: a daemon thread imports them, started as the fit starts (as a learn could,
  knowing it will train a classifier), to overlap the GMM fit;
- ``idle``: the thread's import is joined before the fit starts (a process with time to
  spare before it learns): the fit alone, and the import on its own.

It prints, per mode, the median of: the fit's wall time, the wall time from the start of
the fit (or of the import, idle) to the end of the fit, and the process's CPU time over the
same span (equal to that wall time when the two threads never run at once), and the peak
RSS of the process at the end.
"""

import importlib
import subprocess
import sys
import threading
import time

import numpy as np

MODES = ("inline", "overlap", "idle")
MODULES = ("scipy.optimize", "sklearn.svm")  # what ErrorClassifier.fit imports


def one_fit(mode: str) -> str:
    """In a fresh interpreter: "fit_s span_s cpu_s rss_mib"."""
    from poppy_coach.analysis.model import ExerciseModel
    from poppy_coach.benchmark.stats import peak_rss_mb
    from poppy_coach.cli.options import index_rows, read_rows
    from poppy_coach.paths import SHARED_DATA_DIR

    items = read_rows(index_rows(SHARED_DATA_DIR / "keraal" / "index.csv", ["CTK"]))["CTK"]
    correct = [rec for r, rec in items if r["label"] == "correct"]
    errors = [(rec, r["error"], r["body_part"]) for r, rec in items if r["label"] == "error"]
    warm = threading.Thread(target=lambda: [importlib.import_module(m) for m in MODULES],
                            daemon=True)
    started, cpu = time.perf_counter(), time.process_time()
    if mode != "inline":
        warm.start()
    if mode == "idle":
        warm.join()
    fit_started = time.perf_counter()
    ExerciseModel.fit("CTK", correct, errors)
    done = time.perf_counter()
    return (f"{done - fit_started:.3f} {done - started:.3f} {time.process_time() - cpu:.3f} "
            f"{peak_rss_mb():.0f}")


def main() -> None:
    runs = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    results: dict[str, list[list[float]]] = {m: [] for m in MODES}
    for _ in range(runs):
        for mode in MODES:
            out = subprocess.run([sys.executable, __file__, "--child", mode], check=True,
                                 capture_output=True, text=True).stdout
            results[mode].append([float(x) for x in out.split()])
    for mode, rows in results.items():
        fit, span, cpu, rss = np.median(np.array(rows), axis=0)
        print(f"{mode}: fit {fit:.2f} s; import + fit {span:.2f} s wall, {cpu:.2f} s CPU; "
              f"peak RSS {rss:.0f} MiB ({runs} runs)")


if __name__ == "__main__":
    if sys.argv[1:2] == ["--child"]:
        print(one_fit(sys.argv[2]))
    else:
        main()
