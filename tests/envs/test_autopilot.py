"""The autopilot (RAVAI): it follows the road, keeps its speed band, and steers toward its target."""

import math

import numpy as np
import pytest
import torch

from codriver.envs import make_env
from codriver.envs.autopilot import Autopilot, AutopilotParams, AutopilotPolicy
from codriver.envs.roads import RoadBank
from codriver.envs.tracks import track_bank
from codriver.envs.vehicle import GRAVITY_MPS2, VehicleState, race_car, road_car


def straight_bank(length_m=400.0):
    n = int(length_m / 2) + 1
    xy = np.stack([np.arange(n) * 2.0, np.zeros(n)], 1)
    w = np.full(n, 4.0)
    return RoadBank.from_polylines([(xy, w, w, False)])


def test_autopilot_steers_back_toward_the_centre_line_and_holds_the_band():
    bank, params = straight_bank(), road_car()
    ap = Autopilot(bank, params, AutopilotParams(speed_min_mps=12.0, speed_max_mps=14.0))
    car = VehicleState.rolling(
        torch.tensor([20.0, 20.0, 20.0, 20.0]),
        torch.tensor([1.5, -1.5, 0.0, 0.0]),
        torch.zeros(4),
        torch.tensor([13.0, 13.0, 10.0, 16.0]),
        params,
    )
    zeros = torch.zeros(4, dtype=torch.long)
    steer, throttle, brake, on = ap(
        zeros, torch.full((4,), 10), torch.full((4,), 20.0), car, torch.tensor([False, True, False, True])
    )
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
    steer, *_ = ap(
        torch.zeros(1, dtype=torch.long),
        torch.tensor([10]),
        torch.tensor([20.0]),
        car,
        torch.zeros(1, dtype=torch.bool),
    )
    # target (30, 0): ahead 10 m, left -1 m -> curvature 2 * (-1) / 101
    want = math.atan(float(params.wheelbase_m) * 2 * -1.0 / 101.0) / float(params.max_steer_rad)
    assert float(steer[0]) == np.float32(want) or abs(float(steer[0]) - want) < 1e-6


def test_autopilot_drives_an_open_road_to_its_end():
    env = make_env(
        "tor",
        batch_size=3,
        road_bank_size=3,
        road_length_m=[150.0, 200.0],
        tor_min_fraction=1.0,
        tor_max_fraction=1.0,
        seed=1,
    )
    td = env.rollout(330, AutopilotPolicy(env, AutopilotParams()), break_when_any_done=False)
    outcome = td["next", "info", "outcome"][..., 0]
    first_end = outcome.ne(0).float().argmax(1)
    assert (outcome[torch.arange(3), first_end] == 1).all(), "every car reaches the end of its road"
    assert td["next", "info", "track_position"].abs().max() < 0.6


def test_pedal_limits_keep_each_axle_inside_its_friction_circle():
    """Hand-computed caps of the race car (RWD, no downforce at rest): throttle mu Fz_rear /
    F_drive at rest, nothing left at the grip limit a_y = mu g, brake limited by the front axle."""
    params = race_car()
    ap = Autopilot(straight_bank(), params, AutopilotParams(grip_fraction=0.9))
    car = VehicleState.rolling(torch.zeros(3), torch.zeros(3), torch.zeros(3), torch.zeros(3), params)
    mu, g = float(params.friction_mu), GRAVITY_MPS2
    car.ay_mps2 = torch.tensor([0.0, mu * g, 0.6 * mu * g])
    throttle, brake = ap.pedal_limits(car)
    a, b = float(params.cg_to_front_m), float(params.cg_to_rear_m)
    weight = float(params.mass_kg) * g
    rear, front = weight * a / (a + b), weight * b / (a + b)
    want_throttle = 0.9 * mu * rear / min(float(params.max_drive_force_n), float(params.max_power_w) / 1.0)
    share = float(params.brake_front_share)
    max_brake = float(params.max_brake_force_n)
    want_brake = 0.9 * mu * min(front / (share * max_brake), rear / ((1 - share) * max_brake))
    assert float(throttle[0]) == pytest.approx(want_throttle, rel=1e-5) and want_throttle < 1.0
    assert float(brake[0]) == pytest.approx(want_brake, rel=1e-5) and want_brake < 1.0
    assert float(throttle[1]) == pytest.approx(0.0, abs=1e-3) and float(brake[1]) == pytest.approx(0.0, abs=1e-3)
    # at 0.6 of the grip used sideways, sqrt(1 - 0.36) = 0.8 of it is left lengthwise
    assert float(throttle[2]) == pytest.approx(0.8 * want_throttle, rel=1e-4)
    # off (the default) leaves the pedals alone
    assert AutopilotParams().grip_fraction == 0.0


def test_race_expert_passes_club_where_unlimited_pedals_spun_the_car():
    """Without the grip caps the race car's rear wheels spun up out of club's first slow corner and
    the car turned round at step 330 (about 460 m); with them it is still driving at step 400."""
    env = make_env("race", batch_size=1, track="club")
    td = env.rollout(400, AutopilotPolicy(env), break_when_any_done=False)
    done = td["next", "done"][0, :, 0]
    assert not done.any(), f"episode ended at step {int(done.float().argmax())}"
    assert float(td["next", "info", "progress"][0, -1, 0]) > 500.0


def ring_bank(radius_m=60.0, half_width_m=6.0, ds_m=2.0):
    n = round(2 * math.pi * radius_m / ds_m)
    angle = 2 * math.pi * np.arange(n) / n
    xy = radius_m * np.stack([np.cos(angle), np.sin(angle)], 1)
    return RoadBank.from_polylines([(xy, np.full(n, half_width_m), np.full(n, half_width_m), True)])


def test_the_racing_line_autopilot_aims_at_its_line_at_the_limit_speed_of_the_ring():
    """On a ring (no downforce, drag or rolling) the followed point lies on the line's circle of
    radius r - alpha (the offset, positive left: inward), and the speed limit ahead is that line's
    sqrt(f mu g (r - alpha)): the previewed limit speeds are all equal, so the nearest (D = 0) sets
    it, with or without the lead."""
    radius, half_width, margin, fraction = 60.0, 6.0, 1.5, 0.9
    bank = ring_bank(radius, half_width)
    params = race_car(downforce_coef_kgpm=0.0, drag_coef_kgpm=0.0, rolling_resistance_coef=0.0)
    line = dict(line="min_curvature", line_margin_m=margin, reference_grip_fraction=fraction, reference_lead_s=0.5)
    ap = Autopilot(bank, params, AutopilotParams(**line))
    alpha = float(ap.line_offset_m[0, 0])
    assert 1.0 < abs(alpha) <= half_width - margin + 1e-6
    road = torch.zeros(5, dtype=torch.long)
    s = torch.tensor([0.0, 3.0, 100.0, 201.0, 377.0])
    x, y = ap.line_point(road, s)
    np.testing.assert_allclose(torch.hypot(x, y).numpy(), radius - alpha, rtol=1e-3)
    centre_x, centre_y = Autopilot(bank, params).line_point(road, s)
    np.testing.assert_allclose(torch.hypot(centre_x, centre_y).numpy(), radius, rtol=1e-3)
    limit = math.sqrt(fraction * 1.7 * GRAVITY_MPS2 * (radius - alpha))
    vertex = torch.tensor([0, 1, 50, 100, 180])
    np.testing.assert_allclose(ap.speed_limit_ahead(road, vertex).numpy(), limit, rtol=3e-3)
    np.testing.assert_allclose(ap.speed_limit_ahead(road, vertex, torch.full((5,), 30.0)).numpy(), limit, rtol=3e-3)


def test_the_reference_lead_brings_the_braking_points_forward():
    """min_k sqrt(v_k^2 + 2 a max(D_k - lead v, 0)) is at most the limit without the lead at every
    vertex of a circuit, lower before some corners, and the same when no speed is given."""
    bank, params = track_bank("grand_prix"), race_car()
    base = dict(reference_grip_fraction=1.0, brake_decel_mps2=10.0)
    plain = Autopilot(bank, params, AutopilotParams(**base))
    led = Autopilot(bank, params, AutopilotParams(**base, reference_lead_s=1.0))
    vertex = torch.arange(int(bank.n_points[0]))
    road, speed = torch.zeros_like(vertex), torch.full(vertex.shape, 60.0)
    without, with_lead = plain.speed_limit_ahead(road, vertex, speed), led.speed_limit_ahead(road, vertex, speed)
    assert (with_lead <= without + 1e-4).all() and (with_lead < without - 1.0).any()
    assert torch.equal(led.speed_limit_ahead(road, vertex), plain.speed_limit_ahead(road, vertex))


def test_an_unknown_race_expert_is_named():
    with pytest.raises(ValueError, match="expert must be one of .*'racing_line'.*, got 'fastest'"):
        make_env("race", batch_size=1, track="sprint", expert="fastest")
