"""Import the KERAAL robot's own demonstrations (../shared/data/keraal/poppy).

- ``mov/<name>.json``: keyframes "1", "2", ... every 0.2 s, each mapping Dynamixel ids to
  degrees; a keyframe lists only some motors (those that move), so each motor holds its
  last value (and its first value before it is first listed). Ids 31 and 32 (abs_y, abs_x of
  a Poppy Humanoid's trunk) have no motor on a Poppy Torso and are dropped; the wrist
  motors 45, 46, 55, 56 are kept (played when the robot is opened with ``wrists=True``).
  The per-part ``speed`` (a goto duration, 0.2 or 0.4 s) is kept as metadata only: linear
  interpolation between keyframes 0.2 s apart already gives that motion. The elbows are
  turned into poppy-torso's zero (``TORSO_SHIFT``), and every angle is clamped to the
  motor's limits in poppy-torso's configuration, said once per move in the log: a shipped
  move then plays on a Torso as written, without clipping.
- ``exo/<name>Kine.json``: ``fichierN`` = N-th move (``namefile``, ``pause`` in s,
  ``vitesse`` 1-10), ``description`` = audio cue at a step of the exercise's timeline,
  ``instructions`` = standing reminders. The timeline counts each move's ``nb_temps``
  steps and ``pause`` steps per pause (the files' ``nb_temps`` is exactly that sum), so a
  cue is placed on the move (or pause) it falls in, at its offset there. ``vitesse`` 5 is
  taken as normal speed (factor vitesse/5): an assumption, the KERAAL player is not public.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from poppy_coach.paths import MOTIONS_DIR
from poppy_coach.robot.connection import motor_limits, torso_config
from poppy_coach.robot.exercise import Cue, Exercise, Step, save_exercise
from poppy_coach.robot.moves import Move, MotionError, read_json_object, save_move

log = logging.getLogger(__name__)

STEP = 0.2  # seconds between keyframes
NORMAL_VITESSE = 5.0

MOTOR_NAMES = {
    33: "abs_z", 34: "bust_y", 35: "bust_x", 36: "head_z", 37: "head_y",
    41: "l_shoulder_y", 42: "l_shoulder_x", 43: "l_arm_z", 44: "l_elbow_y",
    51: "r_shoulder_y", 52: "r_shoulder_x", 53: "r_arm_z", 54: "r_elbow_y",
    45: "l_wrist_y", 46: "l_wrist_x", 55: "r_wrist_y", 56: "r_wrist_x",
}
DROPPED_IDS = {31: "abs_y", 32: "abs_x"}  # a Poppy Humanoid's, not on a Torso

# The KERAAL moves give the elbows the Poppy Humanoid's zero (its pypot configuration has
# elbow offset 0: 0 = arm straight, -90 = forearm forward). poppy-torso's configuration
# gives the same motors offset -90, so on a Torso the same pose reads 90 degrees higher
# (90 = straight, 0 = forearm forward; limits [-50, 90] left, [-57, 90] right): unshifted,
# the CTK forearms (down to -92.6) would be clipped to full flexion.
TORSO_SHIFT = {"l_elbow_y": 90.0, "r_elbow_y": 90.0}

Limits = Mapping[str, tuple[float, float]]

EXERCISES = {  # KERAAL file stem -> (project name, title)
    "cacheTeteKine": ("CTK", "Hiding face: open and close the arms while breathing"),
    "etirementLaterauxKine": ("ELK", "Flank stretch: raise one arm and lean to the other side"),
    "rotationTroncKine": ("RTK", "Torso rotation: arms out to the sides, turn left and right"),
}

CUE_PHRASES = {  # KERAAL audio file -> phrase name (poppy_coach/data/phrases/cues.toml)
    "cacheTeteInit": "forearms_in_front_of_face",
    "cacheTeteInspi": "open_arms_breathe_in",
    "cacheTeteExpi": "close_arms_breathe_out",
    "inspire": "breathe_in",
    "expire": "breathe_out",
    "repos": "lower_arms_rest",
    "leveBrasDroitTendu": "raise_right_arm_straight",
    "leveBrasGaucheTendu": "raise_left_arm_straight",
    "etirementLateralD": "stretch_right_side",
    "etirementLateralG": "stretch_left_side",
    "redresseEtBaisseBras": "straighten_and_lower_arm",
    "ecarteBras": "spread_arms",
    "rotationTroncG": "turn_trunk_left",
    "rotationTroncD": "turn_trunk_right",
    "derotationTronc": "turn_trunk_back",
    "rotationTroncFin": "turn_trunk_back_slowly",
    "rotationTroncFin2": "lower_arms_rest",
}

INSTRUCTION_PHRASES = {
    "dos_droit": "back_straight",
    "hanches_fixes": "hips_still",
    "fesses_plat": "seat_flat",
    "pieds_plat": "feet_flat",
    "respiration": "breathe",
}


def torso_limits() -> dict[str, tuple[float, float]]:
    """The motor limits of poppy-torso's configuration, with the KERAAL robot's wrists."""
    return motor_limits(torso_config(wrists=True))


def read_keraal_move(path: str | Path, limits: Limits | None = None) -> Move:
    """A KERAAL ``mov/*.json`` as a Move (times (k-1)*0.2 s for keyframe k) in poppy-torso's
    angles, clamped to ``limits`` (default :func:`torso_limits`)."""
    path = Path(path)
    doc = read_json_object(path)
    frames = sorted((int(k), v) for k, v in doc.items() if k.isdigit())
    if not frames:
        raise MotionError(path, "no keyframes (keys \"1\", \"2\", ...)")
    series: dict[str, dict[int, float]] = {}
    for k, frame in frames:
        if not isinstance(frame, dict):
            raise MotionError(path, "a keyframe maps motor ids to degrees", where=f"key {k!r}")
        for motor_id, angle in frame.items():
            mid = int(motor_id) if str(motor_id).isdigit() else -1
            if mid in DROPPED_IDS:
                continue
            if mid not in MOTOR_NAMES:
                raise MotionError(path, f"unknown motor id {motor_id!r}",
                                  where=f"keyframe {k}")
            if isinstance(angle, bool) or not isinstance(angle, (int, float)):
                raise MotionError(path, f"angle must be a number, not {angle!r}",
                                  where=f"keyframe {k}, motor {motor_id}")
            name = MOTOR_NAMES[mid]
            series.setdefault(name, {})[k] = float(angle) + TORSO_SHIFT.get(name, 0.0)
    motors = [m for m in MOTOR_NAMES.values() if m in series]
    ks = [k for k, _ in frames]
    rows = np.empty((len(ks), len(motors)))
    for j, m in enumerate(motors):
        known = series[m]
        value = known[min(known)]  # before a motor is first listed it holds its first value
        for i, k in enumerate(ks):
            value = known.get(k, value)
            rows[i, j] = value
    _clamp(rows, motors, torso_limits() if limits is None else limits, path)
    times = (np.array(ks) - ks[0]) * STEP
    return Move(times, tuple(motors), rows, 1.0 / STEP,
                {"name": path.stem, "source": f"KERAAL robot demonstration {path.name}",
                 "conversion": "elbows +90 (poppy-torso's zero), clamped to its limits",
                 "keraal_speed": doc.get("speed", {}),
                 "keraal_nb_temps": doc.get("nb_temps", len(ks))})


def _clamp(rows: np.ndarray, motors: list[str], limits: Limits, path: Path) -> None:
    """Clamp ``rows`` (samples x motors) in place to each motor's limits, logging what moved:
    a few KERAAL samples sit just past a stop (straight elbows by up to 1.2 degrees), and
    the upper-arm rotations of rotationTronc* go past arm_z's +-90, where a Torso stops."""
    clamped = []
    for j, motor in enumerate(motors):
        lo, hi = limits[motor]
        column = rows[:, j]
        past = np.maximum(lo - column, column - hi)
        count = int((past > 0).sum())
        if count:
            clamped.append(f"{motor} {count} sample{'s' * (count > 1)} by up to "
                           f"{past.max():.1f} deg")
            np.clip(column, lo, hi, out=column)
    if clamped:
        log.info("%s: clamped to poppy-torso's motor limits: %s", path.name, ", ".join(clamped))


def read_keraal_exercise(path: str | Path, nb_temps: dict[str, int]) -> Exercise:
    """A KERAAL ``exo/*Kine.json`` as an Exercise; ``nb_temps`` = steps of each move."""
    path = Path(path)
    doc = read_json_object(path)
    count = doc.get("nb_fichiers")
    if not isinstance(count, int) or count < 1:
        raise MotionError(path, "must be a positive integer", where="key 'nb_fichiers'")
    segments: list[tuple[str | None, float, float, int]] = []  # (move, pause, speed, steps)
    for n in range(1, count + 1):
        entry = doc.get(f"fichier{n}")
        if not isinstance(entry, dict) or not isinstance(entry.get("namefile"), str):
            raise MotionError(path, "missing or without 'namefile'", where=f"key 'fichier{n}'")
        move = entry["namefile"]
        if move not in nb_temps:
            raise MotionError(path, f"move {move!r} not found in mov/", where=f"fichier{n}")
        vitesse = entry.get("vitesse", NORMAL_VITESSE)
        pause = entry.get("pause", 0)
        if not all(isinstance(v, (int, float)) and v >= 0 for v in (vitesse, pause)) \
                or vitesse == 0:
            raise MotionError(path, "pause must be >= 0 and vitesse > 0", where=f"fichier{n}")
        segments.append((move, 0.0, vitesse / NORMAL_VITESSE, nb_temps[move]))
        if pause:
            segments.append((None, float(pause), 1.0, int(round(pause))))
    description = doc.get("description", {})
    if not isinstance(description, dict):
        raise MotionError(path, "must map timeline steps to cue sounds", where="key 'description'")
    for key in description:
        if not key.isdigit():
            raise MotionError(path, "a cue's key is its step on the timeline (0, 1, ...)",
                              where=f"description[{key!r}]")
    cues: list[list[Cue]] = [[] for _ in segments]
    for key, sound in sorted(description.items(), key=lambda kv: int(kv[0])):
        name = str(sound).removesuffix(".mp3")
        if name not in CUE_PHRASES:
            raise MotionError(path, f"unknown cue {sound!r} (add it to CUE_PHRASES)",
                              where=f"description[{key!r}]")
        step, start = int(key), 0
        for i, (_, _, _, steps) in enumerate(segments):
            if step < start + steps or i == len(segments) - 1:
                at = (step - start) * STEP
                if segments[i][0] is None:
                    at = min(at, segments[i][1])
                cues[i].append(Cue(max(at, 0.0), CUE_PHRASES[name]))
                break
            start += steps
    instructions = []
    for i, word in enumerate(doc.get("instructions", [])):
        if word not in INSTRUCTION_PHRASES:
            raise MotionError(path, f"unknown instruction {word!r}", where=f"instructions[{i}]")
        instructions.append(INSTRUCTION_PHRASES[word])
    name, title = EXERCISES.get(path.stem, (path.stem, ""))
    steps = tuple(Step(move=m, speed=s, cues=tuple(c)) if m else Step(pause=p, cues=tuple(c))
                  for (m, p, s, _), c in zip(segments, cues))
    return Exercise(name, steps, title, tuple(instructions),
                    f"KERAAL robot exercise {path.name}")


def import_keraal(source: str | Path, directory: str | Path = MOTIONS_DIR) -> list[Path]:
    """Import every move of ``source``/mov and exercise of ``source``/exo into ``directory``."""
    source = Path(source)
    move_files = sorted((source / "mov").glob("*.json"))
    if not move_files:
        raise MotionError(source / "mov", "no KERAAL move files (*.json) here")
    written, nb_temps, limits = [], {}, torso_limits()
    for f in move_files:
        move = read_keraal_move(f, limits)
        nb_temps[f.stem] = int(move.meta["keraal_nb_temps"])
        written.append(save_move(move, f.stem, directory))
    for f in sorted((source / "exo").glob("*Kine.json")):
        written.append(save_exercise(read_keraal_exercise(f, nb_temps), directory))
    log.info("imported %d KERAAL files from %s into %s", len(written), source, directory)
    return written
