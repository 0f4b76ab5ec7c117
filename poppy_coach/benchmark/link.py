"""The link benchmark (``poppy-coach link-benchmark``): the loopback harness with no work
(latency = the host's publish to ``on_frame``), and the wire codec's cost."""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from poppy_coach.benchmark.loopback import LoopbackRun, loopback_run
from poppy_coach.benchmark.stats import Spread
from poppy_coach.errors import InputError
from poppy_coach.link.receiver import ReceiverStats
from poppy_coach.link.wire import decode, encode
from poppy_coach.paths import SHARED_DATA_DIR
from poppy_coach.recordings import read_recording
from poppy_coach.skeleton.frame import Frame

DEFAULT_RECORDING = SHARED_DATA_DIR / "keraal" / "kinect" / "CTK" / "G3-CTK-C-0.txt"


@dataclass
class BenchmarkReport:
    run: LoopbackRun
    frame_bytes: int
    encode_us: float
    decode_us: float

    @property
    def stats(self) -> ReceiverStats:
        return self.run.stats

    @property
    def latency_ms(self) -> Spread:
        return Spread.of(self.run.latencies, 1e3)

    def lines(self) -> list[str]:
        s = self.stats
        return [
            f"frames: {s.received} received at {self.run.rate:g} fps, {s.delivered} delivered, "
            f"{s.lost} lost, dropped {dict(s.dropped) or 'none'}",
            f"latency publish -> on_frame: {self.latency_ms.text('ms', 3)}",
            f"frame: {self.frame_bytes} bytes, encode {self.encode_us:.1f} us, "
            f"decode {self.decode_us:.1f} us (median)",
            f"receiver process: max RSS {self.run.rss_max_mb:.1f} MB "
            f"({self.run.rss_before_mb:.1f} MB before the zenoh session opened)",
        ]

    def to_json(self) -> dict:
        s = self.run.stats
        return {"rate": self.run.rate, "received": s.received, "lost": s.lost,
                "dropped": dict(s.dropped), "latency_ms": self.latency_ms.to_json(),
                "frame_bytes": self.frame_bytes, "encode_us": self.encode_us,
                "decode_us": self.decode_us, "rss_max_mb": self.run.rss_max_mb}


def _codec_cost(body: Frame, repeats: int = 2000) -> tuple[int, float, float]:
    """(frame bytes, median encode us, median decode us) of a one-body frame, hot."""
    enc, dec = [], []
    for i in range(repeats):
        t0 = time.perf_counter()
        data = encode(i, 0.0, 0.0, [body])
        t1 = time.perf_counter()
        decode(data)
        dec.append(time.perf_counter() - t1)
        enc.append(t1 - t0)
    return len(data), float(np.median(enc) * 1e6), float(np.median(dec) * 1e6)


def run_benchmark(recording: str | Path | None = None, *, rate: float = 30.0,
                  seconds: float = 20.0, secure: bool = False) -> BenchmarkReport:
    """Replay ``recording`` (default: a KERAAL CTK file) at ``rate`` fps for ``seconds``;
    ``secure``: over the installed link (mutual TLS, passwords, access control)."""
    path = Path(recording) if recording else DEFAULT_RECORDING
    if not path.is_file():
        raise InputError(path, "recording not found (give one with --recording)")
    rec = read_recording(path)
    with tempfile.TemporaryDirectory(prefix="link-benchmark-") as scratch:
        run = loopback_run(path, frame_rate=rec.frame_rate, rate=rate, seconds=seconds,
                           secure_dir=Path(scratch) if secure else None)
    size, enc, dec = _codec_cost(Frame(0.0, rec.positions[0], rec.orientations[0],
                                       rec.tracking[0], body_id=1))
    return BenchmarkReport(run, size, enc, dec)
