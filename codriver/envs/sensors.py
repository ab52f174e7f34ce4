"""Sensors: pure functions from car pose and road windows to observation features.

- ``lidar_ranges``: in-plane lidar against the road-edge polylines (race paper Table A.4:
  17 rays, scaled /300), tested only against a window of edge segments around the car's road
  index (``window_vertices``), never the whole road;
- ``road_probes``: the take-over thesis' (section 4.7) 20 ray casts, which "check whether or not they hit
  the road or the ground": points around the car, 1 on the road surface, 0 off it;
- ``vehicle_state_features``: the race paper's vehicle-state vector (Table A.4, with its scalings);
- ``tor_state_features``: take-over request issued, and the time since.

Windows are gathered into [B, W] arrays first (separate x / y arrays, structure of arrays); the
hit tests then run on dense tensors, which is what lets Inductor vectorise them.
"""

from __future__ import annotations

import math

import torch

LIDAR_SCALE_M = 300.0
"""Race paper Table A.4: lidar ranges are divided by 300."""
WHEEL_SPEED_SCALE_MPS = 80.0
SPEED_SCALE_MPS = 300.0
ACCEL_SCALE_MPS2 = 100.0
VEHICLE_STATE_NAMES = (
    "wheel_speed_front",
    "wheel_speed_rear",
    "distance",
    "angle",
    "speed_x",
    "speed_y",
    "yaw_rate",
    "accel_x",
    "accel_y",
)
"""Columns of ``vehicle_state_features``."""
TOR_STATE_NAMES = ("tor_issued", "time_since_tor")
TOR_TIME_SCALE_S = 10.0
LIDAR_INDUCTOR_OPTIONS = {
    "realize_reads_threshold": 100,
    "realize_opcount_threshold": 1000,
    "realize_acc_reads_threshold": 100,
}
"""``torch.compile`` options for functions around ``lidar_ranges``: Inductor's default heuristics
write the lidar's [B, rays, segments] intermediates (sign-normalised numerators, |denominator|) to
memory because several expressions read them; recomputing them inside one fused loop made the
compiled lidar about 5x faster (111 -> 21 ms at B=4096, 1 thread). Elsewhere they can cost
minutes of compiling: on the dynamics' unrolled substeps, and on the traffic's box lidar
(``scenarios.sensing.box_lidar``), whose lowering did not finish in 4 minutes against 40 s with
the defaults."""


def window_vertices(
    start: torch.Tensor, width: int, n_points: torch.Tensor, closed: torch.Tensor, stride: int = 1
) -> torch.Tensor:
    """[B, width] vertex indices start, start+stride, ...: wrapped modulo ``n_points`` on closed roads,
    clamped to [0, n_points - 1] on open ones (so a window past an open road's end repeats its last
    vertex, and the segments there have zero length).

    start: [B] int64 (may be negative); n_points: [B] int64; closed: [B] bool.
    """
    idx = start[:, None] + stride * torch.arange(width, device=start.device)
    n = n_points[:, None]
    return torch.where(closed[:, None], torch.remainder(idx, n), torch.minimum(idx.clamp_min(0), n - 1))


@torch.library.custom_op("codriver::take", mutates_args=())
def take(table: torch.Tensor, flat_index: torch.Tensor) -> torch.Tensor:
    """``torch.take`` as an opaque op: under ``torch.compile`` the gathered window is written out
    once instead of being recomputed (index arithmetic and indirect loads) inside every consumer
    loop, which made the fused lidar kernel about 10x slower."""
    return torch.take(table, flat_index)


@take.register_fake
def _take_fake(table, flat_index):
    return table.new_empty(flat_index.shape)


def gather_window(table: torch.Tensor, road_idx: torch.Tensor, vertices: torch.Tensor) -> torch.Tensor:
    """table[road_idx[b], vertices[b, w]] -> [B, W]. table: [R, P]; road_idx: [B]; vertices: [B, W]."""
    return take(table, road_idx[:, None] * table.shape[1] + vertices)


def ray_angles_rad(n_rays: int, fov_deg: float) -> torch.Tensor:
    """[n_rays] ray angles relative to the car's heading, evenly over the field of view
    (-fov/2 ... +fov/2, positive to the left); one ray points straight ahead."""
    if n_rays < 1:
        raise ValueError(f"lidar_rays must be >= 1, got {n_rays}")
    if not 0.0 <= fov_deg <= 360.0:
        raise ValueError(f"lidar_fov_deg must be in [0, 360], got {fov_deg}")
    if n_rays == 1:
        return torch.zeros(1)
    half = math.radians(fov_deg) / 2.0
    if fov_deg == 360.0:
        return torch.arange(n_rays) * (2.0 * math.pi / n_rays) - math.pi
    return torch.linspace(-half, half, n_rays)


@torch.library.custom_op("codriver::edge_segments", mutates_args=())
def edge_segments(
    left_x: torch.Tensor, left_y: torch.Tensor, right_x: torch.Tensor, right_y: torch.Tensor, flat_index: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Segments of both road edges over a window of vertices, as contiguous [B, 2 (W - 1)] arrays:
    start points (ax, ay) and vectors (ex, ey), left edge then right edge.

    left_x ... right_y: [R, P] edge polylines; flat_index: [B, W] indices into them (``road * P +
    vertex``). An opaque op, so under ``torch.compile`` the window is gathered once and written
    out, not recomputed inside the lidar loop for every ray (a fused gather made it ~5x slower).
    """

    def seg(table):
        v = torch.take(table, flat_index)
        return v[:, :-1], v[:, 1:] - v[:, :-1]

    (lax, lex), (lay, ley), (rax, rex), (ray_, rey) = (seg(t) for t in (left_x, left_y, right_x, right_y))
    return (torch.cat([lax, rax], 1), torch.cat([lay, ray_], 1), torch.cat([lex, rex], 1), torch.cat([ley, rey], 1))


@edge_segments.register_fake
def _edge_segments_fake(left_x, left_y, right_x, right_y, flat_index):
    shape = (flat_index.shape[0], 2 * (flat_index.shape[1] - 1))
    return tuple(left_x.new_empty(shape) for _ in range(4))


EAGER_CHUNK = 64
"""Eager lidar runs this many cars at a time, so its [chunk, R, S] temporaries stay in cache
(compiled code fuses them away instead)."""


def lidar_ranges(x_m, y_m, yaw_rad, ax, ay, ex, ey, ray_cos, ray_sin, range_m: float) -> torch.Tensor:
    """[B, R] distance in metres along each lidar ray to the nearest segment (capped at range_m).

    x_m, y_m, yaw_rad: [B] car pose; ax, ay, ex, ey: [B, S] segment starts a and vectors e (see
    ``edge_segments``); ray_cos, ray_sin: [R] cos / sin of the ray angles relative to the heading.
    Ray p + t d (t >= 0) and segment a + u e (u in [0, 1]) meet at t = (w x e) / (d x e),
    u = (w x d) / (d x e) with w = a - p. The hit test runs division-free on sign-normalised
    numerators; one division per pair remains for the distance.
    """
    if not torch.compiler.is_compiling() and x_m.shape[0] > EAGER_CHUNK:
        parts = zip(*(t.split(EAGER_CHUNK) for t in (x_m, y_m, yaw_rad, ax, ay, ex, ey)))
        return torch.cat([lidar_ranges(*p, ray_cos, ray_sin, range_m) for p in parts])
    cy, sy = torch.cos(yaw_rad)[:, None], torch.sin(yaw_rad)[:, None]
    rx = (cy * ray_cos - sy * ray_sin)[:, :, None]  # [B, R, 1]
    ry = (sy * ray_cos + cy * ray_sin)[:, :, None]
    wx, wy = (ax - x_m[:, None])[:, None, :], (ay - y_m[:, None])[:, None, :]  # [B, 1, S]
    sx, sy_ = ex[:, None, :], ey[:, None, :]
    t_num = wx * sy_ - wy * sx
    denom = rx * sy_ - ry * sx
    u_num = wx * ry - wy * rx
    sign = torch.sign(denom)
    tn, un, ad = t_num * sign, u_num * sign, denom.abs()
    hit = (tn >= 0) & (un >= 0) & (un <= ad) & (tn < range_m * ad)
    return torch.where(hit, tn / ad, range_m).amin(-1)


def probe_offsets(distances_m, angles_deg) -> tuple[torch.Tensor, torch.Tensor]:
    """Body-frame probe points (forward, left) [K] for every (distance, angle) pair, distance-major:
    the thesis' ray casts "spread around the vehicle at various angles and distances"."""
    d = torch.as_tensor(list(distances_m), dtype=torch.float32)
    a = torch.deg2rad(torch.as_tensor(list(angles_deg), dtype=torch.float32))
    if d.numel() == 0 or a.numel() == 0:
        raise ValueError("probe_distances_m and probe_angles_deg must not be empty")
    return ((d[:, None] * torch.cos(a)[None, :]).reshape(-1), (d[:, None] * torch.sin(a)[None, :]).reshape(-1))


def road_probes(x_m, y_m, yaw_rad, probe_fwd_m, probe_left_m, cx, cy, width_left, width_right):
    """[B, K] float: 1.0 where probe point k lies on the road surface, else 0.0 (take-over thesis §4.7).

    x_m, y_m, yaw_rad: [B]; probe_fwd_m, probe_left_m: [K] body-frame points; cx, cy: [B, W]
    centre-line window, width_left / width_right: [B, W] at its vertices. A point is on the road
    when its distance to the nearest window segment is within that segment's start width on the
    side it lies.
    """
    c, s = torch.cos(yaw_rad)[:, None], torch.sin(yaw_rad)[:, None]
    qx = x_m[:, None] + c * probe_fwd_m - s * probe_left_m  # [B, K]
    qy = y_m[:, None] + s * probe_fwd_m + c * probe_left_m
    ax, ay = cx[:, None, :-1], cy[:, None, :-1]  # [B, 1, S]
    ex, ey = cx[:, None, 1:] - ax, cy[:, None, 1:] - ay
    inv_len2 = 1.0 / (ex * ex + ey * ey).clamp_min(1e-12)
    wx, wy = qx[:, :, None] - ax, qy[:, :, None] - ay  # [B, K, S]
    t = ((wx * ex + wy * ey) * inv_len2).clamp(0.0, 1.0)
    gx, gy = wx - t * ex, wy - t * ey
    dist2 = gx * gx + gy * gy
    best = dist2.argmin(-1)  # [B, K]
    cross = (ex * wy - ey * wx).gather(-1, best[..., None]).squeeze(-1)
    width = torch.where(cross >= 0, width_left[:, :-1].gather(1, best), width_right[:, :-1].gather(1, best))
    return (dist2.gather(-1, best[..., None]).squeeze(-1) <= width * width).to(torch.float32)


def vehicle_state_features(
    wheel_speed_front_mps,
    wheel_speed_rear_mps,
    distance_frac,
    heading_error_rad,
    vx_mps,
    vy_mps,
    yaw_rate_radps,
    ax_mps2,
    ay_mps2,
):
    """[B, 9] the race paper's vehicle-state vector (Table A.4) with its scalings, in
    ``VEHICLE_STATE_NAMES`` order: wheel speeds /80 (front and rear axle: the single-track model has
    two), distance along the centre line (given as a fraction of the road length: the table gives
    no scale), angle to the centre line /pi, vx /300, vy /300, yaw rate /pi, ax /100, ay /100."""
    return torch.stack(
        [
            wheel_speed_front_mps / WHEEL_SPEED_SCALE_MPS,
            wheel_speed_rear_mps / WHEEL_SPEED_SCALE_MPS,
            distance_frac,
            heading_error_rad / math.pi,
            vx_mps / SPEED_SCALE_MPS,
            vy_mps / SPEED_SCALE_MPS,
            yaw_rate_radps / math.pi,
            ax_mps2 / ACCEL_SCALE_MPS2,
            ay_mps2 / ACCEL_SCALE_MPS2,
        ],
        dim=-1,
    )


def tor_state_features(tor_issued: torch.Tensor, time_since_tor_s: torch.Tensor) -> torch.Tensor:
    """[B, 2]: take-over request issued (0/1) and seconds since it was issued /10 (0 before)."""
    return torch.stack([tor_issued.to(torch.float32), time_since_tor_s / TOR_TIME_SCALE_S], dim=-1)
