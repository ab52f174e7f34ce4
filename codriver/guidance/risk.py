"""The risk field R = Rc + Rb + Rnc (the gesture-guidance paper, eq. 7), batched, in Frenet coordinates.

Points are (s, d) pairs on the road's Frenet frame (s along the centre line, d positive left), where a
car, the traffic and the controller's rollouts all live; ``risk_at_world_points`` projects world points
first (the bird's-eye grid, a gesture's target).

- ``Rc``, objects: each vehicle or obstacle is an anisotropic Gaussian in its own frame (turned by its
  heading relative to the road), its half-widths the body's half length / width plus a margin, the
  longitudinal one stretched ahead of a moving object by ``speed_headway_s`` x its speed (the space it
  sweeps), peak ``object_peak``;
- ``Rb``, road boundaries: a Gaussian in the distance to each road edge, held at its peak beyond the edge;
- ``Rnc``, the driver's intention: the gesture potentials (``potentials``), added by the caller.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from codriver.envs.frenet import frenet_project


@dataclass(frozen=True)
class RiskConfig:
    """Shapes and peaks of the risk terms."""

    object_peak: float = 10.0
    longitudinal_margin_m: float = 2.0
    lateral_margin_m: float = 0.6
    speed_headway_s: float = 0.5
    """A moving object's field reaches this many seconds of its speed further ahead than behind."""
    boundary_peak: float = 10.0
    boundary_width_m: float = 0.3
    ego_half_width_m: float = 0.95
    """Boundary risk is measured from the ego body's side, not its centre."""


def object_risk(
    point_s_m: torch.Tensor,
    point_d_m: torch.Tensor,
    obj_s_m: torch.Tensor,
    obj_d_m: torch.Tensor,
    obj_heading_rad: torch.Tensor,
    obj_length_m: torch.Tensor,
    obj_width_m: torch.Tensor,
    obj_speed_mps: torch.Tensor,
    obj_active: torch.Tensor,
    cfg: RiskConfig = RiskConfig(),
) -> torch.Tensor:
    """Rc [B, N]: the sum over the K objects [B, K] of their Gaussians at the N points [B, N] (module docstring).

    Per object, with (u, w) the point in the object's frame: exp(-u^2 / (2 sx^2) - w^2 / (2 sy^2)),
    sx = L/2 + margin (+ speed_headway x v when u > 0), sy = W/2 + margin."""
    ds = point_s_m[:, :, None] - obj_s_m[:, None, :]  # [B, N, K]
    dd = point_d_m[:, :, None] - obj_d_m[:, None, :]
    c, s = torch.cos(obj_heading_rad)[:, None, :], torch.sin(obj_heading_rad)[:, None, :]
    u, w = c * ds + s * dd, c * dd - s * ds
    sx = 0.5 * obj_length_m[:, None, :] + cfg.longitudinal_margin_m
    sx = torch.where(u > 0, sx + cfg.speed_headway_s * obj_speed_mps[:, None, :], sx)
    sy = 0.5 * obj_width_m[:, None, :] + cfg.lateral_margin_m
    field = torch.exp(-0.5 * ((u / sx) ** 2 + (w / sy) ** 2))
    return cfg.object_peak * (field * obj_active[:, None, :]).sum(-1)


def boundary_risk(point_d_m: torch.Tensor, half_width_m, cfg: RiskConfig = RiskConfig()) -> torch.Tensor:
    """Rb [...]: ``boundary_peak`` x (exp(-g_l^2 / 2 w^2) + exp(-g_r^2 / 2 w^2)), g the gap between the ego
    body's side and each road edge (clamped at 0 beyond the edge), w ``boundary_width_m``."""
    gap_left = (half_width_m - cfg.ego_half_width_m - point_d_m).clamp(min=0.0)
    gap_right = (half_width_m - cfg.ego_half_width_m + point_d_m).clamp(min=0.0)
    scale = 2.0 * cfg.boundary_width_m**2
    return cfg.boundary_peak * (torch.exp(-(gap_left**2) / scale) + torch.exp(-(gap_right**2) / scale))


def traffic_risk(point_s_m, point_d_m, traffic, half_width_m, cfg: RiskConfig = RiskConfig()) -> torch.Tensor:
    """Rc + Rb [B, N] of a ``TrafficState`` [B, K] at points [B, N] (the paper's safety measure: the
    risk of the true positions, without the driver's intention)."""
    rc = object_risk(
        point_s_m,
        point_d_m,
        traffic.s_m,
        traffic.d_m,
        traffic.heading_rad,
        traffic.length_m,
        traffic.width_m,
        traffic.speed_mps,
        traffic.active,
        cfg,
    )
    return rc + boundary_risk(point_d_m, half_width_m, cfg)


def frenet_of_world_points(bank, road_idx, near_vertex_idx, x_m, y_m, window: int = 48):
    """(s, d) [B, N] of world points ``x_m, y_m`` [B, N] on each slot's road, searched in a window of
    ``window`` vertices around ``near_vertex_idx`` [B] (about +-window m at 2 m spacing)."""
    b, n = x_m.shape
    s, d, _, _ = frenet_project(
        bank,
        road_idx[:, None].expand(b, n).reshape(-1),
        x_m.reshape(-1),
        y_m.reshape(-1),
        torch.zeros(b * n, device=x_m.device),
        near_vertex_idx[:, None].expand(b, n).reshape(-1),
        window,
    )
    return s.view(b, n), d.view(b, n)


def risk_at_world_points(
    bank, road_idx, near_vertex_idx, x_m, y_m, traffic, half_width_m, cfg: RiskConfig = RiskConfig(), window=48
):
    """Rc + Rb [B, N] at world points ``x_m, y_m`` [B, N] (``frenet_of_world_points``), e.g. a bird's-eye grid
    around the car."""
    s, d = frenet_of_world_points(bank, road_idx, near_vertex_idx, x_m, y_m, window)
    return traffic_risk(s, d, traffic, half_width_m, cfg)


def bird_eye_grid(x_m, y_m, yaw_rad, rows: int = 64, cols: int = 32, cell_m: float = 1.0, ahead_m=None):
    """World (x, y) [B, rows * cols] of the cell centres of a car-aligned grid (rows along the car's heading,
    ``ahead_m`` of it ahead of the car, half the rows by default), for ``risk_at_world_points``."""
    ahead = rows * cell_m / 2 if ahead_m is None else ahead_m
    fwd = ahead - (torch.arange(rows, device=x_m.device) + 0.5) * cell_m
    left = (cols / 2 - (torch.arange(cols, device=x_m.device) + 0.5)) * cell_m
    f, lft = torch.meshgrid(fwd, left, indexing="ij")
    f, lft = f.reshape(-1)[None], lft.reshape(-1)[None]
    c, s = torch.cos(yaw_rad)[:, None], torch.sin(yaw_rad)[:, None]
    return x_m[:, None] + c * f - s * lft, y_m[:, None] + s * f + c * lft
