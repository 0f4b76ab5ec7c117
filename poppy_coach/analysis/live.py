"""The live assessor: skeleton frames in, one at a time; coaching events out.

Per frame, at a cost that does not depend on how long the stream has run:
 1. occluded joints (tracking state NOT_TRACKED, and INFERRED if asked) keep their last
    tracked position and orientation, so that one lost wrist does not throw the pose away;
    the frame is then left out of the scores of the levels it touches (below);
 2. pose features (``features.pose_features``, the model's feature function) with a running
    mean facing (yaw of the hip line);
 3. the motion value of the last W frames (``repetitions.OnlineMotionValue``, the same value
    as ``segmentation.motion_values``) feeds ``repetitions.RepetitionFinder``;
 4. during a repetition: the pose with the trunk relative to the repetition's rest
    (``rest_posture``, taken from its first frames when it starts, as offline), its
    geodesic distances to the M ideal poses (one cost row, O(M)); online DTW in a band of
    that row (``online_dtw.OnlineDTW``);
 5. when the aligned ideal time enters the next of the model's segments (``model.segments``,
    key frames of the ideal movement): the segment left is scored (its frames' GMM
    log-likelihoods log p(pose | t) at their aligned ideal times, computed in batches of a
    few frames as they come), then SegmentScored and SegmentBoundary.

At the end of a repetition, its start is known: its cost rows are aligned again by the
offline DTW (open end, the model's band, as ``model.score``), its frames rescored at those
ideal times, and the model's own code gives the percents (calibration over the alignment's
pairs, the ideal steps not reached scoring 0), the segments
(``assessment.segment_scores``) and the error (``assessment.recognise_error``): the
repetition is assessed exactly as ``assess`` assesses a recording of it, in a few
milliseconds, and RepetitionEnded carries it all, the error (when confident) included: the
classifier reads the whole repetition, so there is no error to name before. Frames of the
current repetition are kept in fixed arrays (at most ``max_length`` ideal movements long),
because a back-to-back end is found a few frames late and those frames belong to the next.
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass, field

import numpy as np

from poppy_coach.analysis import dtw
from poppy_coach.analysis.advice import default_advice
from poppy_coach.analysis.assessment import recognise_error, segment_scores
from poppy_coach.analysis.calibration import with_global_of_parts
from poppy_coach.analysis.classifier import UNKNOWN
from poppy_coach.analysis.features import (BODY_PART_NAMES, body_yaw, pose_features,
                                           pose_manifold, position_factors)
from poppy_coach.analysis.frame_geometry import FrameScorer, PoseDistances
from poppy_coach.analysis.model import ExerciseModel
from poppy_coach.analysis.scoring import (LEVELS, Scored, frame_log_likelihood, level_factors,
                                          motion_agreement)
from poppy_coach.analysis.online_dtw import OnlineDTW
from poppy_coach.analysis.repetitions import OnlineMotionValue, RepetitionFinder
from poppy_coach.analysis.rest_posture import REST_FRAMES, rest_offset
from poppy_coach.analysis.segmentation import START_MARGIN, TRANSITIONS_AND_HOLDS
from poppy_coach.skeleton.joints import BODY_PARTS, N_JOINTS, Joint, Tracking

log = logging.getLogger(__name__)

_RATE_FRAMES = 5  # frames whose timestamps give the frame rate (hence the window W)
_BODY_FRAMES = 300  # frames kept for the running facing
_SCORE_BATCH = 8  # frames scored together for the segment scores (numpy calls per batch)
_CATCH_UP = 2  # frames aligned per push while a repetition's first frames are caught up
_MIN_KEPT = 0.25  # a level keeps its occluded frames when fewer than this share is clean


# -- events ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LiveEvent:
    t: float

    def to_json(self) -> dict:
        return {"type": type(self).__name__, **asdict(self)}


@dataclass(frozen=True)
class RepetitionStarted(LiveEvent):
    index: int


@dataclass(frozen=True)
class SegmentBoundary(LiveEvent):
    index: int  # the segment that begins
    kind: str  # "transition" | "hold"


@dataclass(frozen=True)
class SegmentScored(LiveEvent):
    index: int
    start: float
    end: float
    score: float  # percent (global level)


@dataclass(frozen=True)
class RepetitionEnded(LiveEvent):
    index: int
    start: float
    end: float
    global_score: float
    body_parts: dict[str, float]
    segments: list[dict]
    error: dict | None
    occluded: dict[str, float] = field(default_factory=dict)  # share of frames per body part
    recognised: bool = True  # False: another movement than the exercise (scoring.Scored)


@dataclass(frozen=True)
class RepetitionAbandoned(LiveEvent):
    """A started repetition that never reached the end of the movement (too long, or the
    stream ended first); nothing is scored."""

    index: int
    start: float


# -- the assessor --------------------------------------------------------------------------------


# Joints of each body part, rows padded by repeating a joint: one fancy index per frame.
_PART_JOINTS = np.array([[int(j) for j in (BODY_PARTS[p] * 2)[:4]] for p in BODY_PART_NAMES])
_SPINE = BODY_PART_NAMES.index("spine")
# Plain ints: indexing or comparing with IntEnum members costs microseconds per frame.
_HIP_LEFT, _HIP_RIGHT = int(Joint.HipLeft), int(Joint.HipRight)
_XZ = np.array([0, 2])


class LiveAssessor:
    """Assess a stream of skeleton frames against an ExerciseModel, frame by frame.

    Args:
        model: the exercise's model.
        language: of the advice sentences ("en" or "fr").
        min_confidence: classifier confidence needed to report an error (None: the
            classifier's own threshold).
        strategy: segmentation strategy of ``model.segments``.
        band: online DTW band, as a fraction of the ideal movement's steps.
        hold_inferred: treat INFERRED joints as occluded too (NOT_TRACKED always are).
        positions_only: the source's orientations are derived from positions (webcam,
            BlazePose): align and score on positions only, with the model's position
            calibration, and name no error (as ``model.score`` does for such recordings).
        frame_rate: frames per second (None: measured from the first timestamps).
        min_progress, rest_frames, leave_fraction, min_length, max_length: repetition
            finding (see ``RepetitionFinder``); leave_fraction is of the ideal movement's
            excursion from its final pose, min_length and max_length of the ideal
            movement's length (a shorter repetition is abandoned, not scored; a patient
            may move several times slower than the experts), rest_frames
            defaults to twice the motion window (1 s).
    """

    def __init__(self, model: ExerciseModel, language: str = "en",
                 min_confidence: float | None = None, strategy: str = TRANSITIONS_AND_HOLDS,
                 band: float = 0.2, hold_inferred: bool = False,
                 frame_rate: float | None = None, min_progress: float = 0.85,
                 rest_frames: int | None = None, leave_fraction: float = 0.25,
                 min_length: float = 0.3, max_length: float = 8.0,
                 positions_only: bool = False):
        self.model = model
        self.language = language
        self.min_confidence = min_confidence
        self.strategy = strategy
        self.segments = model.segments[strategy]
        self.hold_inferred = hold_inferred
        # Joints tracked below this state are held (a plain int, compared every frame).
        self._lost_below = int(Tracking.TRACKED if hold_inferred else Tracking.INFERRED)
        self._frame_rate = frame_rate
        self._min_progress = min_progress
        self._rest_frames = rest_frames
        self._advice = default_advice()
        ideal = model.ideal_means
        m = len(ideal)
        self.positions_only = positions_only
        self._calibration = model.position_calibration if positions_only else model.calibration
        if positions_only:
            manifold, self._aligned, _ = pose_manifold().sub_manifold(
                position_factors(with_time=False))
        else:
            manifold, self._aligned = pose_manifold(), slice(None)
        self._distances = PoseDistances(manifold, ideal[:, self._aligned])
        self._scorer = FrameScorer(model.gmm, {lv: level_factors(lv, positions_only)
                                               for lv in LEVELS})
        self._segment_scorer = FrameScorer(model.gmm,
                                           {"global": level_factors("global", positions_only)})
        # scoring.frame_log_likelihood may take the joint log p(t, pose) or subtract a term of
        # t alone (log p(t), for log p(pose | t)): the difference to the fast scorer's joint
        # density, at each ideal step and level, is added to every frame scored at that step
        # (tests check the sum against frame_log_likelihood away from the ideal poses).
        ideal_points = np.concatenate([model.ideal_times[:, None], ideal], axis=1)
        self._time_terms = np.stack(
            [frame_log_likelihood(model.gmm, model.ideal_times, ideal, lv, positions_only)
             for lv in LEVELS], axis=1) - self._scorer.batch(ideal_points)
        self._dtw = OnlineDTW(m, self._band_cost, width=max(8, int(round(band * m))))
        excursion = float(self._distances.row(ideal[-1, self._aligned]).max())
        self._leave = leave_fraction * excursion
        self._max_frames = int(np.ceil(max_length * m))
        self._min_frames = int(np.ceil(min_length * m))
        self._finder: RepetitionFinder | None = None
        self._motion: OnlineMotionValue | None = None
        self.repetitions = 0
        self._t0_frames: list[tuple[float, np.ndarray]] = []
        self._index = 0
        # Per-frame records of the current repetition (and of the recent past, for replay).
        n = self._max_frames + START_MARGIN + 2
        self._ring = n
        self._times = np.zeros(n)
        self._poses = np.zeros((n, ideal.shape[1]))
        # The aligned frames' poses with the trunk relative to the repetition's rest, taken
        # once in _align for the cost row, the segment scores and the repetition's end.
        self._relative = np.zeros((n, ideal.shape[1]))
        self._occluded = np.zeros((n, len(BODY_PART_NAMES)), dtype=bool)
        self._frame_scores = np.zeros((n, len(LEVELS)))
        self._ideal_index = np.zeros(n, dtype=int)
        self._cost_rows = np.zeros((n, m))  # each frame's distances to every ideal pose
        self._aligning = 0  # the frame whose cost row the online DTW reads
        self._held_positions = np.zeros((N_JOINTS, 3))
        self._held_orientations = np.tile([1.0, 0.0, 0.0, 0.0], (N_JOINTS, 1))
        self._seen = np.zeros(N_JOINTS, dtype=bool)
        self._hips = np.zeros((_BODY_FRAMES, 2))  # unit hip lines (x, z) in the sensor frame
        self._n_body = 0
        self._yaw: float | None = None
        self._frame = 0
        self._last_pose: np.ndarray | None = None
        self._reset_repetition()

    # -- public ----------------------------------------------------------------------------------

    def reset(self) -> None:
        """Forget the current repetition and the frames so far (the patient left, the robot
        demonstrated): the next repetition starts after rest and motion seen from the next
        frame on, never before it, however long the stream was interrupted."""
        if self._finder is not None:
            self._finder.reset(earliest=self._frame)
        if self._motion is not None:
            self._motion.reset()
        self._reset_repetition()

    def push(self, t: float, positions: np.ndarray, orientations: np.ndarray,
             tracking: np.ndarray) -> list[LiveEvent]:
        """One skeleton frame (stream time t in seconds, Kinect v2 joints); its events.

        The frame is not checked again: frames are checked where they enter the process
        (``link.wire.decode``, ``Recording``; see ``skeleton.frame``)."""
        pose, occluded = self._pose(positions, orientations, tracking)
        i = self._frame
        self._frame += 1
        k = i % self._ring
        self._times[k], self._poses[k], self._occluded[k] = t, pose, occluded
        if self._motion is None:
            self._t0_frames.append((t, pose))
            if len(self._t0_frames) < _RATE_FRAMES and self._frame_rate is None:
                return []
            self._start_motion()
            events = []
            for j in range(i - len(self._t0_frames) + 1, i + 1):
                self._motion.add(self._poses[j % self._ring])
                events += self._step(j, self._motion.value)
            self._t0_frames = []
            return events
        self._motion.add(pose)
        # The motion value is computed only when the repetition finder needs it.
        return self._step(i, self._motion.value)

    def finish(self) -> list[LiveEvent]:
        """The stream ended: end (score) the repetition in progress if it got far enough."""
        if self._finder is None or not self._finder.active:
            return []
        last = self._frame - 1
        events = self._catch_up(last, limit=None)
        return events + self._apply(
            self._finder.finish(last, self._dtw.progress, self._match_progress), last)

    # -- per frame -------------------------------------------------------------------------------

    def _pose(self, positions, orientations, tracking) -> tuple[np.ndarray, np.ndarray]:
        p = np.asarray(positions, dtype=float)  # the wire's float32, converted once here
        q = np.asarray(orientations, dtype=float)
        # Unit or zero (checked where frames enter): einsum's rounding cannot cross 0.25.
        no_orientation = np.einsum("ij,ij->i", q, q) < 0.25  # |q| < 0.5
        lost = np.asarray(tracking) < self._lost_below
        lost |= no_orientation  # hold it too
        occluded = self._hold(p, q, lost, no_orientation)
        held = self._held_positions
        k = self._n_body % _BODY_FRAMES
        if not occluded[_SPINE] and not (lost[_HIP_LEFT] or lost[_HIP_RIGHT]):
            # Running facing, as features.pose_features estimates it over a whole recording
            # (circular mean of the hip line's yaw).
            hips = held[_HIP_RIGHT] - held[_HIP_LEFT]
            self._hips[k] = hips[_XZ] / max(float(np.hypot(hips[0], hips[2])), 1e-9)
            self._n_body += 1
            x, z = np.add.reduce(self._hips[:min(self._n_body, _BODY_FRAMES)], axis=0)
            self._yaw = float(np.arctan2(z, x))
        if self._yaw is None:
            self._yaw = body_yaw(p)
        pose = pose_features(held, self._held_orientations, reference=self._last_pose,
                             yaw=self._yaw)
        self._last_pose = pose
        return pose, occluded

    def _hold(self, p: np.ndarray, q: np.ndarray, lost: np.ndarray,
              no_orientation: np.ndarray) -> np.ndarray:
        """Keep the last tracked position and orientation of the ``lost`` joints (masked
        copies: a Kinect frame always has some, its end joints carrying no orientation);
        the body parts occluded."""
        fresh = ~lost
        fresh |= ~self._seen
        np.copyto(self._held_positions, p, where=fresh[:, None])
        # A joint never seen with an orientation keeps the identity rather than a zero
        # quaternion, which no geodesic can reach.
        fresh &= ~no_orientation
        np.copyto(self._held_orientations, q, where=fresh[:, None])
        self._seen |= ~lost
        return np.logical_or.reduce(lost[_PART_JOINTS], axis=1)

    def _start_motion(self) -> None:
        rate = self._frame_rate
        if rate is None:
            steps = np.diff([t for t, _ in self._t0_frames])
            rate = 1.0 / float(np.median(steps)) if len(steps) and np.median(steps) > 0 else 30.0
        window = max(2, int(round(self.model.window_seconds * rate)))
        self._motion = OnlineMotionValue(pose_manifold(), window, self.model.ideal_means.shape[1])
        self._finder = RepetitionFinder(
            self.model.motion_threshold, self._leave, self._max_frames,
            min_progress=self._min_progress,
            rest_frames=2 * window if self._rest_frames is None else self._rest_frames)

    def _step(self, i: int, motion) -> list[LiveEvent]:
        events: list[LiveEvent] = []
        if self._finder.active:
            events += self._catch_up(i)
            end_distance = float(self._cost_rows[self._rep_last % self._ring, -1])
            boundaries = self._finder.push(i, motion, self._dtw.progress, end_distance,
                                           self._match_progress, self._aligned_progress)
        else:
            boundaries = self._finder.push(i, motion)
        return events + self._apply(boundaries, i)

    def _match_progress(self) -> float:
        """Progress of the ideal pose nearest to the last pose, from the alignment on."""
        lo = self._dtw.position
        row = self._cost_rows[self._rep_last % self._ring]
        return (lo + int(np.argmin(row[lo:]))) / (len(row) - 1)

    def _aligned_progress(self, end: int) -> float:
        """Progress the repetition's final alignment (``_final_alignment``'s open-end DTW)
        reaches if the repetition ends at frame ``end``: O(frames x ideal steps), asked
        about once per cycle of the movement. While the frames after a start are caught up,
        the finder's frame runs ahead of the last one aligned: no cost row beyond it yet."""
        rows = self._rows(self._rep_first, min(end, self._rep_last))
        # The path's last column is the open end's: no backtrack needed to know it.
        last = dtw.open_end_column(dtw.accumulate(self._cost_rows[rows], self.model.band, True))
        return last / (len(self.model.ideal_times) - 1)

    def _band_cost(self, pose: np.ndarray, lo: int, hi: int) -> np.ndarray:
        """The online DTW's local costs: the current frame's row, computed once in _align."""
        return self._cost_rows[self._aligning % self._ring, lo:hi]

    def _apply(self, boundaries, i: int) -> list[LiveEvent]:
        events: list[LiveEvent] = []
        for b in boundaries:
            if b.kind == "start":
                events += self._begin(b.frame, i)
            elif b.kind == "end":
                events += self._end(b.frame)
            else:
                events += self._abandon(b.frame)
        return events

    def _abandon(self, frame: int) -> list[LiveEvent]:
        t = float(self._times[frame % self._ring])
        log.info("repetition %d abandoned at t=%.2f", self._index, t)
        event = RepetitionAbandoned(t, self._index, self._rep_start_t)
        self._reset_repetition()
        return [event]

    def _align(self, i: int) -> list[LiveEvent]:
        """Add frame i to the repetition: alignment, scores, deviation, segment events."""
        k = i % self._ring
        pose = np.subtract(self._poses[k], self._rest, out=self._relative[k])
        self._cost_rows[k] = self._distances.row(pose[self._aligned])
        self._aligning = i
        j = self._dtw.push(pose)
        self._ideal_index[k] = j
        self._rep_last = i
        if i - self._scored_next + 1 >= _SCORE_BATCH:
            self._score_online(i)
        events: list[LiveEvent] = []
        self._reached = max(self._reached, j)
        while (self._segment < len(self.segments) - 1
               and self._reached >= self.segments[self._segment].end):
            events += self._close_segment(i - 1, float(self._times[k]))
            self._segment += 1
            self._segment_first = i
            events.append(SegmentBoundary(float(self._times[k]), self._segment,
                                          self.segments[self._segment].kind))
        return events

    # -- repetition bookkeeping ------------------------------------------------------------------

    def _reset_repetition(self) -> None:
        self._dtw.reset()
        self._rep_first = -1
        self._rep_last = -1
        self._next_align = 0
        self._scored_next = 0
        self._rep_start_t = 0.0
        self._reached = 0
        self._segment = 0
        self._segment_first = -1
        self._rest = np.zeros(self._poses.shape[1])

    def _begin(self, start: int, now: int) -> list[LiveEvent]:
        """A repetition starts at frame ``start`` (<= now): align the frames since then."""
        self._reset_repetition()
        start = max(start, now - self._ring + 1, 0)
        self._rep_first = start
        # The trunk's (and a still arm's) rest posture, from the repetition's first frames
        # (``rest_posture``): the start is found after the motion crossed its threshold, so
        # they are here.
        self._rest = rest_offset(self._poses[self._rows(start, min(start + REST_FRAMES - 1,
                                                                    now))],
                                 self.model.rest_joints)
        self._rep_start_t = float(self._times[start % self._ring])
        self._segment_first = start
        self._next_align = start
        self._scored_next = start
        return [RepetitionStarted(self._rep_start_t, self._index)] + self._catch_up(now)

    def _catch_up(self, i: int, limit: int | None = _CATCH_UP) -> list[LiveEvent]:
        """Align the repetition's frames up to frame i, at most ``limit`` of them now: the
        frames before a detected start (and after a back-to-back end) are aligned a few
        per push, so that no push pays for all of them at once."""
        events: list[LiveEvent] = []
        n = 0
        while self._next_align <= i and (limit is None or n < limit):
            events += self._align(self._next_align)
            self._next_align += 1
            n += 1
        return events

    def _rows(self, first: int, last: int) -> np.ndarray:
        return np.arange(first, last + 1) % self._ring

    def _hidden(self, rows: np.ndarray, level: int) -> np.ndarray | None:
        """Frames where the level's joints were occluded, to leave out; None when too few
        clean frames would be left (then all are kept)."""
        hidden = (self._occluded[rows].any(axis=1) if LEVELS[level] == "global"
                  else self._occluded[rows, BODY_PART_NAMES.index(LEVELS[level])])
        return hidden if (~hidden).mean() >= _MIN_KEPT else None

    def _level_percent(self, rows: np.ndarray, level: int) -> float:
        """Mean percent of the frames at a level, leaving out the occluded ones: the online
        segment scores, before the repetition's final alignment gives its steps."""
        frames = self._frame_scores[rows, level]
        hidden = self._hidden(rows, level)
        return self._calibration.percent(LEVELS[level],
                                         frames if hidden is None else frames[~hidden])

    def _final_percent(self, rows: np.ndarray, scored: Scored, level: int) -> float:
        """The repetition's percent at a level (as ``model.percent``), leaving out the pairs
        of occluded frames (unknown, not failed)."""
        pairs = scored.pair_scores[:, level].copy()
        hidden = self._hidden(rows, level)
        if hidden is not None:
            pairs[hidden[scored.alignment.path[:, 0]]] = np.nan
        return self._calibration.percent(LEVELS[level], pairs, scored.missing)

    def _score_online(self, last: int) -> None:
        """Global log p(pose | t) of the aligned frames not scored yet, up to ``last``, at
        their online aligned times, in one batch (a few frames at a time: see _align)."""
        if last < self._scored_next:
            return
        rows = self._rows(self._scored_next, last)
        j = self._ideal_index[rows]
        points = np.concatenate([self.model.ideal_times[j][:, None], self._relative[rows]],
                                axis=1)
        self._frame_scores[rows, 0] = (self._segment_scorer.batch(points)[:, 0]
                                       + self._time_terms[j, 0])
        self._scored_next = last + 1

    def _close_segment(self, last: int, t: float) -> list[LiveEvent]:
        """Score the current segment, frames [its first, last]; the event is at time t."""
        first = self._segment_first
        if last < first:
            return []
        rows = self._rows(first, last)
        self._score_online(last)
        return [SegmentScored(t, self._segment, float(self._times[first % self._ring]),
                              float(self._times[last % self._ring]),
                              self._level_percent(rows, 0))]

    def _final_alignment(self, rows: np.ndarray, poses: np.ndarray) -> Scored:
        """The repetition's frames aligned to the ideal movement with both ends known, by
        the offline open-end DTW (``dtw.align_costs``) on the cost rows kept frame by
        frame, and scored at their aligned ideal times: the repetition scored as
        ``model.score`` scores a recording. O(repetition x ideal steps), once per
        repetition; the online alignment drove the events during the movement (its argmin
        may jump between similar phases, and the classifier reads deviations phase by
        phase). ``poses``: the frames of ``rows`` relative to the rest (``_relative``)."""
        model = self.model
        alignment = dtw.align_costs(self._cost_rows[rows], model.band, open_end=True)
        j = alignment.index_of_x(len(rows))
        times = model.ideal_times[j]
        points = np.concatenate([times[:, None], poses], axis=1)
        frame_scores = self._scorer.batch(points) + self._time_terms[j]
        self._ideal_index[rows] = j
        self._frame_scores[rows] = frame_scores
        return Scored(0, alignment, j, times, frame_scores, len(model.ideal_times),
                      self.positions_only,
                      motion_agreement(poses, model.ideal_means, alignment.path))

    def _end(self, end: int) -> list[LiveEvent]:
        first = self._rep_first
        events = self._catch_up(end, limit=None)
        end = min(end, self._rep_last)
        rows = self._rows(first, end)
        if end - first + 1 < self._min_frames:
            return events + self._abandon(end)
        t_end = float(self._times[end % self._ring])
        events += self._close_segment(end, t_end)
        poses = self._relative[rows]
        scored = self._final_alignment(rows, poses)
        # The global percent is the parts' mean: the joint level's own is not needed here.
        percents = with_global_of_parts({lv: self._final_percent(rows, scored, n)
                                         for n, lv in enumerate(LEVELS) if lv != "global"})
        error = self._error(poses, scored, percents)
        last = len(rows) - 1  # a segment never reached is empty at the repetition's end
        segments = [{"index": n, "kind": seg.kind,
                     "start": float(self._times[rows[min(seg.start, last)]]),
                     "end": float(self._times[rows[min(max(seg.end - 1, seg.start), last)]]),
                     "score": seg.score}
                    for n, seg in enumerate(s for s in segment_scores(self.model, scored)
                                            if s.strategy == self.strategy)]
        occluded = {p: float(self._occluded[rows, n].mean())
                    for n, p in enumerate(BODY_PART_NAMES)}
        events.append(RepetitionEnded(
            t_end, self._index, self._rep_start_t, t_end, percents["global"],
            {p: percents[p] for p in BODY_PART_NAMES}, segments, error, occluded,
            scored.recognised))
        log.info("repetition %d: %.2f-%.2f s, %.0f %%%s", self._index, self._rep_start_t,
                 t_end, percents["global"], f", {error['label']}" if error else "")
        self._index += 1
        self.repetitions += 1
        self._reset_repetition()
        return events

    def _error(self, poses: np.ndarray, scored: Scored,
               percents: dict[str, float]) -> dict | None:
        """The model's classifier on the repetition's poses (``assessment.recognise_error``,
        as offline), if it names an error confidently enough. ``percents``: the scores the
        repetition reports (occluded frames left out), which the advice must agree with:
        the same as offline when nothing was occluded."""
        report = recognise_error(self.model, poses, scored, self._advice, self.language,
                                 percents)
        if report is None or report.label == UNKNOWN:
            return None
        if self.min_confidence is not None and report.confidence < self.min_confidence:
            return None
        return {"label": report.label, "body_part": report.body_part,
                "confidence": report.confidence, "advice": report.advice or ""}
