"""Figures for the benchmark commands: the spread of timings, and memory."""

from __future__ import annotations

import resource

import numpy as np


def spread(values: np.ndarray, unit: str, decimals: int) -> str:
    """"median a unit, p99 b unit, max c unit" of a sample of timings."""
    v = np.asarray(values, dtype=float)
    return ", ".join(f"{name} {x:.{decimals}f} {unit}" for name, x in
                     (("median", np.median(v)), ("p99", np.percentile(v, 99)), ("max", v.max())))


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far, MiB (ru_maxrss is in KiB on Linux)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def rss_mb() -> float:
    """Resident memory of this process now (Linux /proc), else its peak so far, MiB."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return peak_rss_mb()
