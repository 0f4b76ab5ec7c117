"""``Frame``: one person's skeleton at one instant, the one frame type from the sensor to
the coach (docs/link.md, "One frame type").

A source makes a Frame for each person in view, the host sends them in one wire frame, the
receiver decodes them (views of the received bytes, not copies), follows one person and
hands that Frame on; the service posts it to the coach, which gives it to the live
assessor. Frames are checked where they enter the process, once: ``link.wire.decode`` for
the network (``encode`` refuses what it would reject), ``Recording`` for files; nothing
after checks them again.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False, slots=True)
class Frame:
    """One person at one instant, in the Kinect v2 joint set.

    t: capture time, seconds on the source's clock (sensor or recording time).
    positions (25, 3) metres, orientations (25, 4) unit quaternions w, x, y, z (zero where
    the sensor gives none), tracking (25,) uint8 ``Tracking`` states. Decoded frames hold
    read-only float32 views of the received bytes (copy them to keep or modify).
    orientations_derived: computed from the positions, not measured (the analysis then
    scores on positions only). body_id: the sensor's id of the person (several may be in
    view; the receiver follows one).
    """

    t: float
    positions: np.ndarray
    orientations: np.ndarray
    tracking: np.ndarray
    orientations_derived: bool = False
    body_id: int = 0
