"""Named groups of motors (body parts) and the left/right symmetry of the Poppy Torso.

Motor names are pypot's Poppy Torso names; the four wrist motors of the KERAAL robot
(ids 45, 46, 55, 56) get names here, since no public configuration names them.
"""

from __future__ import annotations

from collections.abc import Iterable

HEAD = ("head_z", "head_y")
TRUNK = ("abs_z", "bust_y", "bust_x")
LEFT_ARM = ("l_shoulder_y", "l_shoulder_x", "l_arm_z", "l_elbow_y")
RIGHT_ARM = ("r_shoulder_y", "r_shoulder_x", "r_arm_z", "r_elbow_y")
LEFT_WRIST = ("l_wrist_y", "l_wrist_x")
RIGHT_WRIST = ("r_wrist_y", "r_wrist_x")

# Dynamixel ids of the KERAAL wrist motors, by name.
WRIST_IDS = {"l_wrist_y": 45, "l_wrist_x": 46, "r_wrist_y": 55, "r_wrist_x": 56}

PARTS: dict[str, tuple[str, ...]] = {
    "head": HEAD,
    "trunk": TRUNK,
    "left_arm": LEFT_ARM + LEFT_WRIST,
    "right_arm": RIGHT_ARM + RIGHT_WRIST,
    "both_arms": LEFT_ARM + LEFT_WRIST + RIGHT_ARM + RIGHT_WRIST,
}

# Sign of each joint under the left/right mirror (sagittal plane): rotations about the
# vertical and the front-back axes change sign, pitches keep it. Checked on the KERAAL
# robot's own mirrored moves (*Sym.json): abs_z, bust_x, head_z, shoulder_x, arm_z flip;
# bust_y, head_y, shoulder_y, elbow_y and the wrist motor 45/55 keep their sign. 46/56 never
# move in the data: assumed to be a roll, like shoulder_x.
_FLIPPED = {"abs_z", "bust_x", "head_z", "abs_x"}
_FLIPPED_SIDE = {"shoulder_x", "arm_z", "wrist_x"}


def motors_of(parts: Iterable[str], available: Iterable[str] | None = None) -> list[str]:
    """Motor names of the named parts (in order, without duplicates).

    With ``available`` given, motors not in it (e.g. the wrists on a plain Torso) are left out.
    """
    names: list[str] = []
    for part in parts:
        if part not in PARTS:
            raise ValueError(f"unknown body part {part!r} (choose from {', '.join(PARTS)})")
        names += [m for m in PARTS[part] if m not in names]
    if available is not None:
        keep = set(available)
        names = [m for m in names if m in keep]
    return names


def mirror_name(motor: str) -> str:
    """The motor on the other side (l_ <-> r_), or the same motor on the midline."""
    if motor.startswith("l_"):
        return "r_" + motor[2:]
    if motor.startswith("r_"):
        return "l_" + motor[2:]
    return motor


def mirror_sign(motor: str) -> float:
    """-1 if the joint's angle changes sign under the left/right mirror, else +1."""
    joint = motor[2:] if motor[:2] in ("l_", "r_") else motor
    return -1.0 if motor in _FLIPPED or joint in _FLIPPED_SIDE else 1.0
