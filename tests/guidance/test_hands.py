"""Hand landmarks to hints on tests/data/hand_landmarks.json: hand-made frames in MediaPipe's
HandLandmarkerResult layout (``hand_landmarks``: hands x 21 landmarks at MediaPipe Hands' indices).

The hand: wrist (0.5, 0.8), the four finger MCPs at y 0.6 and x 0.44, 0.48, 0.52, 0.56; an extended
finger goes straight up to its tip at y 0.4, a curled one folds back to y 0.66. So the palm (the wrist
and the MCPs) is at (0.5, 0.64) and the index tip of a point at (0.44, 0.4). Frames 2-7 a fist, 9-10
two fingers (victory), 11-16 the index pointing, 17-26 the open hand moving up-left by (-0.25, -0.2)
in equal steps, 28-30 the open hand held still; no hand elsewhere.

With the default calibration (x_t = -60 y_g + 70, y_t = -14 x_g + 7) and the car at (100, 5) heading
north (pi / 2, so eq. 2 maps car (x_t, y_t) to world (100 - y_t, 5 + x_t)):
fist (0.5, 0.64) -> car (31.6, 0) -> world (100, 36.6); point (0.44, 0.4) -> car (46, 0.84) -> world
(99.16, 51); the sweep runs from car (31.6, 0) to (43.6, 3.5) -> world (100, 36.6) to (96.5, 48.6).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import torch

from codriver.guidance import gestures, hands

FIXTURE = Path(__file__).parent.parent / "data" / "hand_landmarks.json"
EGO = (100.0, 5.0, math.pi / 2)


def _frames():
    return [hands.first_hand(frame) for frame in json.loads(FIXTURE.read_text())["frames"]]


def test_poses_of_the_recorded_frames():
    frames = _frames()
    found = [f is not None for f in frames]
    assert found == [False] * 2 + [True] * 6 + [False] + [True] * 18 + [False] + [True] * 3 + [False]
    poses = hands.hand_pose(torch.stack([f for f in frames if f is not None])).tolist()
    assert poses == [hands.FIST] * 6 + [hands.OTHER] * 2 + [hands.POINT] * 6 + [hands.OPEN] * 13
    torch.testing.assert_close(hands.pose_point_uv(frames[2], torch.tensor(hands.FIST)), torch.tensor([0.5, 0.64]))
    with pytest.raises(ValueError, match="21 landmarks"):
        hands.landmarks_of(json.loads(FIXTURE.read_text())["frames"][2]["hand_landmarks"][0][:20])


def test_the_sequence_gives_the_hand_computed_hints():
    tracker = hands.HandGestures(slot=0)
    given = [(i, hint) for i, f in enumerate(_frames()) for hint in tracker.update(f, *EGO)]
    assert [i for i, _ in given] == [6, 15, 27]  # the 5th frame of the fist, of the point; the sweep once it ends
    (_, avoid), (_, goal), (_, sketch) = given
    assert isinstance(avoid, gestures.AvoidObstacle) and isinstance(goal, gestures.Destination)
    assert (avoid.x_m, avoid.y_m) == pytest.approx((100.0, 36.6), abs=1e-4)
    assert (goal.x_m, goal.y_m) == pytest.approx((99.16, 51.0), abs=1e-4)
    assert isinstance(sketch, gestures.Trajectory) and sketch.slot == 0
    start, end = torch.tensor([100.0, 36.6]), torch.tensor([96.5, 48.6])  # a straight sweep: even steps along it
    expected = start + torch.linspace(0, 1, gestures.SKETCH_POINTS)[:, None] * (end - start)
    torch.testing.assert_close(torch.tensor(sketch.points_xy), expected, atol=1e-4, rtol=0)


def test_a_short_sweep_or_a_brief_pose_gives_nothing():
    frames = _frames()
    tracker = hands.HandGestures(hands.HandConfig(hold_frames=7), slot=None)
    assert not any(tracker.update(f, *EGO) for f in frames[:17])  # six fist and six point frames: under 7
    still = hands.HandGestures()
    assert not any(still.update(f, *EGO) for f in frames[28:] + [None])  # an open hand that did not move


def test_a_pose_that_ends_a_sweep_gives_both_hints():
    frames = _frames()
    tracker = hands.HandGestures(hands.HandConfig(hold_frames=1))
    for f in frames[17:27]:
        tracker.update(f, *EGO)
    ended = tracker.update(frames[2], *EGO)  # a fist right after the sweep, counted at once
    assert [type(h) for h in ended] == [gestures.Trajectory, gestures.AvoidObstacle]
