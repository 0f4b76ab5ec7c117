"""Forward kinematics of the Poppy Torso from poppy-torso's own URDF.

The URDF is read with the standard library's ``xml.etree``, and the kinematic tree is
computed here with numpy, not with ikpy (installed with pypot): ikpy builds one serial
chain per end effector and evaluates it one pose at a time, whereas the Torso is a tree (two
arms and a head on one chest) and a move is hundreds of poses, computed here at once; and
pypot's own ikpy chains of the Torso do not build under numpy 2 (docs/robot.md).

Frames. The URDF's base frame: x the robot's left, -y its front, z up. Its joint zero is
the CAD pose, arms stretched out to the sides; the motor angles of moves (pypot's
``present_position``, degrees, with poppy-torso's offsets) have their zero with the upper
arms hanging and the forearms forward, and the KERAAL robot (whose moves ship in motions/)
gives the left and right arm the same sign for the same motion (parts.mirror_sign).
``JOINT_MAP`` turns motor angles into URDF angles, q = sign * (angle + offset); it was set
and is checked (tests/test_kinematics.py) on poses whose meaning is known: zero = upper arms
hanging, forearms forward, elbow_y +90 = arm straight, shoulder_y -90 = upper arm forward,
shoulder_x +90 (left) / -90 (right) = upper arm out to the side, abs_z > 0 = the
trunk turned to the robot's left, bust_x > 0 = leaning to its right (the KERAAL flank
stretch raises the left arm and leans away from it), bust_y > 0 = leaning forward, and
every mirrored pose giving the mirrored body. Of the four sign/offset sets per arm that
give those poses (equivalent up to half turns), the one kept puts the KERAAL moves inside
the URDF's limits of shoulder_y and elbow_y. pypot's own conversion for ikpy, (angle +
config offset) * config direction, is the same but for r_shoulder_x, bust_x and head_y,
whose signs it flips: its zero pose has the right arm straight up, so it is not used.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from poppy_coach.errors import InputError
from poppy_coach.robot.connection import poppy_torso_dir

# URDF angle = sign * (motor angle + offset), degrees.
JOINT_MAP: dict[str, tuple[float, float]] = {
    "abs_z": (1.0, 0.0), "bust_y": (-1.0, 0.0), "bust_x": (1.0, 0.0),
    "head_z": (1.0, 0.0), "head_y": (1.0, 0.0),  # the head enters no feature
    "l_shoulder_y": (1.0, 90.0), "l_shoulder_x": (-1.0, -90.0),
    "l_arm_z": (-1.0, 0.0), "l_elbow_y": (1.0, -90.0),
    "r_shoulder_y": (-1.0, 90.0), "r_shoulder_x": (1.0, 90.0),
    "r_arm_z": (-1.0, 0.0), "r_elbow_y": (-1.0, -90.0),
}
_MOVING = ("revolute", "continuous")


class UrdfError(InputError):
    """A URDF file that cannot be used, naming the element at fault."""


@dataclass(frozen=True)
class UrdfJoint:
    """One joint: the child link's frame is parent frame @ origin @ Rot(axis, angle)."""

    name: str
    kind: str  # "revolute", "continuous" or "fixed"
    parent: str
    child: str
    origin: np.ndarray  # (4, 4)
    axis: np.ndarray  # (3,) unit vector, in the child frame


@dataclass(frozen=True)
class KinematicTree:
    """The joints of a URDF, parents before children, from one root link."""

    root: str
    joints: tuple[UrdfJoint, ...]
    source: str = ""

    @property
    def links(self) -> tuple[str, ...]:
        return (self.root,) + tuple(j.child for j in self.joints)

    @property
    def moving_joints(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints if j.kind in _MOVING)

    def link_frames(self, angles: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """{link: (T, 4, 4)} pose of every link in the root frame, for joint angles
        {joint: (T,) radians} (joints not given stay at 0)."""
        lengths = {np.shape(a) for a in angles.values()}
        if len(lengths) > 1:
            raise ValueError(f"joint angle series of different shapes: {sorted(lengths)}")
        n = lengths.pop()[0] if lengths else 1
        unknown = set(angles) - set(self.moving_joints)
        if unknown:
            raise ValueError(f"no such moving joint in {self.source}: {', '.join(sorted(unknown))}")
        frames = {self.root: np.broadcast_to(np.eye(4), (n, 4, 4))}
        for joint in self.joints:
            local = np.broadcast_to(joint.origin, (n, 4, 4))
            if joint.kind in _MOVING and joint.name in angles:
                turn = np.zeros((n, 4, 4))
                turn[:, 3, 3] = 1.0
                rotvec = np.asarray(angles[joint.name], dtype=float)[:, None] * joint.axis
                turn[:, :3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
                local = local @ turn
            frames[joint.child] = frames[joint.parent] @ local
        return frames


def _floats(element: ET.Element | None, key: str, default: str, count: int, where: str,
            source: Path) -> np.ndarray:
    text = default if element is None else element.get(key, default)
    try:
        values = np.array([float(v) for v in text.split()])
    except ValueError:
        values = np.zeros(0)
    if values.shape != (count,) or not np.isfinite(values).all():
        raise UrdfError(source, f"{key} must be {count} numbers, not {text!r}", where=where)
    return values


def read_urdf(path: str | Path) -> KinematicTree:
    """The kinematic tree of a URDF file (links, joints, origins, axes)."""
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except FileNotFoundError:
        raise UrdfError(path, "no such file") from None
    except ET.ParseError as e:
        raise UrdfError(path, f"not XML: {e}") from None
    if root.tag != "robot":
        raise UrdfError(path, f"not a URDF (root element <{root.tag}>, expected <robot>)")
    links = {link.get("name") for link in root.findall("link")}
    joints: dict[str, UrdfJoint] = {}
    for element in root.findall("joint"):
        name = element.get("name") or ""
        where = f"joint {name!r}"
        kind = element.get("type", "")
        if kind not in _MOVING + ("fixed",):
            raise UrdfError(path, f"joint type {kind!r} not supported (revolute, continuous "
                                  f"or fixed)", where=where)
        parent, child = element.find("parent"), element.find("child")
        if parent is None or child is None or parent.get("link") not in links \
                or child.get("link") not in links:
            raise UrdfError(path, "parent and child must name links of the file", where=where)
        origin = element.find("origin")
        matrix = np.eye(4)
        matrix[:3, 3] = _floats(origin, "xyz", "0 0 0", 3, where, path)
        # URDF rpy: roll about x, then pitch about y, then yaw about z, all fixed axes.
        matrix[:3, :3] = Rotation.from_euler("xyz", _floats(origin, "rpy", "0 0 0", 3, where,
                                                             path)).as_matrix()
        axis = _floats(element.find("axis"), "xyz", "1 0 0", 3, where, path)
        if kind in _MOVING and np.linalg.norm(axis) < 1e-9:
            raise UrdfError(path, "axis must not be zero", where=where)
        axis = axis / max(np.linalg.norm(axis), 1e-12)
        joints[name] = UrdfJoint(name, kind, parent.get("link"), child.get("link"), matrix, axis)
    children = {j.child for j in joints.values()}
    roots = sorted(links - children)
    if len(roots) != 1 or len(children) != len(joints):
        raise UrdfError(path, f"not a tree: root links {roots}, {len(joints)} joints for "
                              f"{len(children)} child links")
    ordered, reached = [], {roots[0]}
    pending = list(joints.values())
    while pending:
        ready = [j for j in pending if j.parent in reached]
        if not ready:
            raise UrdfError(path, "links not connected to the root: "
                                  + ", ".join(sorted(j.child for j in pending)))
        for j in ready:
            ordered.append(j)
            reached.add(j.child)
            pending.remove(j)
    return KinematicTree(roots[0], tuple(ordered), str(path))


def poppy_torso_urdf() -> Path:
    """poppy-torso's URDF, found without importing the package (which imports pypot)."""
    directory = poppy_torso_dir()
    if directory is None:
        raise UrdfError(None, "poppy-torso is not installed (pip install -e '.[robot]')")
    return directory / "poppy_torso.urdf"


def urdf_angles(motors: tuple[str, ...] | list[str], degrees: np.ndarray,
                joint_map: dict[str, tuple[float, float]] = JOINT_MAP) -> dict[str, np.ndarray]:
    """Motor angles (T, M) degrees, as moves hold them -> {URDF joint: (T,) radians}.

    Motors without a URDF joint (the KERAAL robot's wrists) are left out; URDF joints
    without a motor in the move stay at the motor angle 0 (their rest).
    """
    degrees = np.asarray(degrees, dtype=float).reshape(-1, len(motors))
    out = {}
    for name, (sign, offset) in joint_map.items():
        angle = degrees[:, list(motors).index(name)] if name in motors \
            else np.zeros(len(degrees))
        out[name] = np.radians(sign * (angle + offset))
    return out
