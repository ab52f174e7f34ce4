"""Pointing at the live window: the gesture-guidance paper's three hints given with the mouse to a
``GuidedController`` (or anything with its ``give(hint)`` and ``hints``), on the scene's own pixels.

- a click on a vehicle (its drawn box, ``pick_px`` of slack) -> ``AvoidObstacle`` at the vehicle's
  centre (shared perception),
- a click elsewhere on the road -> ``Destination`` at the clicked point (shared decision),
- a drag (the left button held and moved at least ``drag_px``) -> ``Trajectory``: six control points
  spaced evenly along the dragged path (``gestures.resample_path``), which the controller smooths by
  the B-spline (shared planning).

A click off the road gives nothing (the heads-up line says so). Every hint goes to the controller,
to the ``HintLog`` and onto the screen, where it stays while the controller holds it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from codriver.guidance import gestures
from codriver.guidance.hint_log import HintLog

DRAG_COLOR = (255, 255, 255)
OBSTACLE_COLOR = (230, 40, 40)
DESTINATION_COLOR = (40, 220, 90)
TRAJECTORY_COLOR = (60, 200, 255)
DESTINATION_MARK_M = 1.0
"""Radius of the ring drawn on a destination (an obstacle's ring is its potential's width)."""
HELD_FLAGS = {
    gestures.AvoidObstacle: "obstacle_on",
    gestures.Destination: "destination_on",
    gestures.Trajectory: "trajectory_on",
}
"""The ``HintState`` flag that says the controller still holds a hint of each pointed kind."""


@dataclass(frozen=True)
class PointingConfig:
    """``drag_px``: how far (window pixels) the held button must move to be a drag, not a click;
    ``pick_px``: slack around a drawn vehicle that still picks it; ``button``: the pygame mouse button."""

    drag_px: float = 12.0
    pick_px: float = 6.0
    button: int = 1


def pick_vehicle(x_m: float, y_m: float, boxes, margin_m: float) -> int | None:
    """Index of the active box (x, y, yaw, length, width, kind, active, arrays [K]) that holds the world
    point (x_m, y_m) grown by ``margin_m`` on every side, the nearest centre first; None if no box does."""
    bx, by, byaw, blen, bwid, _, active = (np.asarray(f, dtype=np.float64) for f in boxes)
    dx, dy = x_m - bx, y_m - by
    along = dx * np.cos(byaw) + dy * np.sin(byaw)
    across = -dx * np.sin(byaw) + dy * np.cos(byaw)
    inside = (active > 0) & (np.abs(along) <= blen / 2 + margin_m) & (np.abs(across) <= bwid / 2 + margin_m)
    if not inside.any():
        return None
    return int(np.where(inside, np.hypot(dx, dy), np.inf).argmin())


class PointingInterface:
    """The mouse on ``window`` (a ``DriveWindow``) gives hints to ``controller`` for the window's slot.

    Args:
        window: the ``DriveWindow``; its ``on_mouse`` and one overlay are taken.
        controller: a ``GuidedController`` driving the window's env.
        log: where each hint is written as it happens (``HintLog``; None: nowhere).
        cfg: click, drag and pick thresholds.

    ``given`` holds every hint given, in order.
    """

    def __init__(self, window, controller, *, log: HintLog | None = None, cfg: PointingConfig = PointingConfig()):
        self.window, self.controller, self.log, self.cfg = window, controller, log, cfg
        self.env = window.env
        self.slot = window.slot
        self.given: list = []
        self.shown: dict[type, np.ndarray] = {}
        self._path_m: list[tuple[float, float]] | None = None
        self._press_px = np.zeros(2)
        self._dragged_px = 0.0
        window.on_mouse = self.mouse
        window.overlays.append(self.draw)

    # -- input ----------------------------------------------------------------------------------
    def mouse(self, kind: str, pos_px: tuple[int, int], button: int) -> None:
        """One mouse event (``DriveWindow.on_mouse``): press, move or release at window pixel ``pos_px``."""
        if kind == "down" and button == self.cfg.button:
            self._path_m = [self.window.scene_point(pos_px)]
            self._press_px, self._dragged_px = np.asarray(pos_px, dtype=np.float64), 0.0
        elif kind == "move" and self._path_m is not None:
            self._path_m.append(self.window.scene_point(pos_px))
            self._dragged_px = max(self._dragged_px, float(np.hypot(*(np.asarray(pos_px) - self._press_px))))
        elif kind == "up" and button == self.cfg.button and self._path_m is not None:
            path_m, self._path_m = self._path_m + [self.window.scene_point(pos_px)], None
            if self._dragged_px >= self.cfg.drag_px:
                points = gestures.resample_path(torch.tensor(path_m, dtype=torch.float64))
                hint = gestures.Trajectory(tuple(map(tuple, points.tolist())), slot=self.slot)
            else:
                hint = self.click_hint(*path_m[0])
            if hint is not None:
                self.give(hint)

    def click_hint(self, x_m: float, y_m: float):
        """The hint of a click at world point (x_m, y_m): avoid the vehicle there, else go there if it
        is on the road, else None."""
        env, slot = self.env, self.slot
        with torch.no_grad():
            boxes = env.scenario.vehicle_boxes(env.drive_state[slot : slot + 1], env.task_state[slot : slot + 1])
        boxes = [f[0].cpu().double().numpy() for f in boxes]
        picked = pick_vehicle(x_m, y_m, boxes, self.cfg.pick_px / self.window.scene.ppm)
        if picked is not None:
            return gestures.AvoidObstacle(float(boxes[0][picked]), float(boxes[1][picked]), slot=slot)
        n = env.drive_state.batch_size[0]
        point = torch.tensor([x_m, y_m], dtype=torch.float32).expand(n, 1, 2)
        d_m = float(self.controller.to_frenet(point)[slot, 0, 1])
        if abs(d_m) > env.scenario.half_width_m:
            self.window.status = f"({x_m:.1f}, {y_m:.1f}) is off the road: no hint"
            return None
        return gestures.Destination(x_m, y_m, slot=slot)

    def give(self, hint, source: str = "mouse") -> None:
        """Hand ``hint`` (from ``source``) to the controller, write it down and show it."""
        self.controller.give(hint)
        if self.log is not None:
            self.log.write(hint, self.window.steps, source)
        self.given.append(hint)
        if isinstance(hint, gestures.Trajectory):
            control = torch.tensor(hint.points_xy, dtype=torch.float32)
            self.shown[gestures.Trajectory] = gestures.sketch_trajectory(control[None])[0].numpy()
            where = f"({hint.points_xy[-1][0]:.1f}, {hint.points_xy[-1][1]:.1f})"
        elif isinstance(hint, (gestures.AvoidObstacle, gestures.Destination)):
            self.shown[type(hint)] = np.array([hint.x_m, hint.y_m])
            where = f"({hint.x_m:.1f}, {hint.y_m:.1f})"
        else:
            where = ""
        self.window.status = f"{type(hint).__name__} {where}".strip()

    def close(self) -> None:
        """Let go of the window's mouse and overlay."""
        self.window.on_mouse = None
        self.window.overlays.remove(self.draw)

    # -- display --------------------------------------------------------------------------------
    def held(self, kind) -> bool:
        """Whether the controller still holds the window slot's hint of ``kind``."""
        return bool(getattr(self.controller.hints, HELD_FLAGS[kind])[self.slot] > 0)

    def draw(self, surface) -> None:
        """The held hints and the drag in progress over the scene (a ``DriveWindow`` overlay)."""
        pg, window = self.window.pygame, self.window
        sigma = self.controller.cfg.potentials
        ppm = window.scene.ppm
        if self._path_m is not None and len(self._path_m) > 1:
            pg.draw.lines(surface, DRAG_COLOR, False, window.window_px(np.array(self._path_m)).tolist(), 2)
        for kind, geometry in self.shown.items():
            if not self.held(kind):
                continue
            if kind is gestures.Trajectory:
                pg.draw.lines(surface, TRAJECTORY_COLOR, False, window.window_px(geometry).tolist(), 3)
                continue
            color = OBSTACLE_COLOR if kind is gestures.AvoidObstacle else DESTINATION_COLOR
            radius_m = sigma.obstacle_sigma_m if kind is gestures.AvoidObstacle else DESTINATION_MARK_M
            center = window.window_px(geometry).tolist()
            pg.draw.circle(surface, color, center, max(4, round(radius_m * ppm)), 2)
            pg.draw.circle(surface, color, center, 2)
