"""Shared helpers of the robot tests: a dummy robot, hands that move it, a position sampler."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numpy as np

from poppy_coach.robot.simulated_hand import place


class Hands(threading.Thread):
    """Drives dummy motors along ``trajectory(t) -> {motor: degrees}`` (t from start)."""

    def __init__(self, robot, trajectory: Callable[[float], dict[str, float]],
                 duration: float, rate: float = 200.0):
        super().__init__(daemon=True)
        self.robot, self.trajectory, self.duration, self.rate = robot, trajectory, duration, rate
        self.t0 = 0.0
        self._halt = threading.Event()

    def run(self) -> None:
        self.t0 = time.monotonic()
        while (t := time.monotonic() - self.t0) < self.duration and not self._halt.is_set():
            for motor, value in self.trajectory(t).items():
                place(self.robot, motor, value)
            time.sleep(1.0 / self.rate)

    def stop(self) -> None:
        self._halt.set()
        self.join()


class Sampler(threading.Thread):
    """Records (monotonic time, present positions) of some motors until stopped."""

    def __init__(self, robot, motors: list[str], rate: float = 250.0):
        super().__init__(daemon=True)
        self.robot, self.motors, self.rate = robot, motors, rate
        self.times: list[float] = []
        self.rows: list[list[float]] = []
        self._halt = threading.Event()

    def run(self) -> None:
        while not self._halt.is_set():
            pos = self.robot.positions(self.motors)
            self.times.append(time.monotonic())
            self.rows.append([pos[m] for m in self.motors])
            time.sleep(1.0 / self.rate)

    def finish(self) -> tuple[np.ndarray, np.ndarray]:
        self._halt.set()
        self.join()
        return np.array(self.times), np.array(self.rows)


def smooth_step(t: float, start: float, length: float) -> float:
    """0 before ``start``, 1 after ``start + length``, a half cosine between."""
    x = min(max((t - start) / length, 0.0), 1.0)
    return (1.0 - np.cos(np.pi * x)) / 2.0


def best_shift_error(times: np.ndarray, expected: np.ndarray, measured_t: np.ndarray,
                     measured: np.ndarray, max_shift: float) -> tuple[float, float]:
    """(shift, max abs error): the shift in [-max_shift, max_shift] that best lines the
    measured samples up with the expected ones, and the worst error left at any sample."""
    best = (0.0, np.inf)
    for shift in np.linspace(-max_shift, max_shift, 81):
        got = np.column_stack([np.interp(times + shift, measured_t, measured[:, j])
                               for j in range(measured.shape[1])])
        err = float(np.max(np.abs(got - expected)))
        if err < best[1]:
            best = (float(shift), err)
    return best
