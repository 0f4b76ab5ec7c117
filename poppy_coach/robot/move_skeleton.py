"""The skeleton a person doing the robot's motion would show, as a Kinect v2 ``Recording``.

From a move or an exercise (moves and pauses): the motor angles over time, forward
kinematics of the Poppy Torso (``kinematics``), then for each Kinect bone its direction on
the robot, laid out with a person's bone lengths (``HUMAN_BONES``), so that the skeleton
has human proportions and the robot's posture. Orientations are derived from the positions
with Kinect's convention (``orientation.derive_orientations``): the robot has no Kinect
twist to give.

Mirrored by default: the patient faces the robot and imitates it as in a mirror. The KERAAL
data says so: the flank stretch move ``etirementLatGT`` raises the robot's left arm while
its cue says "raise your right arm", the KERAAL participants raise their right arm first,
and in the torso rotation the robot turns to its right first while they turn to their left.

The person sits facing the sensor, in the Kinect camera frame (x the person's right, y up,
z away from the sensor), 2.8 m away, hips still (the robot's base does not move).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from poppy_coach.paths import MOTIONS_DIR
from poppy_coach.robot.exercise import Exercise
from poppy_coach.robot.kinematics import KinematicTree, poppy_torso_urdf, read_urdf, urdf_angles
from poppy_coach.robot.moves import Move, load_move
from poppy_coach.robot.player import transformed
from poppy_coach.skeleton.joints import N_JOINTS, PARENT, Joint, Tracking
from poppy_coach.skeleton.orientation import derive_orientations
from poppy_coach.skeleton.recording import Recording

RATE = 10.0  # Hz: KERAAL's keyframes are 0.2 s apart; twice that rate loses nothing
APPROACH_SPEED = 30.0  # deg/s, the robot's default approach between steps (robot.Robot)
SENSOR_DISTANCE = 2.8  # metres from the sensor to the person's pelvis (KERAAL: about 3 m)

# Bone lengths (metres, joint -> length from its parent) of a Kinect v2 skeleton: the
# medians over the 24 subjects of KIMORE (../shared/data/kimore, exercise Es1, tracked
# frames), left and right averaged. KIMORE, not KERAAL, so that the skeleton owes nothing
# to the recordings it is evaluated on. tests/test_move_skeleton.py checks the upper body's
# and the hips' against it (the legs only carry the seated person's hips).
_SIDED = {"Shoulder": 0.165, "Elbow": 0.256, "Wrist": 0.238, "Hand": 0.076,
          "HandTip": 0.052, "Thumb": 0.121, "Hip": 0.085, "Knee": 0.338, "Ankle": 0.371,
          "Foot": 0.112}
HUMAN_BONES: dict[Joint, float] = {
    Joint.SpineMid: 0.306, Joint.SpineShoulder: 0.226, Joint.Neck: 0.075, Joint.Head: 0.145,
    **{Joint[f"{name}{side}"]: length for name, length in _SIDED.items()
       for side in ("Left", "Right")},
}

# each joint -> its namesake on the other side (midline joints -> themselves)
_SWAP = {j: Joint[j.name.replace("Left", "#").replace("Right", "Left").replace("#", "Right")]
         for j in Joint}


def _depth(joint: Joint) -> int:
    return 0 if joint not in PARENT else 1 + _depth(PARENT[joint])


_ORDER = tuple(sorted(PARENT, key=_depth))  # parents before children


@lru_cache(maxsize=1)
def torso_tree() -> KinematicTree:
    """The Poppy Torso's kinematic tree, read once from poppy-torso's URDF."""
    return read_urdf(poppy_torso_urdf())


# -- the robot's motion over time --------------------------------------------------------------


@dataclass(frozen=True)
class Timeline:
    """Motor angles sampled evenly: times (T,) s, motors, degrees (T, M)."""

    times: np.ndarray
    motors: tuple[str, ...]
    degrees: np.ndarray


def exercise_timeline(exercise: Exercise, directory: str | Path = MOTIONS_DIR,
                      rate: float = RATE, step_speeds: list[float] | None = None,
                      pause_factors: list[float] | None = None) -> Timeline:
    """The motor angles of an exercise as the robot plays it: each move at its step's speed
    (times ``step_speeds[i]``), pauses holding the posture (times ``pause_factors[i]``),
    and between steps the approach to the next move's first frame at ``APPROACH_SPEED``;
    motors a move does not drive hold their posture (0, their rest, until one moves them)."""
    moves = []
    for i, step in enumerate(exercise.steps):
        if step.move:
            move = transformed(load_move(step.move, directory), step.mirror, step.reverse)
            moves.append((move, step.speed * (step_speeds[i] if step_speeds else 1.0)))
        else:
            moves.append((None, step.pause * (pause_factors[i] if pause_factors else 1.0)))
    motors = tuple(dict.fromkeys(m for move, _ in moves if move for m in move.motors))
    # The robot has gone to the first move's first frame before the exercise starts.
    posture = np.zeros(len(motors))
    first = next(move for move, _ in moves if move is not None)
    posture[[motors.index(m) for m in first.motors]] = first.positions[0]
    pieces = [posture[None]]
    dt = 1.0 / rate
    for move, value in moves:
        if move is None:
            pieces.append(np.repeat(posture[None], int(round(value * rate)), axis=0))
            continue
        index = [motors.index(m) for m in move.motors]
        start = posture.copy()
        start[index] = move.positions[0]
        steps = int(np.ceil(np.max(np.abs(start - posture)) / APPROACH_SPEED * rate))
        if steps:
            w = np.arange(1, steps + 1)[:, None] / steps
            pieces.append(posture + w * (start - posture))
        local = np.arange(dt, move.duration / value + dt / 2, dt) * value
        rows = np.repeat(start[None], len(local), axis=0)
        rows[:, index] = np.array([move.at(t) for t in local])
        pieces.append(rows)
        posture = rows[-1] if len(rows) else start
    degrees = np.concatenate(pieces)
    return Timeline(np.arange(len(degrees)) * dt, motors, degrees)


def move_timeline(move: Move, rate: float = RATE, speed: float = 1.0) -> Timeline:
    """One move's motor angles, sampled at ``rate`` and played at ``speed``."""
    local = np.arange(0.0, move.duration / speed + 0.5 / rate, 1.0 / rate) * speed
    return Timeline(local / speed, move.motors, np.array([move.at(t) for t in local]))


# -- robot -> person ---------------------------------------------------------------------------


def robot_bone_directions(timeline: Timeline, tree: KinematicTree | None = None) -> np.ndarray:
    """(T, 25, 3) unit direction of each Kinect bone (parent -> joint) on the robot, in the
    URDF's base frame (x the robot's left, -y its front, z up), joints named by the robot's
    own sides. Root: (0, 0, 1)."""
    tree = tree or torso_tree()
    frames = tree.link_frames(urdf_angles(timeline.motors, timeline.degrees))
    origin = {link: f[:, :3, 3] for link, f in frames.items()}
    n = len(timeline.times)
    points = {
        Joint.SpineBase: origin["base"],
        Joint.SpineMid: origin["bust_motors"],  # bust_y/bust_x: where the robot's back bends
        Joint.SpineShoulder: (origin["l_shoulder"] + origin["r_shoulder"]) / 2,
        Joint.Neck: origin["neck"],
        Joint.Head: origin["head"] + 0.08 * frames["head"][:, :3, 1],
    }
    for side, s in (("Left", "l"), ("Right", "r")):
        elbow = origin[f"{s}_forearm"]
        # The URDF ends at the forearm, along its frame's y axis; pypot's own IK chain puts
        # the hand 0.18 m along it. The KERAAL wrist motors are not in the URDF: the hand
        # is taken in line with the forearm.
        along = frames[f"{s}_forearm"][:, :3, 1]
        points[Joint[f"Shoulder{side}"]] = origin[f"{s}_shoulder_motor"]  # shoulder_x: the pivot
        points[Joint[f"Elbow{side}"]] = elbow
        for k, name in enumerate(("Wrist", "Hand", "HandTip")):
            points[Joint[f"{name}{side}"]] = elbow + (0.18 + 0.05 * k) * along
        points[Joint[f"Thumb{side}"]] = elbow + 0.2 * along
    d = np.zeros((n, N_JOINTS, 3))
    for j, parent in PARENT.items():
        if j in points:
            d[:, j] = points[j] - points[parent]
    # The seated person's legs do not move with the robot (it has none): hips out and a
    # little down from the pelvis, thighs forward, shins down, feet forward.
    for side, x in (("Left", 1.0), ("Right", -1.0)):
        d[:, Joint[f"Hip{side}"]] = (x, 0.0, -0.3)
        d[:, Joint[f"Knee{side}"]] = (0.1 * x, -1.0, 0.0)
        d[:, Joint[f"Ankle{side}"]] = (0.0, 0.0, -1.0)
        d[:, Joint[f"Foot{side}"]] = (0.0, -1.0, 0.0)
    d[:, Joint.SpineBase] = (0.0, 0.0, 1.0)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def person_positions(directions: np.ndarray, bones: dict[Joint, float] = HUMAN_BONES,
                     mirror: bool = True) -> np.ndarray:
    """(T, 25, 3) Kinect camera-frame positions of a person with ``bones`` whose bones point
    as the robot's ``directions`` do; ``mirror``: as the robot's mirror image (the robot's
    left arm becomes the person's right)."""
    d = np.array(directions, dtype=float)
    if mirror:
        d[..., 0] *= -1  # reflected across the sagittal plane, sides renamed
        d = d[:, [_SWAP[Joint(j)] for j in range(N_JOINTS)]]
    # URDF base (x left, y back, z up) -> camera (x the person's right, y up, z back).
    d = np.stack([-d[..., 0], d[..., 2], d[..., 1]], axis=-1)
    p = np.zeros_like(d)
    p[:, Joint.SpineBase] = (0.0, -0.4, SENSOR_DISTANCE)
    for j in _ORDER:
        p[:, j] = p[:, PARENT[j]] + bones[j] * d[:, j]
    return p


def timeline_recording(timeline: Timeline, source: str, mirror: bool = True,
                       bones: dict[Joint, float] = HUMAN_BONES,
                       noise: float = 0.0, rng: np.random.Generator | None = None
                       ) -> Recording:
    """The person's ``Recording`` of a robot timeline; ``noise``: standard deviation (m)
    of Gaussian noise added to every joint coordinate of every frame, as a sensor's."""
    positions = person_positions(robot_bone_directions(timeline), bones, mirror)
    if noise > 0:
        rng = rng or np.random.default_rng(0)
        positions = positions + rng.normal(0.0, noise, positions.shape)
    n = len(positions)
    return Recording(timeline.times - timeline.times[0], positions,
                     derive_orientations(positions),
                     np.full((n, N_JOINTS), Tracking.TRACKED, dtype=np.uint8), source,
                     orientations_derived=True,
                     meta={"robot": True, "mirrored": mirror})


# -- demonstrations for learning ------------------------------------------------------------------

SPEED_RANGE = (0.8, 1.25)  # each move 20 % slower to 25 % faster
PAUSE_RANGE = (0.5, 1.5)  # each hold half as long to half as long again
BONE_SPREAD = 0.05  # relative standard deviation of each bone length between people
SENSOR_NOISE = 0.01  # metres: Kinect v2's jitter on a tracked joint


def demonstrations(exercise: Exercise, count: int = 5, seed: int = 0,
                   directory: str | Path = MOTIONS_DIR, mirror: bool = True,
                   rate: float = RATE) -> list[Recording]:
    """``count`` recordings of a person doing the robot's exercise, for
    ``ExerciseModel.fit``, which needs several (its calibration scores each held out):
    each plays every move at its own speed factor (``SPEED_RANGE``) and holds every pause
    its own time (``PAUSE_RANGE``), as people do not keep the robot's rhythm; each has its
    own bone lengths (``BONE_SPREAD``), as people differ; and sensor noise
    (``SENSOR_NOISE``). Without that spread the model would only accept the robot's exact
    timing and a noiseless skeleton."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(count):
        n = len(exercise.steps)
        speeds = list(np.exp(rng.uniform(*np.log(SPEED_RANGE), n)))
        pauses = list(rng.uniform(*PAUSE_RANGE, n))
        factors = {name: 1.0 + BONE_SPREAD * rng.standard_normal() for name in
                   ("SpineMid", "SpineShoulder", "Neck", "Head", *_SIDED)}
        bones = {j: length * factors[j.name.removesuffix("Left").removesuffix("Right")]
                 for j, length in HUMAN_BONES.items()}
        timeline = exercise_timeline(exercise, directory, rate, speeds, pauses)
        out.append(timeline_recording(timeline, f"robot exercise {exercise.name} #{k + 1}",
                                      mirror, bones, SENSOR_NOISE, rng))
    return out
