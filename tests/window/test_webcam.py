"""guidance=hands without a camera: without the gesture extra the error names it; with it, a missing
landmarker model is named before any camera opens. (The landmarks-to-hints mapping is tested without
MediaPipe in tests/guidance/test_hands.py.)"""

from __future__ import annotations

import importlib.util

import pytest

from codriver.drive import DriveArgs, session_env_and_policy
from codriver.window.humans import live_human
from codriver.window.webcam import WebcamGuidance

HAVE_MEDIAPIPE = all(importlib.util.find_spec(name) is not None for name in ("mediapipe", "cv2"))


@pytest.fixture
def guided():
    env, controller, _, _ = session_env_and_policy(DriveArgs(env="overtake", policy="guided"))
    return live_human("keyboard", env, size_px=64), controller


@pytest.mark.skipif(HAVE_MEDIAPIPE, reason="the gesture extra is installed: the error for its absence cannot show")
def test_without_the_extra_the_error_names_it(guided, tmp_path):
    human, controller = guided
    with pytest.raises(ImportError, match=r"codriver\[gesture\]"):
        WebcamGuidance(human.window, controller, tmp_path / "hand_landmarker.task")


def test_a_missing_model_file_is_named(guided, tmp_path):
    pytest.importorskip("mediapipe", reason="MediaPipe comes with the gesture extra: pip install 'codriver[gesture]'")
    human, controller = guided
    with pytest.raises(ValueError, match=r"hand_model=.*missing\.task: not a file"):
        WebcamGuidance(human.window, controller, tmp_path / "missing.task")
