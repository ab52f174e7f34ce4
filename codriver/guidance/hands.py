"""Hand landmarks to gesture hints (the gesture-guidance paper, section II-A), without MediaPipe itself:
the 21 landmarks of MediaPipe Hands per frame (normalised image x, y in [0, 1] with y down, and z; its
published indices: 0 wrist, 1-4 thumb, 5-8 index MCP, PIP, DIP, tip, 9-12 middle, 13-16 ring, 17-20
pinky) become the paper's hints:

- a fist (no finger extended) -> ``AvoidObstacle`` at the fist's ground point (shared perception),
- the index finger pointing (only the index extended) -> ``Destination`` at the fingertip's ground
  point (shared decision),
- an open hand (all four fingers extended) swept -> ``Trajectory``: the palm's ground path while the
  hand stays open, six points evenly along it (shared planning; the paper sketches with the forearm,
  whose elbow MediaPipe Hands does not see, so the hand's sweep draws the path instead).

A ground point is eq. 1 (x_t = c1 y_g + q1 ahead of the car, y_t = c2 x_g + q2 to its left: the
camera's calibration) of the landmark, taken to the world by eq. 2 at the car's pose of that frame; the
fist and the palm are the mean of the wrist and the four finger MCPs. A finger is extended when its
tip is farther from the wrist than its PIP joint (in the image). As the paper filters the landmarks,
a fist or a point counts once it is held ``hold_frames`` frames (its hint: the mean ground point of
those frames) and gives nothing more until the pose changes; a sweep counts when the open hand, held
``hold_frames`` frames, closes or leaves after covering ``sweep_min_m`` on the ground.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import torch

from codriver.guidance import gestures

HAND_LANDMARKS = 21
WRIST = 0
FINGER_MCP = (5, 9, 13, 17)
"""MCP joints of the index, middle, ring and pinky fingers."""
FINGER_PIP = (6, 10, 14, 18)
FINGER_TIP = (8, 12, 16, 20)
INDEX_TIP = 8
PALM = (WRIST, *FINGER_MCP)
NO_HAND, OTHER, FIST, POINT, OPEN = range(5)
POSES = ("no hand", "other", "fist", "point", "open")


@dataclass(frozen=True)
class HandConfig:
    """Eq. 1's calibration (``scale`` (c1, c2), ``offset`` (q1, q2), in m per image unit and m) and the
    filter (module docstring). The defaults see a camera whose image top is 70 m ahead, its bottom 10 m
    ahead, its left edge 7 m left and its right edge 7 m right of the car."""

    scale: tuple = (-60.0, -14.0)
    offset: tuple = (70.0, 7.0)
    hold_frames: int = 5
    sweep_min_m: float = 8.0


def landmarks_of(hand: Sequence) -> torch.Tensor:
    """[21, 3] (x, y, z) of one hand's landmarks, as MediaPipe gives them (objects with ``x``, ``y``,
    ``z``) or as their JSON (mappings with those keys)."""
    if len(hand) != HAND_LANDMARKS:
        raise ValueError(f"a MediaPipe hand has {HAND_LANDMARKS} landmarks, got {len(hand)}")
    rows = [(p["x"], p["y"], p["z"]) if isinstance(p, Mapping) else (p.x, p.y, p.z) for p in hand]
    return torch.tensor(rows, dtype=torch.float32)


def first_hand(result) -> torch.Tensor | None:
    """The [21, 3] landmarks of the first hand of a hand landmarker result (``HandLandmarkerResult`` or
    its JSON: ``hand_landmarks`` a list of hands), None when it found no hand."""
    hands = result["hand_landmarks"] if isinstance(result, Mapping) else result.hand_landmarks
    return landmarks_of(hands[0]) if hands else None


def fingers_extended(landmarks: torch.Tensor) -> torch.Tensor:
    """[..., 4] bool: the index, middle, ring and pinky fingers of hands [..., 21, >= 2] extended (tip
    farther from the wrist than the PIP joint, in the image plane)."""
    if landmarks.shape[-2] != HAND_LANDMARKS:
        raise ValueError(f"hands are [..., {HAND_LANDMARKS}, 2 or 3] landmarks, got shape {tuple(landmarks.shape)}")
    uv = landmarks[..., :2]
    wrist = uv[..., WRIST : WRIST + 1, :]
    tip = torch.linalg.vector_norm(uv[..., list(FINGER_TIP), :] - wrist, dim=-1)
    pip = torch.linalg.vector_norm(uv[..., list(FINGER_PIP), :] - wrist, dim=-1)
    return tip > pip


def hand_pose(landmarks: torch.Tensor) -> torch.Tensor:
    """[...] int64 pose of hands [..., 21, >= 2]: FIST, POINT, OPEN or OTHER (module docstring)."""
    up = fingers_extended(landmarks)
    count = up.sum(-1)
    pose = torch.full(count.shape, OTHER, dtype=torch.int64, device=landmarks.device)
    pose = torch.where(count == 0, FIST, pose)
    pose = torch.where((count == 1) & up[..., 0], POINT, pose)
    return torch.where(count == 4, OPEN, pose)


def pose_point_uv(landmarks: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
    """[..., 2] the image point a pose shows: the index tip when pointing, the palm centre otherwise."""
    palm = landmarks[..., list(PALM), :2].mean(-2)
    return torch.where((pose == POINT)[..., None], landmarks[..., INDEX_TIP, :2], palm)


def ground_point(uv: torch.Tensor, ego_x_m, ego_y_m, ego_yaw_rad, cfg: HandConfig = HandConfig()) -> torch.Tensor:
    """[..., 2] world point (m) of image points ``uv`` [..., 2]: eq. 1 with ``cfg``'s calibration, then eq. 2."""
    car = gestures.ground_projection(uv, torch.tensor(cfg.scale, dtype=uv.dtype), torch.tensor(cfg.offset))
    return gestures.car_to_world(car, ego_x_m, ego_y_m, torch.as_tensor(ego_yaw_rad, dtype=uv.dtype))


class HandGestures:
    """Frame by frame, ``update(landmarks, ego pose)`` returns the hints the hand gives (module
    docstring): none, one, or a sweep that ended and the pose that ended it; hints are for env slot
    ``slot`` (None: every slot)."""

    def __init__(self, cfg: HandConfig = HandConfig(), slot: int | None = None) -> None:
        if cfg.hold_frames < 1:
            raise ValueError(f"HandConfig.hold_frames must be >= 1, got {cfg.hold_frames}")
        self.cfg, self.slot = cfg, slot
        self.pose = NO_HAND
        self.points: list[torch.Tensor] = []
        self.fired = False

    def update(self, landmarks: torch.Tensor | None, ego_x_m, ego_y_m, ego_yaw_rad) -> list:
        """One frame: the hand's [21, 3] landmarks (None: no hand) and the car's pose when it was taken."""
        pose = NO_HAND if landmarks is None else int(hand_pose(landmarks))
        hints = []
        if pose != self.pose:
            hints += self._sweep()
            self.pose, self.points, self.fired = pose, [], False
        if pose in (FIST, POINT, OPEN):
            uv = pose_point_uv(landmarks, torch.tensor(pose))
            self.points.append(ground_point(uv, ego_x_m, ego_y_m, ego_yaw_rad, self.cfg))
        if pose in (FIST, POINT) and not self.fired and len(self.points) >= self.cfg.hold_frames:
            self.fired = True
            x_m, y_m = torch.stack(self.points[-self.cfg.hold_frames :]).mean(0).tolist()
            kind = gestures.AvoidObstacle if pose == FIST else gestures.Destination
            hints.append(kind(x_m, y_m, slot=self.slot))
        return hints

    def _sweep(self) -> list:
        """[the Trajectory of the open hand's sweep that just ended], or [] if there was none or it was too short."""
        if self.pose != OPEN or len(self.points) < max(self.cfg.hold_frames, 2):
            return []
        path = torch.stack(self.points)
        if float(torch.linalg.vector_norm(path.diff(dim=0), dim=-1).sum()) < self.cfg.sweep_min_m:
            return []
        return [gestures.Trajectory(tuple(map(tuple, gestures.resample_path(path).tolist())), slot=self.slot)]
