"""The Kinect v2 skeleton: the joint set used everywhere in the project.

Every skeleton source (KERAAL and KIMORE files, the project's own recordings, live sensors)
is mapped to the 25 joints of Kinect v2, in Kinect's order, so that features, models and the
wire format share one joint numbering.
"""

from __future__ import annotations

from enum import IntEnum


class Joint(IntEnum):
    """Kinect v2 joints, numbered as the Kinect SDK (JointType) numbers them."""

    SpineBase = 0
    SpineMid = 1
    Neck = 2
    Head = 3
    ShoulderLeft = 4
    ElbowLeft = 5
    WristLeft = 6
    HandLeft = 7
    ShoulderRight = 8
    ElbowRight = 9
    WristRight = 10
    HandRight = 11
    HipLeft = 12
    KneeLeft = 13
    AnkleLeft = 14
    FootLeft = 15
    HipRight = 16
    KneeRight = 17
    AnkleRight = 18
    FootRight = 19
    SpineShoulder = 20
    HandTipLeft = 21
    ThumbLeft = 22
    HandTipRight = 23
    ThumbRight = 24


N_JOINTS = len(Joint)
JOINT_NAMES: tuple[str, ...] = tuple(j.name for j in Joint)

# Parent of each joint in Kinect v2's hierarchy (SpineBase is the root). A joint's
# orientation has its local y axis along the bone from its parent to it; the root's y axis
# points to its child SpineMid.
PARENT: dict[Joint, Joint] = {
    Joint.SpineMid: Joint.SpineBase,
    Joint.SpineShoulder: Joint.SpineMid,
    Joint.Neck: Joint.SpineShoulder,
    Joint.Head: Joint.Neck,
    Joint.ShoulderLeft: Joint.SpineShoulder,
    Joint.ElbowLeft: Joint.ShoulderLeft,
    Joint.WristLeft: Joint.ElbowLeft,
    Joint.HandLeft: Joint.WristLeft,
    Joint.HandTipLeft: Joint.HandLeft,
    Joint.ThumbLeft: Joint.WristLeft,
    Joint.ShoulderRight: Joint.SpineShoulder,
    Joint.ElbowRight: Joint.ShoulderRight,
    Joint.WristRight: Joint.ElbowRight,
    Joint.HandRight: Joint.WristRight,
    Joint.HandTipRight: Joint.HandRight,
    Joint.ThumbRight: Joint.WristRight,
    Joint.HipLeft: Joint.SpineBase,
    Joint.KneeLeft: Joint.HipLeft,
    Joint.AnkleLeft: Joint.KneeLeft,
    Joint.FootLeft: Joint.AnkleLeft,
    Joint.HipRight: Joint.SpineBase,
    Joint.KneeRight: Joint.HipRight,
    Joint.AnkleRight: Joint.KneeRight,
    Joint.FootRight: Joint.AnkleRight,
}

# Joints at the end of a chain: Kinect v2 reports no orientation for them (all-zero quaternion).
END_JOINTS: frozenset[Joint] = frozenset(
    {Joint.Head, Joint.FootLeft, Joint.FootRight, Joint.HandTipLeft, Joint.ThumbLeft,
     Joint.HandTipRight, Joint.ThumbRight}
)

# The 11 upper-body joints of the analysis (KERAAL, IRC 2018), grouped by body part.
BODY_PARTS: dict[str, tuple[Joint, ...]] = {
    "spine": (Joint.SpineMid, Joint.SpineShoulder, Joint.Neck),
    "left_arm": (Joint.ShoulderLeft, Joint.ElbowLeft, Joint.WristLeft, Joint.HandLeft),
    "right_arm": (Joint.ShoulderRight, Joint.ElbowRight, Joint.WristRight, Joint.HandRight),
}
UPPER_BODY: tuple[Joint, ...] = tuple(j for part in BODY_PARTS.values() for j in part)


class Tracking(IntEnum):
    """Kinect's tracking state of a joint in a frame."""

    NOT_TRACKED = 0
    INFERRED = 1
    TRACKED = 2
