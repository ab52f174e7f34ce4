"""Eq. 3's features by hand, the labels of hand-made tracks, the GRU above chance on a toy set, and the
maneuver predictor's forecast."""

from __future__ import annotations

import torch

from codriver.guidance.prediction import (
    FeatureConfig,
    build_samples,
    constant_velocity_prediction,
    maneuver_features,
    train_classifier,
)
from codriver.guidance.quintic import N_LONGITUDINAL, ManeuverGrid


def test_features_by_hand():
    # one step, vehicles at s = 10 and 14 (d = 0 and 3.5), the ego car (column 2) at s = 0, d = 1
    hs = torch.tensor([[[10.0, 14.0, 0.0]]])
    hd = torch.tensor([[[0.0, 3.5, 1.0]]])
    active = torch.ones(1, 1, 3, dtype=torch.bool)
    cfg = FeatureConfig(min_distance_m=1.0, sensing_range_m=60.0, position_scale_m=50.0)
    f = maneuver_features(torch.tensor([0.0]), torch.tensor([1.0]), hs, hd, active, cfg)
    assert f.shape == (1, 2, 1, 4)
    expected0 = [1 / 4 + 1 / 10, 1 / 3.5 + 1 / 1.0, 10 / 50, -1.0]
    expected1 = [1 / 4 + 1 / 14, 1 / 3.5 + 1 / 2.5, 14 / 50, 2.5]
    torch.testing.assert_close(f[0, :, 0], torch.tensor([expected0, expected1]))
    gone = active.clone()
    gone[..., 1] = False
    f = maneuver_features(torch.tensor([0.0]), torch.tensor([1.0]), hs, hd, gone, cfg)
    torch.testing.assert_close(f[0, 0, 0, :2], torch.tensor([1 / 10, 1.0]))
    assert (f[0, 1] == 0).all()


def test_labels_of_a_hand_made_lane_change():
    dt, steps = 0.05, 200
    t = torch.arange(steps) * dt
    grid = ManeuverGrid(horizon_s=3.0)
    cfg = FeatureConfig(history_steps=4, stride=5)
    speed = (10.0 + torch.clamp(t - 2.0, 0, 3.0))[:, None, None].expand(steps, 1, 2).clone()  # +3 m/s over 2-5 s
    lateral = torch.clamp((t - 2.0) / 3.0, 0, 1)
    d = torch.stack([-1.75 + 3.5 * lateral, torch.full_like(t, -1.75)], -1)[:, None, :]  # ego stays right
    s = torch.cumsum(speed * dt, 0)
    tracks = {
        "s": s,
        "d": d,
        "speed": speed,
        "active": torch.ones(steps, 1, 2, dtype=torch.bool),
        "steps": torch.arange(steps)[:, None],
        "n_lanes": 2,
        "lane_width_m": 3.5,
        "dt_s": dt,
    }
    feats, labels, cv = build_samples(tracks, cfg, grid)
    assert feats.shape[1:] == (4, 4)
    first_t = (cfg.history_steps - 1) * cfg.stride  # the first window ends at step 15 (0.75 s)
    window_t = first_t + cfg.stride * torch.arange(len(labels))
    at_two = (window_t * dt - 2.0).abs() < 1e-6  # the window at t = 2 s sees the whole change coming
    assert labels[at_two].tolist() == [2 * N_LONGITUDINAL + 7 + 3]
    assert cv[at_two].tolist() == [1 * N_LONGITUDINAL + 7]  # constant velocity: no change seen yet


def test_gru_beats_chance_on_a_toy_set():
    gen = torch.Generator().manual_seed(0)
    n, steps = 600, 8
    lateral = torch.randint(0, 3, (n,), generator=gen)
    drift = (lateral - 1).float()[:, None] * 0.3 * torch.arange(steps)
    feats = torch.zeros(n, steps, 4)
    feats[..., 3] = drift + 0.2 * torch.randn(n, steps, generator=gen)
    feats[..., 2] = torch.randn(n, 1, generator=gen)
    labels = lateral * N_LONGITUDINAL + 7
    model = train_classifier(feats[:400], labels[:400], epochs=15, batch=64, hidden=16)
    with torch.no_grad():
        accuracy = (model(feats[400:]).argmax(-1) == labels[400:]).float().mean()
    assert accuracy > 0.8  # chance is 1/3


def test_constant_velocity_keeps_speed_and_heading():
    from codriver.envs.traffic.state import place_vehicles

    traffic = place_vehicles([[50.0]], [0], 10.0, n_lanes=2, lane_width_m=3.5)
    traffic.heading_rad = torch.full((1, 1), 0.1)
    s, d, h = constant_velocity_prediction(traffic, torch.tensor([0.0, 1.0, 2.0]))
    torch.testing.assert_close(s[0, 0], torch.tensor([50.0, 60.0, 70.0]))
    torch.testing.assert_close(d[0, 0], -1.75 + 10.0 * torch.tan(torch.tensor(0.1)) * torch.tensor([0.0, 1.0, 2.0]))
    torch.testing.assert_close(h[0, 0], torch.full((3,), 0.1))


def test_maneuver_predictor_follows_the_chosen_quintic():
    from types import SimpleNamespace

    from codriver.envs.traffic.state import place_vehicles
    from codriver.guidance.prediction import ManeuverGRU, ManeuverPredictor

    model = ManeuverGRU(hidden=4)
    with torch.no_grad():
        model.head.weight.zero_()
        model.head.bias.zero_()
        model.head.bias[2 * N_LONGITUDINAL + 7] = 10.0  # always "one lane left, keep the speed"
    drive = SimpleNamespace(s_m=torch.tensor([0.0]), d_m=torch.tensor([-1.75]))
    env = SimpleNamespace(drive_state=drive, scenario=SimpleNamespace(cfg=SimpleNamespace(n_lanes=2, lane_width_m=3.5)))
    cfg = FeatureConfig(history_steps=3, stride=2)
    predictor = ManeuverPredictor(model, env, cfg, ManeuverGrid(horizon_s=3.0))
    traffic = place_vehicles([[30.0]], [0], 10.0, n_lanes=2, lane_width_m=3.5)
    times = torch.tensor([1.5, 3.0, 4.0])
    for _ in range(4):  # history not full yet: constant velocity
        s, d, _ = predictor(traffic, times)
        torch.testing.assert_close(d[0, 0], torch.full((3,), -1.75))
    s, d, heading = predictor(traffic, times)
    torch.testing.assert_close(d[0, 0], torch.tensor([0.0, 1.75, 1.75]))  # the quintic's midpoint, then the lane
    torch.testing.assert_close(s[0, 0], 30.0 + 10.0 * times)
    assert heading[0, 0, 0] > 0
