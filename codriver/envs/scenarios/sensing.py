"""What the ego car senses of the traffic and the road, batched: gaps and times to collision per lane,
a lidar that hits vehicle boxes, highway-env's K-nearest-vehicles features, a bird's-eye occupancy
grid of the vehicles, and the road's bend ahead.

Built on the traffic's own primitives (``traffic.neighbors.leader_and_follower``,
``traffic.step.occupancy_band``), so "ahead" and "in a lane" mean for the ego car what they mean
for the traffic.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch

from codriver.envs.frenet import point_at_s
from codriver.envs.roads import RoadBank
from codriver.envs.traffic.lanes import lane_center_d_m
from codriver.envs.traffic.neighbors import Others, leader_and_follower
from codriver.envs.traffic.state import TrafficState
from codriver.envs.traffic.step import EgoCar, occupancy_band

KINEMATICS_FEATURES = ("presence", "x", "y", "vx", "vy", "cos_h", "sin_h")
"""Columns of ``nearest_vehicles_features`` (highway-env's Kinematics observation with headings)."""
POSITION_SCALE_M, SPEED_SCALE_MPS = 100.0, 30.0
"""Ego-frame positions and velocities of the nearest vehicles are divided by these."""


class LaneGaps(NamedTuple):
    """Per lane [B, L]: bumper gaps (inf where nobody), the speeds of the vehicles there (0 where
    nobody) and times to collision (inf where not closing in)."""

    gap_ahead_m: torch.Tensor
    gap_behind_m: torch.Tensor
    speed_ahead_mps: torch.Tensor
    speed_behind_mps: torch.Tensor
    ttc_ahead_s: torch.Tensor
    ttc_behind_s: torch.Tensor


def lane_gaps(
    traffic: TrafficState,
    ego: EgoCar,
    n_lanes: int,
    lane_width_m: float,
    road_length_m: torch.Tensor,
    closed: torch.Tensor,
) -> LaneGaps:
    """The nearest vehicle ahead of and behind the ego car in each lane: a vehicle is in lane l when
    its occupancy band (body, and target lane while changing) overlaps the lane's interior. Time to
    collision ahead = gap / (v_ego - v_ahead) while closing in, behind = gap / (v_behind - v_ego)."""
    band = occupancy_band(traffic, lane_width_m, n_lanes)
    others = Others(traffic.s_m, 0.5 * traffic.length_m, band[0], band[1], traffic.speed_mps, traffic.active)
    b = traffic.s_m.shape[0]
    centre = lane_center_d_m(
        torch.arange(n_lanes, device=ego.s_m.device, dtype=torch.float32), n_lanes, lane_width_m
    ).expand(b, n_lanes)
    inner = 0.5 * lane_width_m - 1e-3  # a vehicle exactly on a lane line is in neither lane
    query = ego.s_m[:, None].expand(b, n_lanes)
    half = 0.5 * ego.length_m[:, None].expand(b, n_lanes)
    none = torch.full((n_lanes,), -1, dtype=torch.int64, device=ego.s_m.device)
    ahead, behind = leader_and_follower(
        query, half, centre - inner, centre + inner, none, others, road_length_m, closed
    )
    v = ego.speed_mps[:, None]
    inf = torch.full_like(ahead.gap_m, float("inf"))
    closing_ahead, closing_behind = v - ahead.speed_mps, behind.speed_mps - v
    return LaneGaps(
        ahead.gap_m,
        behind.gap_m,
        torch.where(torch.isinf(ahead.gap_m), 0.0, ahead.speed_mps),
        torch.where(torch.isinf(behind.gap_m), 0.0, behind.speed_mps),
        torch.where(closing_ahead > 0, ahead.gap_m / closing_ahead.clamp(min=1e-6), inf),
        torch.where(closing_behind > 0, behind.gap_m / closing_behind.clamp(min=1e-6), inf),
    )


def box_lidar(
    x_m, y_m, yaw_rad, box_x_m, box_y_m, box_yaw_rad, length_m, width_m, active, ray_cos, ray_sin, range_m: float
) -> torch.Tensor:
    """[B, R] distance along each ray (angles ``ray_cos``/``ray_sin`` [R] from the car's heading)
    from the car at (x, y, yaw) [B] to the nearest active box [B, K], ``range_m`` where none is hit:
    the slab test in each box's own axes (Kay and Kajiya 1986), 0 for a ray starting inside a box."""
    c, s = torch.cos(yaw_rad)[:, None], torch.sin(yaw_rad)[:, None]
    ray_x, ray_y = (c * ray_cos - s * ray_sin)[:, :, None], (s * ray_cos + c * ray_sin)[:, :, None]  # [B, R, 1]
    cb, sb = torch.cos(box_yaw_rad)[:, None], torch.sin(box_yaw_rad)[:, None]  # [B, 1, K]
    ox, oy = (x_m[:, None] - box_x_m)[:, None], (y_m[:, None] - box_y_m)[:, None]
    origin_l, origin_w = ox * cb + oy * sb, -ox * sb + oy * cb
    dir_l, dir_w = ray_x * cb + ray_y * sb, -ray_x * sb + ray_y * cb

    def slab(origin, direction, half):
        safe = torch.where(direction.abs() < 1e-9, 1e-9, direction)
        t1, t2 = (-half - origin) / safe, (half - origin) / safe
        return torch.minimum(t1, t2), torch.maximum(t1, t2)

    near_l, far_l = slab(origin_l, dir_l, 0.5 * length_m[:, None])
    near_w, far_w = slab(origin_w, dir_w, 0.5 * width_m[:, None])
    enter, leave = torch.maximum(near_l, near_w).clamp(min=0.0), torch.minimum(far_l, far_w)
    hit = (leave >= enter) & active[:, None]
    return torch.where(hit, enter, range_m).amin(-1).clamp(max=range_m)


def nearest_vehicles_features(
    x_m, y_m, yaw_rad, vx_mps, vy_mps, other_x_m, other_y_m, other_yaw_rad, other_vx_mps, other_vy_mps, active, k: int
) -> torch.Tensor:
    """[B, k, 7] the k active vehicles nearest to the car (Euclidean, nearest first) in its frame,
    ``KINEMATICS_FEATURES`` per row as highway-env's Kinematics observation: presence, position and
    velocity relative to the car (/ ``POSITION_SCALE_M``, / ``SPEED_SCALE_MPS``), cos and sin of the
    heading relative to the car's; rows of zeros where fewer than k are active. The car's own
    velocity (vx, vy) is in its body frame, the others' in the world frame."""
    c, s = torch.cos(yaw_rad)[:, None], torch.sin(yaw_rad)[:, None]
    dx, dy = other_x_m - x_m[:, None], other_y_m - y_m[:, None]
    own_vx, own_vy = c * vx_mps[:, None] - s * vy_mps[:, None], s * vx_mps[:, None] + c * vy_mps[:, None]
    dvx, dvy = other_vx_mps - own_vx, other_vy_mps - own_vy
    dist2 = torch.where(active, dx * dx + dy * dy, float("inf"))
    order = torch.sort(dist2, dim=-1, stable=True).indices[:, :k]

    def take(t):
        return t.gather(1, order)

    rel_yaw = take(other_yaw_rad) - yaw_rad[:, None]
    features = torch.stack(
        [
            take(active).float(),
            take(c * dx + s * dy) / POSITION_SCALE_M,
            take(-s * dx + c * dy) / POSITION_SCALE_M,
            take(c * dvx + s * dvy) / SPEED_SCALE_MPS,
            take(-s * dvx + c * dvy) / SPEED_SCALE_MPS,
            torch.cos(rel_yaw),
            torch.sin(rel_yaw),
        ],
        -1,
    )
    features = features * features[..., :1]
    missing = k - features.shape[1]  # fewer vehicle slots than rows: padding rows
    return (
        torch.cat([features, features.new_zeros(features.shape[0], missing, features.shape[-1])], 1)
        if missing > 0
        else features
    )


def occupancy_grid(
    x_m,
    y_m,
    yaw_rad,
    box_x_m,
    box_y_m,
    box_yaw_rad,
    length_m,
    width_m,
    active,
    rows: int,
    cols: int,
    cell_m: float,
    ahead_m: float,
    box_radius_m: float,
) -> torch.Tensor:
    """[B, rows, cols] bird's-eye occupancy in the car's frame: 1 where a cell's centre lies inside (or
    on the edge of) an active box [B, K], else 0. Row 0 is the farthest ahead (the grid spans
    ``ahead_m`` ahead of the car's centre to rows * cell_m - ahead_m behind it), column 0 the farthest
    left (the grid is centred laterally on the car). Each box is tested only on the cells of a square
    window round its own cell, wide enough for a box none of whose points lies farther than
    ``box_radius_m`` from its centre, and scattered into the grid: [B, K, window] work rather than
    [B, K, rows x cols]."""
    c, s = torch.cos(yaw_rad)[:, None], torch.sin(yaw_rad)[:, None]
    dx, dy = box_x_m - x_m[:, None], box_y_m - y_m[:, None]
    forward, left = c * dx + s * dy, -s * dx + c * dy  # [B, K] box centres in the car's frame
    row = torch.floor((ahead_m - forward) / cell_m).long()
    col = torch.floor((0.5 * cols * cell_m - left) / cell_m).long()
    reach = math.ceil(box_radius_m / cell_m) + 1  # the box's centre may lie anywhere in its cell
    offsets = torch.arange(-reach, reach + 1, device=x_m.device)
    square = (*row.shape, offsets.numel(), offsets.numel())
    cell_row = (row[..., None, None] + offsets[:, None]).expand(square).flatten(-2)  # [B, K, W], W = (2 reach + 1)^2
    cell_col = (col[..., None, None] + offsets[None, :]).expand(square).flatten(-2)
    cell_forward = ahead_m - (cell_row + 0.5) * cell_m - forward[..., None]  # from the box's centre
    cell_left = 0.5 * cols * cell_m - (cell_col + 0.5) * cell_m - left[..., None]
    rel_c, rel_s = (
        torch.cos(box_yaw_rad - yaw_rad[:, None])[..., None],
        torch.sin(box_yaw_rad - yaw_rad[:, None])[..., None],
    )
    inside = (
        ((rel_c * cell_forward + rel_s * cell_left).abs() <= 0.5 * length_m[..., None])
        & ((-rel_s * cell_forward + rel_c * cell_left).abs() <= 0.5 * width_m[..., None])
        & active[..., None]
        & (cell_row >= 0)
        & (cell_row < rows)
        & (cell_col >= 0)
        & (cell_col < cols)
    )
    index = torch.where(inside, cell_row * cols + cell_col, 0).flatten(1)
    grid = torch.zeros(x_m.shape[0], rows * cols, device=x_m.device)
    grid = grid.scatter_add(1, index, inside.flatten(1).to(grid.dtype))
    return (grid > 0).to(torch.float32).view(-1, rows, cols)


def road_preview(bank: RoadBank, road_idx, s_m, x_m, y_m, yaw_rad, ahead_m: torch.Tensor) -> torch.Tensor:
    """[B, P] lateral position (m, positive left) in the car's frame of the road centre line at arc
    length s + ``ahead_m`` [P] (clamped to the road's end on open roads): -sin(yaw) dx + cos(yaw) dy
    of the point's offset (dx, dy) from the car."""
    ahead = s_m[:, None] + ahead_m[None, :]
    rows = road_idx[:, None].expand_as(ahead)
    x, y, _, _ = point_at_s(bank, rows.reshape(-1), ahead.reshape(-1))
    dx, dy = x.view_as(ahead) - x_m[:, None], y.view_as(ahead) - y_m[:, None]
    return torch.cos(yaw_rad)[:, None] * dy - torch.sin(yaw_rad)[:, None] * dx
