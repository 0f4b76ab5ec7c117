"""Azure Kinect body tracking through pykinect-azure (the ``azure`` extra).

The Azure Kinect body tracker has 32 joints, in millimetres, in the depth camera's frame
(x right, y down, z forward). They become Kinect v2 joints in metres in Kinect's frame (x to
the sensor's left, y up). Azure's joint frames follow another axis convention than Kinect
v2's, so orientations are derived from the positions, with Kinect's convention.
"""

from __future__ import annotations

from typing import Iterator

import numpy as np

from poppy_coach.link.sources.base import Capture, frame_from_positions, import_extra
from poppy_coach.skeleton.frame import Frame
from poppy_coach.skeleton.joints import N_JOINTS, Joint, Tracking

AZURE_JOINTS = 32
# Kinect v2 joint <- Azure Kinect joint (k4abt_joint_id_t numbers).
AZURE_FOR_KINECT: dict[Joint, int] = {
    Joint.SpineBase: 0,  # PELVIS
    Joint.SpineMid: 1,  # SPINE_NAVEL
    Joint.SpineShoulder: 2,  # SPINE_CHEST
    Joint.Neck: 3,  # NECK
    Joint.ShoulderLeft: 5, Joint.ElbowLeft: 6, Joint.WristLeft: 7, Joint.HandLeft: 8,
    Joint.HandTipLeft: 9, Joint.ThumbLeft: 10,
    Joint.ShoulderRight: 12, Joint.ElbowRight: 13, Joint.WristRight: 14, Joint.HandRight: 15,
    Joint.HandTipRight: 16, Joint.ThumbRight: 17,
    Joint.HipLeft: 18, Joint.KneeLeft: 19, Joint.AnkleLeft: 20, Joint.FootLeft: 21,
    Joint.HipRight: 22, Joint.KneeRight: 23, Joint.AnkleRight: 24, Joint.FootRight: 25,
    Joint.Head: 26,
}
_INDEX = np.array([AZURE_FOR_KINECT[Joint(j)] for j in range(N_JOINTS)])
# k4abt confidence: NONE 0, LOW 1 (predicted), MEDIUM 2 (tracked), HIGH 3.
_TRACKING = np.array([Tracking.NOT_TRACKED, Tracking.INFERRED, Tracking.TRACKED,
                      Tracking.TRACKED], dtype=np.uint8)


def azure_frame(t: float, body_id: int, joints: np.ndarray) -> Frame:
    """(32, 8) pykinect-azure joints (x, y, z mm, qw, qx, qy, qz, confidence) at time t."""
    joints = np.asarray(joints, dtype=float)
    if joints.shape != (AZURE_JOINTS, 8):
        raise ValueError(f"Azure Kinect joints have shape {joints.shape}, expected (32, 8)")
    mm = joints[_INDEX, :3]
    positions = np.stack([-mm[:, 0], -mm[:, 1], mm[:, 2]], axis=1) / 1000.0
    confidence = np.clip(joints[_INDEX, 7].astype(int), 0, 3)
    return frame_from_positions(t, int(body_id), positions, _TRACKING[confidence])


class AzureKinectSource:
    """Bodies from an Azure Kinect's body tracker (30 fps)."""

    live = True
    name = "azure"

    def __init__(self) -> None:
        (pykinect,) = import_extra("azure", "azure", "pykinect_azure")
        pykinect.initialize_libraries(track_body=True)
        config = pykinect.default_configuration
        config.color_resolution = pykinect.K4A_COLOR_RESOLUTION_OFF
        config.depth_mode = pykinect.K4A_DEPTH_MODE_NFOV_UNBINNED
        self._device = pykinect.start_device(config=config)
        self._tracker = pykinect.start_body_tracker()

    def captures(self) -> Iterator[Capture]:
        while True:
            self._device.update()
            frame = self._tracker.update()
            t = frame.get_device_timestamp_usec() / 1e6
            bodies = tuple(azure_frame(t, frame.get_body_id(i), frame.get_body(i).numpy())
                           for i in range(frame.get_num_bodies()))
            yield Capture(t, bodies)

    def close(self) -> None:
        self._device.close()
