"""Eq. 6's quintics against their boundary conditions, the 6x6 linear system and the minimum-jerk closed form."""

from __future__ import annotations

import torch

from codriver.envs.traffic.step import lane_change_profile
from codriver.guidance.quintic import (
    N_LONGITUDINAL,
    N_MANEUVERS,
    ManeuverGrid,
    maneuver_label,
    maneuver_terminal_states,
    maneuver_trajectories,
    quintic_coefficients,
    quintic_eval,
)


def test_quintic_meets_both_boundary_states():
    gen = torch.Generator().manual_seed(0)
    start, end = torch.randn(7, 3, generator=gen), torch.randn(7, 3, generator=gen)
    horizon = torch.rand(7, generator=gen) * 4 + 0.5
    coef = quintic_coefficients(start, end, horizon)
    for order in range(3):
        at0 = torch.stack([quintic_eval(c, torch.zeros(1), order)[0] for c in coef])
        at_t = torch.stack([quintic_eval(c, t[None], order)[0] for c, t in zip(coef, horizon)])
        torch.testing.assert_close(at0, start[:, order], atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(at_t, end[:, order], atol=1e-4, rtol=1e-4)


def test_quintic_matches_the_six_by_six_system():
    t = 2.5
    start, end = torch.tensor([1.0, 2.0, -0.5], dtype=torch.float64), torch.tensor([9.0, 0.5, 0.3], dtype=torch.float64)
    rows = []
    for time in (0.0, t):
        rows += [
            [time**i for i in range(6)],
            [i * time ** (i - 1) if i >= 1 else 0.0 for i in range(6)],
            [i * (i - 1) * time ** (i - 2) if i >= 2 else 0.0 for i in range(6)],
        ]
    a = torch.tensor(rows, dtype=torch.float64)
    expected = torch.linalg.solve(a, torch.cat([start, end]))
    torch.testing.assert_close(quintic_coefficients(start, end, t), expected)


def test_rest_to_rest_quintic_is_the_minimum_jerk_profile():
    t = 4.0
    coef = quintic_coefficients(torch.tensor([0.0, 0.0, 0.0]), torch.tensor([3.5, 0.0, 0.0]), t)
    times = torch.linspace(0, t, 9)
    q, _ = lane_change_profile(times / t)
    torch.testing.assert_close(quintic_eval(coef, times), 3.5 * q, atol=1e-5, rtol=1e-5)


def test_45_candidates_end_in_their_lane_at_their_speed():
    grid = ManeuverGrid(horizon_s=3.0)
    s_state = torch.tensor([[100.0, 20.0, 0.0]])
    d_state = torch.tensor([[0.2, 0.0, 0.0]])
    centre = torch.tensor([0.0])
    times = torch.tensor([0.0, 3.0, 4.0])
    s, d = maneuver_trajectories(s_state, d_state, centre, 3.5, times, grid)
    assert s.shape == d.shape == (1, N_MANEUVERS, 3)
    lateral = torch.arange(N_MANEUVERS) // N_LONGITUDINAL
    torch.testing.assert_close(d[0, :, 1], (lateral - 1).float() * 3.5)
    dv = grid.speed_changes_mps()
    speed_end = 20.0 + dv.repeat(3)
    torch.testing.assert_close(s[0, :, 1], 100.0 + 0.5 * (20.0 + speed_end) * 3.0)
    torch.testing.assert_close(s[0, :, 2] - s[0, :, 1], speed_end)  # held at the terminal speed past T
    torch.testing.assert_close(d[0, :, 0], torch.full((N_MANEUVERS,), 0.2))


def test_terminal_speeds_never_go_negative_and_labels_round_to_the_grid():
    s_end, _ = maneuver_terminal_states(torch.tensor([0.0]), torch.tensor([2.0]), torch.tensor([0.0]), 3.5)
    assert (s_end[..., 1] >= 0).all()
    label = maneuver_label(torch.tensor([0.0, 6.6, -20.0, 0.4]), torch.tensor([0, 1, -3, -1]))
    assert label.tolist() == [1 * 15 + 7, 2 * 15 + 14, 0 * 15 + 0, 0 * 15 + 7]
