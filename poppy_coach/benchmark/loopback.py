"""The one zenoh latency harness: a ``poppy-coach host`` process replays a recording over
tcp/127.0.0.1 to a ``link.Receiver`` in this process, whose consumer thread runs ``work`` on
each frame; the latency of a frame is its host's publish (``send_time``) to ``work``'s return.

``poppy-coach link-benchmark`` runs it with no work (publish -> on_frame), ``live-benchmark
--zenoh`` with the live assessor (publish -> assessor done).
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from poppy_coach.benchmark.stats import peak_rss_mb, rss_mb
from poppy_coach.link.credentials import create_credentials, robot_link_settings
from poppy_coach.link.receiver import Receiver, ReceiverStats
from poppy_coach.link.wire import WireFrame
from poppy_coach.link.zenoh_session import free_tcp_port, loopback_link
from poppy_coach.skeleton.frame import Frame


@contextmanager
def replay_host(path: str | Path, *, rate: float, frame_rate: float, port: int,
                site: str, config: Path | None = None) -> Iterator[subprocess.Popen]:
    """A ``poppy-coach host`` process replaying ``path`` (recorded at ``frame_rate``) in a
    loop at ``rate`` frames per second to tcp/127.0.0.1:``port``, once a receiver listens;
    terminated on leaving the block. ``config``: the host's configuration (a credentials
    bundle's: then it connects over tls/)."""
    scheme, options = ("tcp", []) if config is None else ("tls", ["--config", str(config)])
    host = subprocess.Popen(
        [sys.executable, "-m", "poppy_coach.cli", "host", str(path), "--loop",
         "--speed", str(rate / frame_rate), "--wait", "10", "--site", site,
         "--connect", f"{scheme}/127.0.0.1:{port}", *options],
        stdout=subprocess.DEVNULL)
    try:
        yield host
    finally:
        host.terminate()
        try:
            host.wait(10)
        except subprocess.TimeoutExpired:
            host.kill()
            host.wait()


@dataclass
class LoopbackRun:
    rate: float
    latencies: np.ndarray  # seconds, publish -> work returned, every frame
    flagged: np.ndarray  # bool per frame: work returned something true (e.g. events)
    stats: ReceiverStats
    rss_before_mb: float  # this process before the zenoh session opened
    rss_max_mb: float  # this process's peak


def loopback_run(recording: str | Path, *, frame_rate: float, rate: float = 30.0,
                 seconds: float = 20.0, site: str = "benchmark",
                 work: Callable[[Frame, int], object] | None = None,
                 secure_dir: Path | None = None) -> LoopbackRun:
    """Replay ``recording`` (recorded at ``frame_rate``) at ``rate`` fps until
    ``rate * seconds`` frames arrived; ``work(frame, n)`` runs on the n-th (from 0).
    ``secure_dir``: fresh credentials made there, and the link of an installed robot
    (mutual TLS, passwords, access control) instead of plain tcp/.
    Raises RuntimeError when too few frames arrive in twice the time (+15 s)."""
    rss_before = rss_mb()
    latencies: list[float] = []
    flagged: list[bool] = []
    n_frames = int(rate * seconds)
    done = threading.Event()

    def on_frame(frame: Frame, wire_frame: WireFrame) -> None:
        result = work(frame, len(latencies)) if work is not None else None
        latencies.append(time.time() - wire_frame.send_time)
        flagged.append(bool(result))
        if len(latencies) >= n_frames:
            done.set()

    port = free_tcp_port()
    link = loopback_link(port, listen=True, site=site)
    host_config = None
    if secure_dir is not None:
        credentials = create_credentials(secure_dir, names=["127.0.0.1"], site=link.site,
                                         port=port)
        settings = robot_link_settings(credentials, port=port)
        settings["listen"] = [f"tls/127.0.0.1:{port}"]  # loopback only
        link = dataclasses.replace(link, **settings)
        host_config = credentials.clients["host"] / "config.toml"
    with Receiver(link, on_frame) as receiver:
        with replay_host(recording, rate=rate, frame_rate=frame_rate, port=port,
                         site=link.site, config=host_config):
            finished = done.wait(seconds * 2 + 15)
        stats = receiver.stats
    if not finished:
        raise RuntimeError(f"only {len(latencies)} of {n_frames} frames arrived")
    return LoopbackRun(rate, np.array(latencies), np.array(flagged, dtype=bool), stats,
                       rss_before, peak_rss_mb())
