"""The pygame scene against the NumPy rasteriser of codriver.envs.render (two independent drawings of
the same mapping), the box corners by hand, and the road tiles drawn once."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from codriver.envs import make_env
from codriver.envs.render import CAR, ROAD, TRAFFIC_COLORS, render_rgb, world_to_pixel
from codriver.window.scene import SceneRenderer, box_corners


def test_box_corners_by_hand():
    # heading north (+y): the front is +y, the car's left is -x
    corners = box_corners(10.0, 20.0, math.pi / 2, 4.0, 2.0)
    np.testing.assert_allclose(corners, [[9.0, 22.0], [11.0, 22.0], [11.0, 18.0], [9.0, 18.0]], atol=1e-12)


@pytest.mark.parametrize("scenario", ["overtake", "race"])
def test_scene_matches_the_numpy_render(scenario):
    env = make_env(scenario, batch_size=1, compile=False)
    td = env.reset()
    for _ in range(10):
        td = env.step(td.set("action", torch.tensor([[0.0, 0.5]])))["next"]
    size = 192
    ours, reference = SceneRenderer(env, size_px=size).render(), render_rgb(env, 0, size_px=size)
    assert ours.shape == reference.shape == (size, size, 3) and ours.dtype == np.uint8
    road_ours, road_ref = (ours == ROAD).all(-1), (reference == ROAD).all(-1)
    assert road_ref.mean() > 0.02
    assert (road_ours == road_ref).mean() > 0.97  # the edges differ by a pixel at most
    assert (ours[size // 2 - 1 : size // 2 + 1, size // 2 - 1 : size // 2 + 1] == CAR).all()


def test_traffic_is_drawn_at_its_pixel():
    env = make_env("overtake", batch_size=1, compile=False)
    env.reset()
    car = env.drive_state.vehicle
    x, y, _, _, _, kind, active = (f[0] for f in env.scenario.vehicle_boxes(env.drive_state, env.task_state))
    renderer = SceneRenderer(env, size_px=256, view_m=200.0, rays=False)
    image = renderer.render()
    center = (float(car.x_m[0]), float(car.y_m[0]))
    row, col = world_to_pixel(x[active].numpy(), y[active].numpy(), center, 256, 200.0)
    seen = (row >= 0) & (row < 256) & (col >= 0) & (col < 256)
    assert seen.any(), "the train layout has a vehicle within 100 m"
    for r, c, k in zip(np.round(row[seen]).astype(int), np.round(col[seen]).astype(int), kind[active][seen]):
        assert tuple(image[r, c]) == TRAFFIC_COLORS[int(k)]


def test_road_tiles_are_drawn_once():
    env = make_env("race", batch_size=1, compile=False, track="sprint")
    env.reset()
    renderer = SceneRenderer(env, size_px=256)
    first = renderer.render()
    drawn = renderer.tiles_drawn
    assert 1 <= drawn <= 4  # a 256 px view overlaps at most 2 x 2 tiles of 256 px
    np.testing.assert_array_equal(renderer.render(), first)
    assert renderer.tiles_drawn == drawn


def test_screen_and_world_mappings_are_inverse():
    env = make_env("race", batch_size=1, compile=False, track="sprint")
    env.reset()
    renderer = SceneRenderer(env, size_px=200, view_m=50.0)
    center = (12.0, -3.0)
    points = np.array([[12.0, -3.0], [20.0, 5.0], [-1.5, 7.25]])
    screen = renderer.to_screen(points, center)
    np.testing.assert_allclose(screen[0], [99.5, 99.5])  # render_rgb's pixel centres: the car between 4 pixels
    row, col = world_to_pixel(points[:, 0], points[:, 1], center, 200, 50.0)
    np.testing.assert_allclose(screen, np.stack([col, row], -1))
    np.testing.assert_allclose(renderer.to_world(screen, center), points)
