"""Gesture hints: what the driver points at, projected onto the ground and into the world frame
(the gesture-guidance paper, eqs. 1-2), and the arm sketch turned into a smooth B-spline trajectory.

The hint objects (``AvoidObstacle``, ``Destination``, ``Trajectory``, ``SpeedUp``, ``SlowDown``, ``Stop``,
``LaneChange``) are what a pointing interface hands to ``GuidedController.give``: world points in metres
(or, for ``Trajectory``, the six arm landmarks already in the world frame), one slot or all.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from scipy.interpolate import BSpline

SKETCH_POINTS = 6
"""Landmarks of a trajectory sketch: the elbow joint and five points up to the middle finger."""


def ground_projection(uv: torch.Tensor, scale: torch.Tensor, offset: torch.Tensor) -> torch.Tensor:
    """Eq. 1: car-frame ground point (x_t, y_t) [..., 2] of landmarks (x_g, y_g) = ``uv`` [..., 2] in image
    coordinates: x_t = c1 y_g + q1, y_t = c2 x_g + q2, with ``scale`` = (c1, c2), ``offset`` = (q1, q2)."""
    if uv.shape[-1] != 2:
        raise ValueError(f"uv must be [..., 2] (x_g, y_g), got shape {tuple(uv.shape)}")
    return torch.stack([scale[..., 0] * uv[..., 1], scale[..., 1] * uv[..., 0]], -1) + offset


def car_to_world(xy_car: torch.Tensor, ego_x_m, ego_y_m, ego_yaw_rad) -> torch.Tensor:
    """Eq. 2: world points [..., 2] of car-frame points ``xy_car`` [..., 2] (x forward, y left) of a car at
    (ego_x_m, ego_y_m) heading ``ego_yaw_rad`` (tensors broadcasting to [...])."""
    c, s = torch.cos(ego_yaw_rad), torch.sin(ego_yaw_rad)
    x, y = xy_car[..., 0], xy_car[..., 1]
    return torch.stack([c * x - s * y + ego_x_m, s * x + c * y + ego_y_m], -1)


def world_to_car(xy_world: torch.Tensor, ego_x_m, ego_y_m, ego_yaw_rad) -> torch.Tensor:
    """The inverse of ``car_to_world``."""
    c, s = torch.cos(ego_yaw_rad), torch.sin(ego_yaw_rad)
    dx, dy = xy_world[..., 0] - ego_x_m, xy_world[..., 1] - ego_y_m
    return torch.stack([c * dx + s * dy, -s * dx + c * dy], -1)


def sketch_in_car_frame(landmarks_uv: torch.Tensor, scale: torch.Tensor, offset: torch.Tensor) -> torch.Tensor:
    """[..., 6, 2] car-frame control points of an arm sketch: the landmarks taken relative to the elbow
    (landmark 0, the origin of the others) and projected by eq. 1."""
    if landmarks_uv.shape[-2:] != (SKETCH_POINTS, 2):
        raise ValueError(f"a sketch is [..., {SKETCH_POINTS}, 2] landmarks, got shape {tuple(landmarks_uv.shape)}")
    return ground_projection(landmarks_uv - landmarks_uv[..., :1, :], scale, offset)


def bspline_basis(n_control: int, n_samples: int, degree: int = 3) -> torch.Tensor:
    """[n_samples, n_control] basis matrix of the clamped uniform B-spline of ``degree`` (scipy's
    ``BSpline.design_matrix``), sampled evenly in its parameter: the curve starts at the first control
    point, ends at the last, and stays in their convex hull."""
    if n_control <= degree:
        raise ValueError(f"a degree-{degree} B-spline needs more than {degree} control points, got {n_control}")
    inner = np.linspace(0.0, 1.0, n_control - degree + 1)
    knots = np.concatenate([np.zeros(degree), inner, np.ones(degree)])
    u = np.linspace(0.0, 1.0, n_samples)
    return torch.from_numpy(BSpline.design_matrix(u, knots, degree).toarray()).to(torch.float32)


def sketch_trajectory(control_xy: torch.Tensor, n_samples: int = 32, degree: int = 3) -> torch.Tensor:
    """[..., n_samples, 2] points of the smooth trajectory a sketch's control points [..., C, 2] shape."""
    basis = bspline_basis(control_xy.shape[-2], n_samples, degree).to(control_xy)
    return basis @ control_xy


def resample_path(path_xy: torch.Tensor, n_points: int = SKETCH_POINTS) -> torch.Tensor:
    """[n_points, 2] points evenly spaced by arc length along the polyline ``path_xy`` [N, 2] (a mouse drag,
    a hand sweep), its first and last point included: the control points of a sketch."""
    if path_xy.dim() != 2 or path_xy.shape[-1] != 2 or path_xy.shape[0] < 2:
        raise ValueError(f"a path is [N >= 2, 2] points, got shape {tuple(path_xy.shape)}")
    arc = torch.cat([path_xy.new_zeros(1), torch.linalg.vector_norm(path_xy.diff(dim=0), dim=-1).cumsum(0)])
    if float(arc[-1]) <= 0.0:
        raise ValueError("a path of zero length has no direction to sketch")
    at = torch.linspace(0.0, float(arc[-1]), n_points, dtype=path_xy.dtype, device=path_xy.device)
    segment = (torch.searchsorted(arc, at, right=True) - 1).clamp(0, path_xy.shape[0] - 2)
    length = (arc[segment + 1] - arc[segment]).clamp(min=1e-12)
    t = ((at - arc[segment]) / length).clamp(0.0, 1.0)[:, None]
    return path_xy[segment] * (1.0 - t) + path_xy[segment + 1] * t


@dataclass(frozen=True)
class AvoidObstacle:
    """Shared perception (fist): a world point (m) the car must keep away from."""

    x_m: float
    y_m: float
    slot: int | None = None


@dataclass(frozen=True)
class Destination:
    """Shared decision (index finger): a world point (m) the car should head for."""

    x_m: float
    y_m: float
    slot: int | None = None


@dataclass(frozen=True)
class Trajectory:
    """Shared planning (arm): the six sketch control points in the world frame, [[x_m, y_m]] * 6."""

    points_xy: tuple
    slot: int | None = None


@dataclass(frozen=True)
class SpeedUp:
    """Palm up: raise the goal speed by the controller's ``speed_step_mps``."""

    slot: int | None = None


@dataclass(frozen=True)
class SlowDown:
    """Palm down: lower the goal speed by the controller's ``speed_step_mps``."""

    slot: int | None = None


@dataclass(frozen=True)
class Stop:
    """Fist held: goal speed 0 until a ``SpeedUp``."""

    slot: int | None = None


@dataclass(frozen=True)
class LaneChange:
    """Hand swept sideways: +1 one lane left, -1 one lane right."""

    direction: int
    slot: int | None = None

    def __post_init__(self) -> None:
        if self.direction not in (-1, 1):
            raise ValueError(f"LaneChange.direction must be -1 (right) or +1 (left), got {self.direction}")


HINTS = (AvoidObstacle, Destination, Trajectory, SpeedUp, SlowDown, Stop, LaneChange)
