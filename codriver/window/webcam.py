"""``codriver-drive policy=guided guidance=hands``: the driver's hand before a webcam guides the
controller. Each window tick (in its idle time) one camera frame goes through MediaPipe's hand
landmarker (the ``gesture`` extra: ``pip install 'codriver[gesture]'``, and its ``hand_landmarker.task``
model file, which MediaPipe publishes with its hand landmarker guide); the first hand's landmarks go
to ``guidance.hands.HandGestures`` with the car's pose of that frame, and each hint it gives goes
through the window's ``PointingInterface`` (to the controller, the log and the screen), so the mouse
keeps working beside the hand.
"""

from __future__ import annotations

from pathlib import Path

from codriver.guidance.hands import HandConfig, HandGestures, first_hand
from codriver.guidance.hint_log import HintLog
from codriver.window.pointing import PointingInterface


def import_mediapipe():
    """(mediapipe, cv2), or an ImportError naming the extra that installs them."""
    try:
        import cv2
        import mediapipe
    except ImportError as error:
        raise ImportError("guidance=hands needs mediapipe and OpenCV: pip install 'codriver[gesture]'") from error
    return mediapipe, cv2


class WebcamGuidance:
    """Hints from the hand before camera ``camera`` (an OpenCV device index) to ``controller``,
    landmarks by MediaPipe's hand landmarker from ``model_path`` (module docstring); ``cfg`` is the
    camera's calibration (eq. 1) and the gesture filter (None: ``HandConfig``'s defaults)."""

    def __init__(
        self,
        window,
        controller,
        model_path,
        *,
        camera: int = 0,
        log: HintLog | None = None,
        cfg: HandConfig | None = None,
    ) -> None:
        mediapipe, cv2 = import_mediapipe()
        if model_path is None or not Path(model_path).is_file():
            raise ValueError(
                f"hand_model={model_path}: not a file; guidance=hands needs MediaPipe's hand landmarker model "
                "(hand_landmarker.task)"
            )
        from mediapipe.tasks.python import BaseOptions, vision

        self.mediapipe, self.cv2 = mediapipe, cv2
        self.capture = cv2.VideoCapture(camera)
        if not self.capture.isOpened():
            raise RuntimeError(f"camera={camera}: OpenCV cannot open this camera")
        options = vision.HandLandmarkerOptions(
            base_options=BaseOptions(model_asset_path=str(model_path)), running_mode=vision.RunningMode.VIDEO
        )
        self.landmarker = vision.HandLandmarker.create_from_options(options)
        self.pointing = PointingInterface(window, controller, log=log)
        self.window, self.env, self.slot = window, window.env, window.slot
        self.gestures = HandGestures(cfg or HandConfig(), slot=window.slot)
        self.frames = 0
        window.idle = self.poll

    @property
    def given(self) -> list:
        return self.pointing.given

    def poll(self, deadline_s: float) -> None:
        """One camera frame to landmarks to (maybe) a hint (``DriveWindow.idle``)."""
        ok, frame_bgr = self.capture.read()
        if not ok:
            return
        rgb = self.cv2.cvtColor(frame_bgr, self.cv2.COLOR_BGR2RGB)
        image = self.mediapipe.Image(image_format=self.mediapipe.ImageFormat.SRGB, data=rgb)
        self.frames += 1
        result = self.landmarker.detect_for_video(image, round(self.frames * 1000 * self.window.rate.period_s))
        car = self.env.drive_state.vehicle
        pose = car.x_m[self.slot], car.y_m[self.slot], car.yaw_rad[self.slot]
        for hint in self.gestures.update(first_hand(result), *pose):
            self.pointing.give(hint, "hands")

    def close(self) -> None:
        self.pointing.close()
        self.landmarker.close()
        self.capture.release()
