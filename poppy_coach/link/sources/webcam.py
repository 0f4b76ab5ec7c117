"""A webcam through MediaPipe's pose landmarker (the ``mediapipe`` extra, with OpenCV).

MediaPipe's world landmarks (metres, from the hips) are mapped to Kinect v2 joints by the
BlazePose mapping that reads KERAAL's BlazePose files; visibility gives tracking states.
The landmarker needs its model file (pose_landmarker_full.task from MediaPipe's site).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Iterator

import numpy as np

from poppy_coach.errors import InputError
from poppy_coach.link.sources.base import Capture, frame_from_positions, import_extra
from poppy_coach.recordings.blazepose import kinect_positions, tracking_states, world_to_camera
from poppy_coach.skeleton.frame import Frame


def webcam_frame(t: float, body_id: int, world_landmarks: np.ndarray, visibility: np.ndarray
                 ) -> Frame:
    """(33, 3) MediaPipe world landmarks and (33,) visibility at time t -> Frame."""
    positions = kinect_positions(world_to_camera(np.asarray(world_landmarks)[None]))[0]
    tracking = tracking_states(np.asarray(visibility)[None], 1)[0]
    return frame_from_positions(t, body_id, positions, tracking)


class WebcamSource:
    """People seen by camera ``index`` (MediaPipe numbers them 1, 2, ... per frame: it does
    not track identities, so the receiver should see one person)."""

    live = True

    def __init__(self, model: str | Path, index: int = 0, max_people: int = 1):
        cv2, mp, tasks, vision = import_extra("webcam", "mediapipe", "cv2", "mediapipe",
                                              "mediapipe.tasks.python",
                                              "mediapipe.tasks.python.vision")
        if not Path(model).is_file():
            raise InputError(model, "MediaPipe pose landmarker model file not found")
        self.name = f"webcam:{index}"
        self._cv2, self._mp = cv2, mp
        options = vision.PoseLandmarkerOptions(
            base_options=tasks.BaseOptions(model_asset_path=str(model)),
            running_mode=vision.RunningMode.VIDEO, num_poses=max_people)
        self._landmarker = vision.PoseLandmarker.create_from_options(options)
        self._camera = cv2.VideoCapture(index)
        if not self._camera.isOpened():
            raise InputError(self.name, "cannot open the camera")

    def captures(self) -> Iterator[Capture]:
        start = time.monotonic()
        while True:
            ok, bgr = self._camera.read()
            if not ok:
                return
            t = time.monotonic() - start
            image = self._mp.Image(image_format=self._mp.ImageFormat.SRGB,
                                   data=self._cv2.cvtColor(bgr, self._cv2.COLOR_BGR2RGB))
            result = self._landmarker.detect_for_video(image, int(t * 1000))
            bodies = tuple(
                webcam_frame(t, i + 1, [(lm.x, lm.y, lm.z) for lm in pose],
                            [lm.visibility for lm in pose])
                for i, pose in enumerate(result.pose_world_landmarks))
            yield Capture(t, bodies)

    def close(self) -> None:
        self._camera.release()
        self._landmarker.close()
