"""Eqs. 1-2 (ground projection, car to world), the sketch's B-spline and the hint potentials, by hand."""

from __future__ import annotations

import math

import pytest
import torch

from codriver.guidance import gestures
from codriver.guidance.potentials import (
    PotentialConfig,
    destination_potential,
    obstacle_potential,
    trajectory_potential,
)


def test_ground_projection_eq1():
    uv = torch.tensor([[0.25, 0.5]])  # (x_g, y_g)
    out = gestures.ground_projection(uv, torch.tensor([40.0, -8.0]), torch.tensor([5.0, 4.0]))
    torch.testing.assert_close(out, torch.tensor([[40.0 * 0.5 + 5.0, -8.0 * 0.25 + 4.0]]))
    with pytest.raises(ValueError, match="uv must be"):
        gestures.ground_projection(torch.zeros(3), torch.ones(2), torch.zeros(2))


def test_car_to_world_eq2_and_its_inverse():
    world = gestures.car_to_world(torch.tensor([[10.0, 2.0]]), 100.0, 50.0, torch.tensor(math.pi / 2))
    torch.testing.assert_close(world, torch.tensor([[98.0, 60.0]]))
    back = gestures.world_to_car(world, 100.0, 50.0, torch.tensor(math.pi / 2))
    torch.testing.assert_close(back, torch.tensor([[10.0, 2.0]]))


def test_sketch_spline_is_clamped_smooth_and_in_the_hull():
    basis = gestures.bspline_basis(6, 50)
    torch.testing.assert_close(basis.sum(1), torch.ones(50))
    assert (basis >= 0).all()
    control = torch.tensor([[0.0, 0.0], [5.0, 0.0], [10.0, 1.0], [15.0, 3.0], [20.0, 3.5], [25.0, 3.5]])
    curve = gestures.sketch_trajectory(control[None], n_samples=50)[0]
    torch.testing.assert_close(curve[0], control[0])
    torch.testing.assert_close(curve[-1], control[-1])
    assert (curve[:, 0].diff() > 0).all() and curve[:, 1].min() >= 0 and curve[:, 1].max() <= 3.5
    line = gestures.sketch_trajectory(torch.linspace(0, 1, 6)[:, None] * torch.tensor([[3.0, 4.0]]), 20)
    torch.testing.assert_close(line[:, 1], line[:, 0] * 4.0 / 3.0)


def test_sketch_landmarks_take_the_elbow_as_origin():
    landmarks = torch.rand(6, 2) + 3.0
    car = gestures.sketch_in_car_frame(landmarks, torch.tensor([10.0, 10.0]), torch.tensor([2.0, 0.0]))
    torch.testing.assert_close(car[0], torch.tensor([2.0, 0.0]))
    with pytest.raises(ValueError, match="6, 2"):
        gestures.sketch_in_car_frame(torch.zeros(5, 2), torch.ones(2), torch.zeros(2))
    with pytest.raises(ValueError, match="direction"):
        gestures.LaneChange(2)


def test_potentials_hand_values():
    cfg = PotentialConfig(obstacle_sigma_m=2.0, trajectory_sigma_m=1.0, destination_sigma_m=10.0)
    pts = torch.tensor([[[0.0, 0.0], [2.0, 0.0], [0.0, 20.0]]])
    on, off = torch.ones(1), torch.zeros(1)
    origin = torch.zeros(1, 2)
    torch.testing.assert_close(
        obstacle_potential(pts, origin, on, cfg), torch.tensor([[1.0, math.exp(-0.5), math.exp(-50.0)]])
    )
    torch.testing.assert_close(obstacle_potential(pts, origin, off, cfg), torch.zeros(1, 3))
    goal = destination_potential(pts, origin, on, cfg)
    torch.testing.assert_close(goal, torch.tensor([[0.0, 1 - math.exp(-0.02), 1 - math.exp(-2.0)]]))
    track = torch.stack([torch.linspace(0, 2, 11), torch.zeros(11)], -1)[None]
    u = trajectory_potential(pts, track, on, cfg)
    torch.testing.assert_close(u, torch.tensor([[0.0, 0.0, 1 - math.exp(-200.0)]]))


def test_resample_path_spaces_points_evenly_by_arc_length():
    path = torch.tensor([[0.0, 0.0], [10.0, 0.0], [10.0, 0.0], [10.0, 10.0]])  # 20 m, a repeated corner
    points = gestures.resample_path(path)  # every 4 m: 0, 4, 8 along x, then 12, 16, 20 up the side
    torch.testing.assert_close(points, torch.tensor([[0, 0], [4, 0], [8, 0], [10, 2], [10, 6], [10, 10.0]]))
    with pytest.raises(ValueError, match="zero length"):
        gestures.resample_path(torch.ones(3, 2))
    with pytest.raises(ValueError, match="N >= 2"):
        gestures.resample_path(torch.ones(1, 2))
