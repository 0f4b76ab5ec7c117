"""The link between the Kinect host and the robot: wire format, zenoh session, host, receiver.

Only ``wire`` is imported here; the zenoh-based modules import zenoh (the ``link`` extra).
"""

from poppy_coach.link.wire import Body, FrameError, SkeletonFrame, WireFrame, decode, encode

__all__ = ["Body", "FrameError", "SkeletonFrame", "WireFrame", "decode", "encode"]
