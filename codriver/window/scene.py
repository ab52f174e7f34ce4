"""The bird's-eye scene drawn with pygame fast enough for a live window: the road of each road-bank
row is rasterised once into cached tiles (``TILE_PX`` square surfaces on a world-aligned grid), and
a frame blits the few tiles under the view, then draws the vehicles, the lidar rays and the car as
primitives.

The image has the mapping of ``codriver.envs.render.render_rgb`` (north-up, ``ppm = size_px /
view_m`` pixels per metre, the car at the centre): pixel (row, col) shows world point
``(cx + (col + 0.5 - W/2) / ppm, cy - (row + 0.5 - H/2) / ppm)``, up to the half pixel by which a
tile is rounded onto the screen.
"""

from __future__ import annotations

import math
import os
from collections import OrderedDict

import numpy as np
import torch

from codriver.envs.render import (
    CAR,
    CAR_LENGTH_M,
    CAR_WIDTH_M,
    DASH_M,
    EDGE,
    GRASS,
    MARKING,
    RAY,
    ROAD,
    TRAFFIC_COLORS,
)

TILE_PX = 256
MAX_TILES = 256
"""Tiles kept per renderer (least recently used go first): 256 tiles of 256 px are 64 MiB."""


def import_pygame():
    """pygame, or an ImportError naming the extra that installs it."""
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import pygame
    except ImportError as error:
        raise ImportError("the codriver window needs pygame: pip install 'codriver[human]'") from error
    return pygame


def box_corners(x_m, y_m, yaw_rad, length_m, width_m) -> np.ndarray:
    """[..., 4, 2] world corners (front left, front right, rear right, rear left) of boxes [...]."""
    x_m, y_m, yaw_rad, length_m, width_m = np.broadcast_arrays(
        *(np.asarray(v, dtype=np.float64) for v in (x_m, y_m, yaw_rad, length_m, width_m))
    )
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    fwd = np.array([1.0, 1.0, -1.0, -1.0]) * (length_m[..., None] / 2)
    left = np.array([1.0, -1.0, -1.0, 1.0]) * (width_m[..., None] / 2)
    return np.stack([x_m[..., None] + fwd * c[..., None] - left * s[..., None],
                     y_m[..., None] + fwd * s[..., None] + left * c[..., None]], -1)  # fmt: skip


class RoadGeometry:
    """The edges, segment quads and painted lane-line dashes of one road, in world metres (NumPy)."""

    def __init__(self, bank, road: int, markings=None) -> None:
        n = int(bank.n_points[road])
        closed = bool(bank.closed[road])

        def row(t):
            values = t[road, :n].detach().cpu().double().numpy()
            return np.concatenate([values, values[:1]]) if closed else values

        self.left = np.stack([row(bank.left_x_m), row(bank.left_y_m)], -1)  # [P, 2]
        self.right = np.stack([row(bank.right_x_m), row(bank.right_y_m)], -1)
        self.quads = np.stack([self.left[:-1], self.left[1:], self.right[1:], self.right[:-1]], 1)  # [P - 1, 4, 2]
        self.dashes = np.zeros((0, 2, 2))
        if markings is not None:
            s_m = row(bank.s_m)
            if closed:
                s_m[-1] = float(bank.length_m[road])
            painted = np.remainder(s_m, sum(DASH_M)) < DASH_M[0]
            painted = painted[:-1] & painted[1:]
            mx, my = markings
            lines = []
            for line in range(1, mx.shape[1] - 1):
                xy = np.stack([row(mx[:, line]), row(my[:, line])], -1)
                lines.append(np.stack([xy[:-1], xy[1:]], 1)[painted])
            if lines:
                self.dashes = np.concatenate(lines)
        points = np.concatenate([self.left, self.right])
        self.lo_m, self.hi_m = points.min(0), points.max(0)


class SceneRenderer:
    """Draws env slot ``slot`` of a ``DrivingEnv`` onto a pygame surface (``draw``) or into an
    RGB array (``render``), ``size_px`` square, ``view_m`` metres across.

    Args:
        env: a ``DrivingEnv`` (or a TransformedEnv around one).
        size_px, view_m: image size and the world width it shows.
        rays: draw the lidar rays to their hit points.
    """

    def __init__(self, env, *, size_px: int = 512, view_m: float = 120.0, rays: bool = True) -> None:
        self.pygame = import_pygame()
        self.env = getattr(env, "base_env", env)
        self.size_px, self.view_m, self.rays = int(size_px), float(view_m), rays
        self.ppm = self.size_px / self.view_m
        self._roads: dict[int, RoadGeometry] = {}
        self._tiles: OrderedDict[tuple[int, int, int], object] = OrderedDict()
        self.tiles_drawn = 0
        scenario = self.env.scenario
        self.ray_angles_rad = (
            np.arctan2(scenario.ray_sin.cpu().numpy(), scenario.ray_cos.cpu().numpy())
            if rays and scenario.cfg.lidar_rays
            else None
        )

    # -- the road, cached ---------------------------------------------------------------------
    def road(self, road: int) -> RoadGeometry:
        if road not in self._roads:
            scenario = self.env.scenario
            self._roads[road] = RoadGeometry(scenario.bank, road, getattr(scenario, "lane_markings_m", None))
        return self._roads[road]

    def tile(self, road: int, i: int, j: int):
        """The cached surface of tile (i, j): world pixels ``[i T, (i + 1) T) x [j T, (j + 1) T)``
        of the grid ``(x ppm, -y ppm)``; drawn on first use."""
        key = (road, i, j)
        surface = self._tiles.get(key)
        if surface is not None:
            self._tiles.move_to_end(key)
            return surface
        pg, geometry = self.pygame, self.road(road)
        surface = pg.Surface((TILE_PX, TILE_PX))
        surface.fill(GRASS)
        origin = np.array([i * TILE_PX, j * TILE_PX], dtype=np.float64)

        def local(xy_m):
            return np.stack([xy_m[..., 0] * self.ppm, -xy_m[..., 1] * self.ppm], -1) - origin

        quads = local(geometry.quads)
        inside = (quads.max(1) >= 0).all(-1) & (quads.min(1) < TILE_PX).all(-1)
        for quad in quads[inside]:
            pg.draw.polygon(surface, ROAD, quad.tolist())
        for edge in (geometry.left, geometry.right):
            pg.draw.lines(surface, EDGE, False, local(edge).tolist())
        for dash in local(geometry.dashes):
            pg.draw.line(surface, MARKING, dash[0].tolist(), dash[1].tolist())
        self._tiles[key] = surface
        self.tiles_drawn += 1
        if len(self._tiles) > MAX_TILES:
            self._tiles.popitem(last=False)
        return surface

    # -- a frame ------------------------------------------------------------------------------
    def to_screen(self, xy_m: np.ndarray, center_m) -> np.ndarray:
        """[..., 2] (col, row) screen coordinates of world points [..., 2] (``render_rgb``'s mapping)."""
        half = self.size_px / 2 - 0.5
        return np.stack(
            [(xy_m[..., 0] - center_m[0]) * self.ppm + half, (center_m[1] - xy_m[..., 1]) * self.ppm + half], -1
        )

    def to_world(self, col_row: np.ndarray, center_m) -> np.ndarray:
        """[..., 2] world points of screen (col, row) coordinates [..., 2] (the inverse of ``to_screen``)."""
        half = self.size_px / 2 - 0.5
        return np.stack(
            [center_m[0] + (col_row[..., 0] - half) / self.ppm, center_m[1] - (col_row[..., 1] - half) / self.ppm], -1
        )

    def draw(self, surface, slot: int = 0, origin_px: tuple[int, int] = (0, 0)) -> None:
        """Draw the scene of env slot ``slot`` with its top-left corner at ``origin_px`` of ``surface``."""
        pg, env = self.pygame, self.env
        scenario, drive = env.scenario, env.drive_state
        car = drive.vehicle
        x, y, yaw = float(car.x_m[slot]), float(car.y_m[slot]), float(car.yaw_rad[slot])
        road = int(drive.road_idx[slot])
        slot_drive = drive[slot : slot + 1]
        ox, oy = origin_px
        half = self.size_px / 2 - 0.5
        left_px, top_px = x * self.ppm - half, -y * self.ppm - half  # world pixel at the screen's (0, 0)
        clip = surface.get_clip()
        surface.set_clip(pg.Rect(ox, oy, self.size_px, self.size_px))
        for i in range(math.floor(left_px / TILE_PX), math.floor((left_px + self.size_px) / TILE_PX) + 1):
            for j in range(math.floor(top_px / TILE_PX), math.floor((top_px + self.size_px) / TILE_PX) + 1):
                at = (ox + round(i * TILE_PX - left_px), oy + round(j * TILE_PX - top_px))
                surface.blit(self.tile(road, i, j), at)
        offset = np.array([ox, oy], dtype=np.float64)
        boxes = getattr(scenario, "vehicle_boxes", None)
        if boxes is not None:
            with torch.no_grad():
                fields = boxes(slot_drive, env.task_state[slot : slot + 1])
            bx, by, byaw, blen, bwid, kind, active = (f[0].cpu().double().numpy() for f in fields)
            shown = np.flatnonzero(active)
            corners = self.to_screen(box_corners(bx[shown], by[shown], byaw[shown], blen[shown], bwid[shown]), (x, y))
            for k, polygon in zip(kind[shown].astype(int), corners + offset):
                pg.draw.polygon(surface, TRAFFIC_COLORS[k], polygon.tolist())
        if self.ray_angles_rad is not None:
            with torch.no_grad():
                ranges = scenario.lidar(slot_drive)[0].cpu().double().numpy()
            angles = yaw + self.ray_angles_rad
            ends = self.to_screen(np.stack([x + ranges * np.cos(angles), y + ranges * np.sin(angles)], -1), (x, y))
            start = (np.array([half, half]) + offset).tolist()
            for end in ends + offset:
                pg.draw.line(surface, RAY, start, end.tolist())
        length = getattr(scenario.cfg, "ego_length_m", CAR_LENGTH_M)
        width = getattr(scenario.cfg, "ego_width_m", CAR_WIDTH_M)
        ego = self.to_screen(box_corners(x, y, yaw, length, width), (x, y)) + offset
        pg.draw.polygon(surface, CAR, ego.tolist())
        surface.set_clip(clip)

    def render(self, slot: int = 0) -> np.ndarray:
        """[size_px, size_px, 3] uint8 RGB image of slot ``slot`` (``render_rgb``'s layout)."""
        surface = self.pygame.Surface((self.size_px, self.size_px))
        self.draw(surface, slot)
        return self.pygame.surfarray.array3d(surface).transpose(1, 0, 2).copy()
