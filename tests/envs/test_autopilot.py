"""The autopilot (RAVAI): it follows the road, keeps its speed band, and steers toward its target."""

import math

import numpy as np
import torch

from codriver.envs import make_env
from codriver.envs.autopilot import Autopilot, AutopilotParams, AutopilotPolicy
from codriver.envs.roads import RoadBank
from codriver.envs.vehicle import VehicleState, road_car


def straight_bank(length_m=400.0):
    n = int(length_m / 2) + 1
    xy = np.stack([np.arange(n) * 2.0, np.zeros(n)], 1)
    w = np.full(n, 4.0)
    return RoadBank.from_polylines([(xy, w, w, False)])


def test_autopilot_steers_back_toward_the_centre_line_and_holds_the_band():
    bank, params = straight_bank(), road_car()
    ap = Autopilot(bank, params, AutopilotParams(speed_min_mps=12.0, speed_max_mps=14.0))
    car = VehicleState.rolling(torch.tensor([20.0, 20.0, 20.0, 20.0]), torch.tensor([1.5, -1.5, 0.0, 0.0]),
                               torch.zeros(4), torch.tensor([13.0, 13.0, 10.0, 16.0]), params)
    zeros = torch.zeros(4, dtype=torch.long)
    steer, throttle, brake, on = ap(zeros, torch.full((4,), 10), torch.full((4,), 20.0), car,
                                    torch.tensor([False, True, False, True]))
    assert steer[0] < 0 < steer[1], "left of the line -> steer right, and vice versa"
    assert steer[2].abs() < 1e-6
    # in the band the accelerator keeps its state (hysteresis); below it engages, above it releases
    assert on.tolist() == [False, True, True, False]
    assert throttle[0] == 0 and throttle[1] > 0 and throttle[2] == 1.0 and throttle[3] == 0
    assert brake[3] > 0 and (brake[:3] == 0).all()


def test_pure_pursuit_steer_matches_the_arc_through_the_target():
    bank, params = straight_bank(), road_car()
    ap = Autopilot(bank, params, AutopilotParams(lookahead_m=10.0))
    car = VehicleState.rolling(torch.tensor([20.0]), torch.tensor([1.0]), torch.zeros(1), torch.tensor([13.0]), params)
    steer, *_ = ap(torch.zeros(1, dtype=torch.long), torch.tensor([10]), torch.tensor([20.0]), car,
                   torch.zeros(1, dtype=torch.bool))
    # target (30, 0): ahead 10 m, left -1 m -> curvature 2 * (-1) / 101
    want = math.atan(float(params.wheelbase_m) * 2 * -1.0 / 101.0) / float(params.max_steer_rad)
    assert float(steer[0]) == np.float32(want) or abs(float(steer[0]) - want) < 1e-6


def test_autopilot_drives_an_open_road_to_its_end():
    env = make_env("tor", batch_size=3, road_bank_size=3, road_length_m=[150.0, 200.0],
                   tor_min_fraction=1.0, tor_max_fraction=1.0, seed=1)
    td = env.rollout(330, AutopilotPolicy(env, AutopilotParams()), break_when_any_done=False)
    outcome = td["next", "info", "outcome"][..., 0]
    first_end = outcome.ne(0).float().argmax(1)
    assert (outcome[torch.arange(3), first_end] == 1).all(), "every car reaches the end of its road"
    assert td["next", "info", "track_position"].abs().max() < 0.6
