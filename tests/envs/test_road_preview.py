"""The traffic scenarios' road preview: the centre line's lateral position ahead in the car's frame."""

import math

import numpy as np
import pytest
import torch

from codriver.envs import make_env
from codriver.envs.roads import RoadBank
from codriver.envs.scenarios.sensing import road_preview


def _ring(radius_m: float, ds_m: float = 0.5) -> RoadBank:
    n = round(2 * math.pi * radius_m / ds_m)
    angle = 2 * math.pi * np.arange(n) / n
    xy = radius_m * np.stack([np.cos(angle), np.sin(angle)], 1)
    return RoadBank.from_polylines([(xy, np.full(n, 6.0), np.full(n, 6.0), True)])


def test_on_a_ring_the_centre_line_ahead_bends_by_the_chord_offset():
    """A car on the centre line of a counter-clockwise ring of radius R, heading along it: the point
    an arc l ahead lies R (1 - cos(l / R)) to its left, and R (1 - cos(l / R)) - d from a car d to the
    left of the line (inward) at the same arc length."""
    radius, ahead = 100.0, torch.tensor([10.0, 30.0, 50.0])
    bank = _ring(radius)
    for d in (0.0, 1.5):
        car_x, car_y = torch.tensor([radius - d]), torch.zeros(1)
        lateral = road_preview(
            bank, torch.zeros(1, dtype=torch.int64), torch.zeros(1), car_x, car_y, torch.tensor([math.pi / 2]), ahead
        )
        bend = radius * (1 - torch.cos(ahead / radius))
        torch.testing.assert_close(lateral[0], bend - d, atol=0.02, rtol=0)


def test_on_a_straight_road_a_turned_car_sees_the_line_at_its_angle():
    """Straight road along x, car at (0, d) turned by psi: the line's point l ahead, at (l, 0), lies at
    -l sin(psi) - d cos(psi) to the car's left."""
    n = 201
    xy = np.stack([np.arange(n) * 1.0, np.zeros(n)], 1)
    bank = RoadBank.from_polylines([(xy, np.full(n, 4.0), np.full(n, 4.0), False)])
    ahead, d, psi = torch.tensor([10.0, 40.0]), 1.2, 0.05
    lateral = road_preview(
        bank,
        torch.zeros(1, dtype=torch.int64),
        torch.zeros(1),
        torch.zeros(1),
        torch.tensor([d]),
        torch.tensor([psi]),
        ahead,
    )
    torch.testing.assert_close(lateral[0], -ahead * math.sin(psi) - d * math.cos(psi), atol=1e-4, rtol=0)


def test_lane_change_observes_the_preview_and_rejects_bad_distances():
    env = make_env("lane_change", batch_size=2, seed=0, road_bank_size=2, road_preview_m=[15.0, 45.0])
    names = dict(env.scenario.observation_parts())["road_preview"]
    assert names == ["road_preview_15m", "road_preview_45m"]
    assert make_env("overtake", batch_size=1, seed=0, road_bank_size=1).scenario.cfg.road_preview_m == []
    with pytest.raises(ValueError, match="road_preview_m"):
        make_env("lane_change", batch_size=1, seed=0, road_bank_size=1, road_preview_m=[0.0])
