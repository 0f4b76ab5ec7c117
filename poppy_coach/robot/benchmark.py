"""Replay fidelity: how closely the robot's present positions follow a move being played.

Samples the present positions from a separate thread while a move plays, then compares
them with the move (clipped to the limits, as sent) at every sample time: the lag that
best lines them up, and the position errors without and with that lag.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from poppy_coach.robot.moves import Move
from poppy_coach.robot.player import MovePlayer
from poppy_coach.robot.robot import Robot


def replay_fidelity(robot: Robot, move: Move, speed: float = 1.0,
                    sample_rate: float = 250.0) -> dict[str, float]:
    """Play ``move`` on ``robot`` and return figures (degrees, milliseconds)."""
    motors = [m for m in move.motors if m in robot.limits]
    times: list[float] = []
    rows: list[list[float]] = []
    halt = threading.Event()

    def sample() -> None:
        while not halt.is_set():
            pos = robot.positions(motors)
            times.append(time.monotonic())
            rows.append([pos[m] for m in motors])
            time.sleep(1.0 / sample_rate)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    handle = MovePlayer(robot).play(move, speed)
    handle.wait()
    time.sleep(0.1)
    halt.set()
    sampler.join()
    start = dict(handle.segments)["move"]
    t, measured = np.array(times), np.array(rows)
    expected = np.array([[robot.clip({m: v})[m] for m, v in zip(move.motors, row)
                          if m in robot.limits] for row in move.positions])
    when = start + move.times / speed

    def errors(shift: float) -> np.ndarray:
        got = np.column_stack([np.interp(when + shift, t, measured[:, j])
                               for j in range(len(motors))])
        return np.abs(got - expected).max(axis=1)

    shifts = np.linspace(0.0, 0.1, 101)
    lag = float(shifts[int(np.argmin([errors(s).max() for s in shifts]))])
    raw, aligned = errors(0.0), errors(lag)
    return {"samples": float(len(move.times)), "duration_s": move.duration / speed,
            "lag_ms": lag * 1000, "error_median_deg": float(np.median(raw)),
            "error_p99_deg": float(np.percentile(raw, 99)),
            "aligned_error_median_deg": float(np.median(aligned)),
            "aligned_error_p99_deg": float(np.percentile(aligned, 99)),
            "aligned_error_max_deg": float(aligned.max())}
