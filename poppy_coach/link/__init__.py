"""The link between the Kinect host and the robot: wire format, zenoh session, host, receiver.

Only ``wire`` is imported here; ``keys`` needs no zenoh either (the button, the results
publisher and the remote control use it); the other modules import zenoh (the ``link`` extra).
"""

from poppy_coach.link.wire import FrameError, WireFrame, decode, encode

__all__ = ["FrameError", "WireFrame", "decode", "encode"]
