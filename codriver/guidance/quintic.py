"""Frenet quintic polynomials (the gesture-guidance paper, eqs. 5-6) and its 45 maneuver candidates.

A maneuver is a pair of quintics d(t), s(t) on [0, T] fixed by six boundary conditions each: the
start state [x(0), x'(0), x''(0)] and the terminal state [x(T), x'(T), x''(T)] (eq. 5). The
terminal states of the candidates are 15 longitudinal behaviours (terminal speed v0 + dv, dv on an
even grid, zero terminal acceleration, s(T) the distance of a linear speed ramp) times 3 lateral
ones (end in the lane right of, at or left of the current one, at rest laterally): 45 in all, the
classes of the maneuver classifier (eq. 4). Class index = lateral * 15 + longitudinal.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

N_LONGITUDINAL, N_LATERAL = 15, 3
N_MANEUVERS = N_LONGITUDINAL * N_LATERAL
LATERAL_SHIFTS = (-1, 0, 1)
"""Lane shift of each lateral behaviour (lane index + shift; lane 0 is the rightmost)."""


@dataclass(frozen=True)
class ManeuverGrid:
    """The terminal states of the 45 candidates."""

    horizon_s: float = 3.0
    max_speed_change_mps: float = 7.0
    """The 15 terminal speed changes are ``linspace(-this, this, 15)`` (1 m/s apart by default)."""

    def speed_changes_mps(self, device=None) -> torch.Tensor:
        return torch.linspace(-self.max_speed_change_mps, self.max_speed_change_mps, N_LONGITUDINAL, device=device)


DEFAULT_GRID = ManeuverGrid()


def quintic_coefficients(start: torch.Tensor, end: torch.Tensor, horizon_s) -> torch.Tensor:
    """[..., 6] coefficients a0..a5 of x(t) = sum a_i t^i (eq. 6) with [x, x', x''] = ``start`` [..., 3] at
    t = 0 and ``end`` [..., 3] at t = T (``horizon_s``, a number or a tensor broadcasting to [...]).

    Closed form: a0..a2 come from the start state, a3..a5 from the 3x3 system of the terminal state."""
    if start.shape[-1] != 3 or end.shape[-1] != 3:
        raise ValueError(f"start and end must be [..., 3] (x, x', x''), got {tuple(start.shape)}, {tuple(end.shape)}")
    t = torch.as_tensor(horizon_s, dtype=start.dtype, device=start.device)
    t = t.expand(torch.broadcast_shapes(start.shape[:-1], end.shape[:-1], t.shape))
    x0, v0, a0 = start.unbind(-1)
    x1, v1, a1 = end.unbind(-1)
    t2, t3 = t * t, t * t * t
    # Residuals of the terminal state once a0 + a1 t + a2 t^2 is fixed.
    r0 = x1 - (x0 + v0 * t + 0.5 * a0 * t2)
    r1 = v1 - (v0 + a0 * t)
    r2 = a1 - a0
    c3 = (10.0 * r0 - 4.0 * r1 * t + 0.5 * r2 * t2) / t3
    c4 = (-15.0 * r0 + 7.0 * r1 * t - r2 * t2) / (t3 * t)
    c5 = (6.0 * r0 - 3.0 * r1 * t + 0.5 * r2 * t2) / (t3 * t2)
    return torch.stack([x0 + 0 * t, v0 + 0 * t, 0.5 * a0 + 0 * t, c3, c4, c5], -1)


def quintic_eval(coeffs: torch.Tensor, t_s: torch.Tensor, order: int = 0) -> torch.Tensor:
    """The ``order``-th time derivative (0-3) of the quintics ``coeffs`` [..., 6] at times ``t_s`` [T]:
    returns [..., T]."""
    powers = torch.arange(6, device=coeffs.device, dtype=coeffs.dtype)
    factor = torch.ones(6, device=coeffs.device, dtype=coeffs.dtype)
    for k in range(order):
        factor = factor * (powers - k).clamp(min=0)
    exponent = (powers - order).clamp(min=0)
    basis = factor * t_s[:, None].to(coeffs.dtype) ** exponent  # [T, 6]
    return coeffs @ basis.T


def maneuver_terminal_states(
    s0: torch.Tensor,
    speed_mps: torch.Tensor,
    d_lane_centre_m: torch.Tensor,
    lane_width_m: float,
    grid: ManeuverGrid = DEFAULT_GRID,
):
    """Terminal states [..., 45, 3] (s, s', s'') and (d, d', d'') of the candidates of vehicles at arc length
    ``s0``, speed ``speed_mps`` and in the lane centred at ``d_lane_centre_m`` (all [...]); terminal
    speeds are clamped at 0 (a candidate never drives backwards)."""
    dv = grid.speed_changes_mps(s0.device)
    v_end = (speed_mps[..., None] + dv).clamp(min=0.0)  # [..., 15]
    s_end = s0[..., None] + 0.5 * (speed_mps[..., None] + v_end) * grid.horizon_s
    shifts = torch.tensor(LATERAL_SHIFTS, dtype=s0.dtype, device=s0.device)
    d_end = d_lane_centre_m[..., None] + shifts * lane_width_m  # [..., 3]
    shape = (*s0.shape, N_LATERAL, N_LONGITUDINAL)
    s_state = torch.stack([s_end, v_end, torch.zeros_like(v_end)], -1)[..., None, :, :].expand(*shape, 3)
    d_state = torch.stack([d_end, torch.zeros_like(d_end), torch.zeros_like(d_end)], -1)[..., :, None, :]
    return s_state.reshape(*s0.shape, N_MANEUVERS, 3), d_state.expand(*shape, 3).reshape(*s0.shape, N_MANEUVERS, 3)


def maneuver_trajectories(
    s_state: torch.Tensor,
    d_state: torch.Tensor,
    d_lane_centre_m: torch.Tensor,
    lane_width_m: float,
    t_s: torch.Tensor,
    grid: ManeuverGrid = DEFAULT_GRID,
):
    """(s, d) [..., 45, T] of the 45 candidates (eq. 6) from start states ``s_state``, ``d_state`` [..., 3]
    (x, x', x''), sampled at times ``t_s`` [T] (held at the terminal state past the horizon)."""
    s_end, d_end = maneuver_terminal_states(s_state[..., 0], s_state[..., 1], d_lane_centre_m, lane_width_m, grid)
    s_coef = quintic_coefficients(s_state[..., None, :].expand_as(s_end), s_end, grid.horizon_s)
    d_coef = quintic_coefficients(d_state[..., None, :].expand_as(d_end), d_end, grid.horizon_s)
    inside = t_s.clamp(max=grid.horizon_s)
    past = (t_s - grid.horizon_s).clamp(min=0.0)
    s = quintic_eval(s_coef, inside) + s_end[..., 1:2] * past
    return s, quintic_eval(d_coef, inside)


def maneuver_label(
    speed_change_mps: torch.Tensor, lane_shift: torch.Tensor, grid: ManeuverGrid = DEFAULT_GRID
) -> torch.Tensor:
    """int64 class [...] of the maneuver a vehicle drove: its speed change over the horizon rounded to the
    nearest of the 15 terminal speed changes, its lane shift clamped to [-1, 1]."""
    dv = grid.speed_changes_mps(speed_change_mps.device)
    longitudinal = (speed_change_mps[..., None] - dv).abs().argmin(-1)
    lateral = lane_shift.clamp(-1, 1) + 1
    return lateral * N_LONGITUDINAL + longitudinal
