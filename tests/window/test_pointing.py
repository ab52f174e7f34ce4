"""Pointing at the live window headless (SDL's dummy driver, injected mouse events): a click on a drawn
vehicle avoids it, a click on the road is a destination, a drag is a sketch along the dragged path, every
hint reaches the guided controller and hints.jsonl, and the controller's next action follows it.

The view is 200 px over 200 m (1 px per metre, centre pixel 99.5, the scene 28 px below the heads-up
line), so window pixel (col, row) shows world (cx + col - 99.5, cy - (row - 28 - 99.5))."""

from __future__ import annotations

import pygame
import pytest
import torch

from codriver.drive import DriveArgs, attach_guidance, drive, session_env_and_policy
from codriver.envs.render import TRAFFIC_COLORS
from codriver.guidance import gestures
from codriver.guidance.hint_log import HINT_FILE, HintLog, load_hints
from codriver.window.humans import live_human
from codriver.window.pointing import PointingInterface

CENTER_PX, HUD = 99.5, 28


def _mouse(kind, pos, button=1):
    pygame.event.post(pygame.event.Event(kind, pos=pos, button=button))


def _move(pos):
    pygame.event.post(pygame.event.Event(pygame.MOUSEMOTION, pos=pos, rel=(0, 0), buttons=(1, 0, 0)))


def _world(env, col, row):
    car = env.drive_state.vehicle
    return float(car.x_m[0]) + col - CENTER_PX, float(car.y_m[0]) - (row - HUD - CENTER_PX)


@pytest.fixture
def session(tmp_path):
    env, controller, _, _ = session_env_and_policy(DriveArgs(env="overtake", policy="guided"))
    human = live_human("keyboard", env, size_px=200, view_m=200.0)
    human.window.rate.period_s = 1e-3
    pointing = PointingInterface(human.window, controller, log=HintLog(tmp_path / HINT_FILE))
    return env, controller, human, pointing, tmp_path / HINT_FILE


def test_click_on_a_drawn_vehicle_avoids_it(session):
    env, controller, human, pointing, log_path = session
    td = env.reset()
    car = env.drive_state.vehicle
    bx, by, *_ = env.scenario.vehicle_boxes(env.drive_state, env.task_state)
    lead_x, lead_y = float(bx[0, 0]), float(by[0, 0])  # the first car of the layout, 70 m ahead in the left lane
    col = round(CENTER_PX + (lead_x - float(car.x_m[0])))
    row = round(HUD + CENTER_PX - (lead_y - float(car.y_m[0])))
    _mouse(pygame.MOUSEBUTTONDOWN, (col, row))
    _mouse(pygame.MOUSEBUTTONUP, (col, row))
    human.act(td)
    kind = int(env.scenario.vehicle_boxes(env.drive_state, env.task_state)[5][0, 0])
    assert tuple(human.window.screen.get_at((col, row)))[:3] == TRAFFIC_COLORS[kind]  # the pixel shows that car
    assert pointing.given == [gestures.AvoidObstacle(lead_x, lead_y, slot=0)]
    assert controller.hints.obstacle_on[0] == 1.0
    torch.testing.assert_close(controller.hints.obstacle_sd[0], torch.tensor([lead_x, lead_y]), atol=1e-3, rtol=0)
    assert load_hints(log_path) == [(0, gestures.AvoidObstacle(lead_x, lead_y, slot=0))]


def test_click_on_the_road_is_a_destination_and_off_it_nothing(session):
    env, controller, human, pointing, log_path = session
    td = env.reset()
    x_m, y_m = _world(env, 150, 124)  # 50.5 m ahead, 3.5 m left: the left lane's centre
    assert (x_m, y_m) == (70.5, 1.75)
    _mouse(pygame.MOUSEBUTTONDOWN, (150, 124))
    _mouse(pygame.MOUSEBUTTONUP, (150, 124))
    _mouse(pygame.MOUSEBUTTONDOWN, (150, 117))  # 10.5 m left of the car: beyond the road's edge (3.5 m)
    _mouse(pygame.MOUSEBUTTONUP, (150, 117))
    human.act(td)
    assert pointing.given == [gestures.Destination(70.5, 1.75, slot=0)]
    assert int(controller.hints.lane[0]) == 1 and controller.hints.destination_on[0] == 1.0
    assert "off the road" in human.window.status
    human.act(td)  # the next frame draws the held destination: its ring's pixels are green
    ring = [tuple(human.window.screen.get_at((150 + dx, 124)))[:3] for dx in range(-6, 7)]
    assert (40, 220, 90) in ring
    assert [hint for _, hint in load_hints(log_path)] == pointing.given


def test_drag_is_a_sketch_along_the_dragged_path(session):
    env, controller, human, pointing, _ = session
    td = env.reset()
    pixels = [(100, 128), (130, 128), (160, 124), (190, 124)]
    _mouse(pygame.MOUSEBUTTONDOWN, pixels[0])
    for pos in pixels[1:]:
        _move(pos)
    _mouse(pygame.MOUSEBUTTONUP, pixels[-1])
    human.act(td)
    (hint,) = pointing.given
    assert isinstance(hint, gestures.Trajectory) and len(hint.points_xy) == gestures.SKETCH_POINTS
    path = torch.tensor([_world(env, *p) for p in pixels], dtype=torch.float64)
    assert path[0].tolist() == [20.5, -2.25] and path[-1].tolist() == [110.5, 1.75]
    points = torch.tensor(hint.points_xy, dtype=torch.float64)
    torch.testing.assert_close(points[[0, -1]], path[[0, -1]])
    a, b = path[:-1], path[1:]  # every control point lies on one of the dragged segments
    t = (((points[:, None] - a) * (b - a)).sum(-1) / ((b - a) ** 2).sum(-1)).clamp(0, 1)
    off_path_m = torch.linalg.vector_norm(a + t[..., None] * (b - a) - points[:, None], dim=-1).amin(1)
    assert off_path_m.max() < 1e-9
    steps_m = torch.linalg.vector_norm(points.diff(dim=0), dim=-1)
    assert steps_m.max() - steps_m.min() < 1.0  # evenly spaced along the path (chords of equal arcs)
    assert controller.hints.trajectory_on[0] == 1.0 and int(controller.hints.lane[0]) == 1


def test_the_guided_controllers_next_action_follows_a_click(tmp_path):
    def session_steer(click: bool):
        args = DriveArgs(env="overtake", policy="guided", record=str(tmp_path / ("hint" if click else "none")))
        env, controller, _, _ = session_env_and_policy(args)
        human = live_human("keyboard", env, size_px=200, view_m=200.0, demonstrations_dir=args.record)
        human.window.rate.period_s = 1e-3
        pointing = attach_guidance(args, human, controller)
        if click:  # read during the first step's tick: the second step's action is the first to know it
            _mouse(pygame.MOUSEBUTTONDOWN, (150, 124))
            _mouse(pygame.MOUSEBUTTONUP, (150, 124))
        drive(env, controller, human, max_steps=3)
        assert len(pointing.given) == click
        from codriver.collectors.demonstrations import load_demonstrations

        demos, _ = load_demonstrations(human.record.path)
        return demos["agent", "action"][:, 0], load_hints(human.record.path / HINT_FILE)

    steer_free, hints_free = session_steer(False)
    steer_guided, hints_guided = session_steer(True)
    assert hints_free == [] and hints_guided == [(0, gestures.Destination(70.5, 1.75, slot=0))]
    assert steer_guided[0] == steer_free[0]
    assert steer_guided[1] > steer_free[1] + 0.01  # toward the pointed lane, on the left
