"""Finding repetitions in a continuous stream of poses.

Online (``RepetitionFinder``, one frame at a time, constant cost): a repetition starts when
the motion value rises above the model's threshold after rest, ``START_MARGIN`` frames
before that crossing (as the offline start detection does). It ends once the alignment to
the ideal movement has gone most of the way (``min_progress``) and either

- the patient rests (motion value under the threshold for ``rest_frames`` frames): the
  repetition ends at the last of them (rest-motion-rest, as in a KERAAL session); or
- the patient goes on without a pause (back-to-back repetitions, as in KIMORE): the pose
  comes back towards the ideal movement's final pose (a prominent minimum of its distance
  to it: ``leave_distance`` nearer than the farthest before, then ``leave_distance``
  farther again); the repetition ends at the frame nearest that pose, and the next one
  starts there.

"Gone most of the way" is the online alignment's progress or, when that lags, the progress
of the alignment the repetition would be scored with if it ended at that nearest frame (the
offline open-end DTW, asked only at such a return). The online alignment keeps a narrow
band and cannot skip a part of the ideal movement the patient leaves out (a shallower trunk
rotation never reaches the experts' held extreme), so on continuous movements it can stall
for a whole cycle; the offline alignment sees the cycle whole. Gating on progress is what
keeps a movement that passes its rest pose half-way (ELK: one arm, back to the middle, the
other arm) in one repetition: aligned, the first half reaches only the middle of the ideal.

Offline (``split_cycles``): cut a recording at the prominent minima of a 1-D phase signal
(e.g. the projection on the main direction of motion), for learning from recordings that
hold several repetitions with no model yet.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from poppy_coach.analysis.frame_geometry import WindowMean
from poppy_coach.analysis.manifold import ProductManifold
from poppy_coach.analysis.segmentation import START_MARGIN

_KARCHER_TOL = 1e-10  # squared step norm, as segmentation.motion_values
_KARCHER_STEPS = 20


class OnlineMotionValue:
    """segmentation.motion_values one frame at a time: the std of the geodesic distances of
    the last ``window`` poses to their Karcher mean.

    A ring buffer holds the window. The Karcher iteration starts where the batch version
    starts (the window's middle frame; ``karcher_mean`` for the first, shorter windows): the
    mean of quaternions far apart need not be unique, and the same start finds the same one.
    """

    def __init__(self, manifold: ProductManifold, window: int, dim: int):
        self.manifold = manifold
        self._fast = WindowMean(manifold)
        self.window = max(2, int(window))
        self._buffer = np.zeros((self.window, dim))
        self.reset()

    def reset(self) -> None:
        self._count = 0

    def push(self, pose: np.ndarray) -> float:
        """Add a pose; the motion value of the window ending with it."""
        self.add(pose)
        return self.value()

    def add(self, pose: np.ndarray) -> None:
        """Add a pose without computing the value (computed later by ``value`` if needed:
        it depends only on the window's poses)."""
        self._buffer[self._count % self.window] = pose
        self._count += 1

    def value(self) -> float:
        """The motion value of the window ending with the last pose added."""
        w = self.window
        n = self._count
        if n <= 1:
            return 0.0
        if n < w:  # only at the start of a stream: the general (slower) implementation
            poses = self._buffer[:n]
            return float(np.std(self.manifold.dist(poses, self.manifold.karcher_mean(poses))))
        poses = self._buffer
        _, distances = self._fast.mean_and_distances(poses, poses[(n - w + w // 2) % w],
                                                     _KARCHER_TOL, _KARCHER_STEPS)
        return _std(distances)


def _std(x: np.ndarray) -> float:
    """np.std of a 1-D array, by its own steps (mean, squared deviations, their mean) without
    its Python layers: the same value to the bit, at a fraction of the cost per frame."""
    deviations = x - np.add.reduce(x) / len(x)
    return float(np.sqrt(np.add.reduce(deviations * deviations) / len(x)))


@dataclass(frozen=True)
class RepetitionBoundary:
    """A repetition starts or ends at stream frame ``frame`` (``kind``: "start" | "end" |
    "abandon": the movement stopped or ran too long before reaching the end)."""

    kind: str
    frame: int


class RepetitionFinder:
    """Online start/end detection of repetitions; feed it every frame with ``push``.

    Args:
        threshold: motion value above which the patient is moving (the model's).
        start_margin: frames before the first crossing where a repetition starts.
        min_progress: fraction of the ideal movement the alignment must have reached before
            a repetition may end.
        rest_frames: still frames that end a repetition.
        leave_distance: how much nearer to the final pose (geodesic distance) than the
            farthest before, then farther again, the pose must come for a back-to-back end.
        max_frames: a repetition running longer is abandoned (the patient did something
            else).
    """

    def __init__(self, threshold: float, leave_distance: float, max_frames: int,
                 start_margin: int = START_MARGIN, min_progress: float = 0.85,
                 rest_frames: int = 10):
        self.threshold = float(threshold)
        self.leave_distance = float(leave_distance)
        self.max_frames = int(max_frames)
        self.start_margin = int(start_margin)
        self.min_progress = float(min_progress)
        self.rest_frames = int(rest_frames)
        self.reset()

    def reset(self, earliest: int = 0) -> None:
        """Forget the current repetition; wait for rest then motion again. No repetition
        starts before frame ``earliest`` (the frames before belong to what was forgotten)."""
        self.active = False
        self.start = -1
        self._earliest = earliest  # a new repetition cannot start before the last one's end
        self._still = 0
        self._was_moving = True  # a stream that starts in motion waits for rest first
        self._forget_return()

    def begin(self, frame: int) -> None:
        """Start a repetition at ``frame`` (used after a back-to-back end)."""
        self.active = True
        self.start = frame
        self._still = 0
        self._forget_return()

    def push(self, frame: int, motion: float | Callable[[], float], progress: float = 0.0,
             end_distance: float = np.inf,
             match_progress: Callable[[], float] | None = None,
             aligned_progress: Callable[[int], float] | None = None
             ) -> list[RepetitionBoundary]:
        """One frame: its index, its motion value (or a function computing it, called only
        when it matters: waiting for a start, or near the end of a repetition), and, while a
        repetition is active, the alignment's progress (0..1), the pose's distance to the
        ideal final pose and, optionally:

        - ``match_progress``: the progress of the ideal pose that best matches the current
          pose, ahead of the alignment (asked only when the patient has rested
          ``rest_frames`` near the final pose while the alignment lags: a poorly done
          movement loses the alignment, and resting in the final pose still ends it);
        - ``aligned_progress``: the progress the repetition's final alignment reaches if the
          repetition ends at a given frame (asked only when the pose has come back to the
          final pose and left it again while the alignment lags)."""
        value = motion if callable(motion) else (lambda: motion)
        if not self.active:
            moving = value() > self.threshold
            events = []
            if moving and not self._was_moving:
                start = max(self._earliest, frame - self.start_margin)
                self.begin(start)
                events.append(RepetitionBoundary("start", start))
            self._was_moving = moving
            return events
        if frame - self.start + 1 > self.max_frames:
            return self._close("abandon", frame)
        nearest = self._returned(frame, end_distance)
        if nearest is not None:
            if progress >= self.min_progress or (
                    aligned_progress is not None
                    and aligned_progress(nearest) >= self.min_progress):
                return self._back_to_back(nearest)
            # A pass near the final pose in the middle of the movement: wait for the next.
            self._forget_return(frame, end_distance)
        if progress < self.min_progress:
            # The alignment lags, but the patient rests near the final pose, and that pose
            # is where the ideal movement ends, not a posture of its middle.
            if end_distance >= self.leave_distance:
                self._still = 0
                return []
            self._still = 0 if value() > self.threshold else self._still + 1
            if (self._still >= self.rest_frames and match_progress is not None
                    and match_progress() >= self.min_progress):
                return self._close("end", frame)
            return []
        self._still = 0 if value() > self.threshold else self._still + 1
        if self._still >= self.rest_frames:
            return self._close("end", frame)
        return []

    def _returned(self, frame: int, end_distance: float) -> int | None:
        """Follow the pose's distance to the final pose; once it has come back
        (``leave_distance`` nearer than the farthest before) and left again
        (``leave_distance`` farther than its nearest), the frame of that nearest approach."""
        if (self._farthest - self._nearest >= self.leave_distance
                and end_distance >= self._nearest + self.leave_distance):
            return self._nearest_frame
        if end_distance > self._farthest:
            self._farthest, self._nearest, self._nearest_frame = (end_distance, end_distance,
                                                                  frame)
        elif end_distance < self._nearest:
            self._nearest, self._nearest_frame = end_distance, frame
        return None

    def _forget_return(self, frame: int = -1, end_distance: float = -np.inf) -> None:
        """Follow the distance to the final pose anew from ``frame``."""
        self._farthest = self._nearest = end_distance
        self._nearest_frame = frame

    def _back_to_back(self, end: int) -> list[RepetitionBoundary]:
        """End the repetition at frame ``end`` and start the next one right after it."""
        events = self._close("end", end)
        self.begin(end + 1)
        return events + [RepetitionBoundary("start", end + 1)]

    def finish(self, frame: int, progress: float,
               match_progress: Callable[[], float] | None = None) -> list[RepetitionBoundary]:
        """The stream ended at ``frame``: end the current repetition if its alignment (or
        the best match of the last pose, see ``push``) got far enough, else abandon it."""
        if not self.active:
            return []
        done = progress >= self.min_progress or (
            match_progress is not None and match_progress() >= self.min_progress)
        return self._close("end" if done else "abandon", frame)

    def _close(self, kind: str, frame: int) -> list[RepetitionBoundary]:
        self.active = False
        self._earliest = frame + 1
        self._was_moving = kind == "abandon"  # after giving up, wait for rest again
        return [RepetitionBoundary(kind, frame)]


def split_cycles(signal: np.ndarray, min_frames: int, prominence: float = 0.4
                 ) -> list[tuple[int, int]]:
    """Cut a 1-D phase signal (T,) into cycles between consecutive prominent minima.

    ``prominence`` is a fraction of the signal's robust range (5th to 95th percentile), so
    it adapts to the amplitude of each person's movement; minima closer than ``min_frames``
    are one. Returns [start, end) frame pairs.
    """
    from scipy.signal import find_peaks  # offline only; scipy.signal is slow to import

    s = np.asarray(signal, dtype=float)
    lo, hi = np.percentile(s, [5, 95])
    # A high sample at each end makes a rest at the start or the end of the recording a
    # minimum too (find_peaks never reports the first or last sample).
    padded = np.concatenate([[s.max()], s, [s.max()]])
    minima, _ = find_peaks(-padded, prominence=prominence * max(hi - lo, 1e-12),
                           distance=max(1, int(min_frames)))
    minima = np.clip(minima - 1, 0, len(s) - 1)
    return [(int(a), int(b) + 1) for a, b in zip(minima[:-1], minima[1:])]
