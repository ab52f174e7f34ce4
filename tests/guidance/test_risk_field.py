"""The risk field (eq. 7): hand-computed values, symmetry, decay, shaping by heading and speed, and the
world-point wrapper against the Frenet form on a straight road."""

from __future__ import annotations

import math

import torch

from codriver.envs.lanes import make_lane_bank
from codriver.envs.traffic.state import place_vehicles
from codriver.guidance.risk import (
    RiskConfig,
    bird_eye_grid,
    boundary_risk,
    object_risk,
    risk_at_world_points,
    traffic_risk,
)

CFG = RiskConfig()


def _one(ps, pd, heading=0.0, speed=0.0, length=4.0, width=2.0):
    t = torch.tensor
    return object_risk(
        t(ps)[None],
        t(pd)[None],
        t([0.0])[None],
        t([0.0])[None],
        t([heading])[None],
        t([length])[None],
        t([width])[None],
        t([speed])[None],
        t([1.0])[None],
        CFG,
    )[0]


def test_object_risk_hand_values():
    sx, sy = 2.0 + CFG.longitudinal_margin_m, 1.0 + CFG.lateral_margin_m
    r = _one([0.0, sx, 0.0, sx], [0.0, 0.0, sy, sy])
    expected = CFG.object_peak * torch.tensor([1.0, math.exp(-0.5), math.exp(-0.5), math.exp(-1.0)])
    torch.testing.assert_close(r, expected)


def test_object_risk_is_symmetric_and_decays_at_rest():
    ps = torch.tensor([3.0, -3.0, 3.0, -3.0])
    pd = torch.tensor([1.0, 1.0, -1.0, -1.0])
    r = _one(ps.tolist(), pd.tolist())
    torch.testing.assert_close(r, r[:1].expand(4))
    along = _one(torch.linspace(0, 40, 41).tolist(), [0.0] * 41)
    assert (along.diff() < 0).all() and along[-1] < 1e-6 * CFG.object_peak


def test_speed_stretches_the_field_ahead_only_and_heading_turns_it():
    ahead, behind = _one([8.0, -8.0], [0.0, 0.0], speed=10.0)
    still_ahead, still_behind = _one([8.0, -8.0], [0.0, 0.0])
    assert ahead > still_ahead and torch.isclose(behind, still_behind)
    turned = _one([0.0, 3.0], [3.0, 0.0], heading=math.pi / 2)
    straight = _one([3.0, 0.0], [0.0, 3.0])
    torch.testing.assert_close(turned, straight)


def test_inactive_objects_add_nothing_and_objects_superpose():
    def two_objects(active):
        pair = torch.tensor([[0.0, 0.0]])
        return object_risk(
            torch.tensor([[2.0]]),
            torch.tensor([[0.0]]),
            torch.tensor([[0.0, 5.0]]),
            pair,
            pair,
            torch.tensor([[4.0, 4.0]]),
            torch.tensor([[2.0, 2.0]]),
            pair,
            torch.tensor([active]),
            CFG,
        )

    torch.testing.assert_close(two_objects([1.0, 1.0]) - two_objects([1.0, 0.0]), _one([-3.0], [0.0])[None])


def test_boundary_risk_symmetric_peaks_at_the_edge_and_saturates_beyond():
    half = 3.5
    d = torch.tensor([-1.0, 1.0])
    r = boundary_risk(d, half, CFG)
    torch.testing.assert_close(r[0], r[1])
    edge = half - CFG.ego_half_width_m
    at_edge = boundary_risk(torch.tensor([edge, edge + 2.0]), half, CFG)
    far = math.exp(-((2 * edge) ** 2) / (2 * CFG.boundary_width_m**2))
    torch.testing.assert_close(at_edge, torch.full((2,), CFG.boundary_peak * (1 + far)))
    inner = boundary_risk(torch.linspace(0, edge, 20), half, CFG)
    assert (inner.diff() > 0).all()


def test_world_points_on_a_straight_road_match_frenet():
    bank = make_lane_bank(1, seed=0, n_lanes=2, lane_width_m=3.5, shapes=("straight",), length_m=(300.0, 300.0))
    traffic = place_vehicles([[60.0, 80.0]], [0, 1], 10.0, n_lanes=2, lane_width_m=3.5)
    road = torch.zeros(1, dtype=torch.int64)
    gx, gy = bird_eye_grid(torch.tensor([70.0]), torch.tensor([0.0]), torch.tensor([0.0]), rows=8, cols=4, cell_m=2.0)
    assert gx.shape == (1, 32)
    torch.testing.assert_close(gx[0, :4], torch.full((4,), 70.0 + 8.0 - 1.0))
    torch.testing.assert_close(gy[0, :4], torch.tensor([3.0, 1.0, -1.0, -3.0]))
    near = torch.tensor([35])
    world = risk_at_world_points(bank, road, near, gx, gy, traffic, 3.5, CFG)
    # on a straight road from the origin along +x, Frenet (s, d) is world (x, y)
    torch.testing.assert_close(world, traffic_risk(gx, gy, traffic, 3.5, CFG), atol=1e-3, rtol=1e-4)
    assert world.max() > 1.0
