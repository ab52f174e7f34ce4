"""The traffic scenarios (overtake, lane_change): TorchRL specs, batch = batch-1 envs, NaN actions,
the facts every step, the overtaking layouts as documented, collisions, leaving the road and the
finish line, the lane-change reward terms against hand computation, the Gymnasium ids, rendering."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_module
from torchrl.envs.utils import check_env_specs

from codriver.config import register
from codriver.envs import make_env
from codriver.envs.scenarios.multi_lane import OUTCOMES
from codriver.envs.scenarios.overtake import LAYOUTS
from codriver.envs.traffic.state import KIND_CONE, KIND_MOVING_OBSTACLE, KIND_ROAD_WORK, KIND_STOPPED_CAR

register()
SMALL = {"road_bank_size": 2}
FACTS = {
    "collision": torch.bool,
    "lane": torch.int64,
    "progress": torch.float32,
    "reached_end": torch.bool,
    "gap_ahead": torch.float32,
}


def _straight(scenario, **kw):
    return make_env(scenario, road_shapes=["straight"], **SMALL, **kw)


@pytest.mark.parametrize("scenario", ["overtake", "lane_change"])
def test_specs_and_facts(scenario):
    env = make_env(scenario, batch_size=3, **SMALL)
    check_env_specs(env, break_when_any_done="both")
    td = env.rollout(5, break_when_any_done=False)
    for name, dtype in FACTS.items():
        value = td["next", "info", name]
        assert value.shape == (3, 5, 1) and value.dtype == dtype, name
    assert set(td["next", "reward_terms"].keys()) == set(env.scenario.default_weights)


@pytest.mark.parametrize("scenario", ["overtake", "lane_change"])
def test_a_batch_equals_batch_one_envs(scenario):
    torch.manual_seed(0)
    actions = torch.rand(30, 3, len(make_env(scenario, **SMALL).action_names)) * 2 - 1
    batch = make_env(scenario, batch_size=3, seed=7, **SMALL)
    singles = [make_env(scenario, batch_size=1, seed=7 + i, **SMALL) for i in range(3)]
    obs_b = [batch.reset()]
    obs_s = [[env.reset()] for env in singles]
    for t in range(30):
        obs_b.append(batch.step(obs_b[-1].set("action", actions[t]))["next"])
        for i, env in enumerate(singles):
            obs_s[i].append(env.step(obs_s[i][-1].set("action", actions[t, i : i + 1]))["next"])
    for i in range(3):  # equal to float rounding: a batch's SIMD kernels may sum in another order than one slot's
        for t in range(31):
            batched, single = obs_b[t]["observation"][i], obs_s[i][t]["observation"][0]
            torch.testing.assert_close(batched, single, rtol=1e-6, atol=1e-6, msg=f"slot {i}, step {t}")


@pytest.mark.parametrize("scenario", ["overtake", "lane_change"])
def test_nan_action_names_the_slots(scenario):
    env = make_env(scenario, batch_size=4, **SMALL)
    td = env.reset()
    action = torch.zeros(4, len(env.action_names))
    action[2, 0] = float("nan")
    with pytest.raises(ValueError, match=r"slot\(s\) \[2\]"):
        env.step(td.set("action", action))


def _rollout(env, actions):
    """Step through ``actions`` [T, B, A] with step_and_maybe_reset; returns stacked outputs."""
    td, out = env.reset(), []
    for action in actions:
        step, td = env.step_and_maybe_reset(td.set("action", action))
        out.append(step)
    return torch.stack(out, 1)


@pytest.mark.slow
def test_compiled_lane_change_matches_eager_through_resets():
    """compile=True compiles the traffic step and the observation (two graphs, ``compiled_observe``);
    the reset stays eager (``compile_reset``). 14 steps of 10-step episodes: every slot resets."""
    kw = dict(batch_size=3, seed=5, max_time_s=0.5, **SMALL)
    eager_env = make_env("lane_change", **kw)
    low, high = eager_env.action_spec.space.low, eager_env.action_spec.space.high
    actions = low + (high - low) * torch.rand(14, *low.shape, generator=torch.Generator().manual_seed(0))
    eager = _rollout(eager_env, actions)
    compiled = _rollout(make_env("lane_change", compile=True, **kw), actions)
    assert eager["next", "truncated"].sum() >= 3
    for key in ("observation", "reward", ("info", "gap_ahead")):
        torch.testing.assert_close(compiled["next", key], eager["next", key], rtol=1e-4, atol=1e-4)
    for key in ("done", ("info", "outcome"), ("info", "lane"), "episode"):
        assert torch.equal(compiled["next", key], eager["next", key]), key


def _traffic(env):
    return env.task_state.traffic


def test_overtake_test1_places_three_parked_cars_right_left_right():
    env = make_env("overtake", batch_size=8, layout="test1", **SMALL)
    env.reset()
    traffic, start = _traffic(env), env.drive_state.s_m[:, None]
    active = traffic.active
    assert active.sum(1).tolist() == [3] * 8
    ahead = (traffic.s_m - start)[:, :3]
    assert ((ahead - torch.tensor([80.0, 160.0, 240.0])).abs() <= 10.0).all()
    assert (traffic.lane[:, :3] == torch.tensor([0, 1, 0])).all()
    assert (traffic.kind[:, :3] == KIND_STOPPED_CAR).all() and (traffic.speed_mps[:, :3] == 0).all()


def test_lane_speeds_are_the_parked_cars_speeds_relative_to_the_ego_car():
    """Overtake's test1 layout: parked cars 80 m ahead in the ego car's (right) lane and 160 m ahead in the
    left lane, nobody behind: the ``lane_speeds`` part reads (0 - v) / 30 m/s for the two lanes ahead
    and 0 for the missing lane on the right and for every lane behind."""
    env = make_env("overtake", batch_size=2, layout="test1", observe_lane_speeds=True, **SMALL)
    td = env.reset()
    assert (td["info", "lane"] == 0).all()
    speeds = td["observation"][:, env.scenario.observation_layout()["lane_speeds"]]
    ego_speed = env.drive_state.vehicle.vx_mps
    closing = -ego_speed / 30.0
    zero = torch.zeros_like(closing)
    expected = torch.stack([zero, closing, closing, zero, zero, zero], -1)
    torch.testing.assert_close(speeds, expected)
    assert (ego_speed > 0).all()


def test_overtake_layouts_use_their_obstacle_kinds():
    kinds = {}
    for layout in LAYOUTS:
        env = make_env("overtake", batch_size=4, layout=layout, **SMALL)
        env.reset()
        traffic = _traffic(env)
        kinds[layout] = set(traffic.kind[traffic.active].tolist())
    assert {KIND_CONE, KIND_ROAD_WORK, KIND_STOPPED_CAR} == kinds["test2"]
    assert kinds["test3"] == {KIND_MOVING_OBSTACLE}
    assert KIND_ROAD_WORK in kinds["test5"]


def test_driving_straight_into_a_parked_car_is_a_collision():
    env = _straight("overtake", layout="test1")
    td = env.reset()
    action = torch.tensor([[0.0, 1.0]])
    for _ in range(400):
        td = env.step(td.set("action", action))["next"]
        if td["done"].item():
            break
    assert td["terminated"].item() and td["info", "collision"].item()
    assert td["info", "outcome"].item() == OUTCOMES.index("collision")
    assert td["reward_terms", "collision"].item() == 1.0
    # the first parked car is 70-90 m ahead in the ego lane: the crash is there
    assert 60.0 < td["info", "progress"].item() < 90.0


def test_steering_off_the_road_ends_the_episode():
    env = _straight("overtake", layout="test3")
    td = env.reset()
    for _ in range(200):
        td = env.step(td.set("action", torch.tensor([[-0.3, 0.3]])))["next"]
        if td["done"].item():
            break
    assert td["terminated"].item() and td["info", "off_road"].item() and not td["info", "collision"].item()
    assert td["reward_terms", "off_road"].item() == 1.0


def test_leaving_the_road_costs_a_lane_change_as_much_as_a_collision():
    env = _straight("lane_change")
    td = env.reset()
    for _ in range(200):
        td = env.step(td.set("action", torch.tensor([[-0.3, 0.3, 0.0]])))["next"]
        if td["done"].item():
            break
    assert td["terminated"].item() and td["info", "off_road"].item() and not td["info", "collision"].item()
    assert td["reward_terms", "off_road"].item() == 1.0
    assert td["reward"].item() < env.scenario.weights["collision"] + 1.0  # -200 and the step's small terms


def test_lane_change_reward_terms_by_hand():
    env = make_env("lane_change", batch_size=4, **SMALL)
    td = env.reset()
    before = env.drive_state.clone()
    td = env.step(td.set("action", torch.tensor([[0.2, 0.5, 0.0]]).expand(4, 3)))["next"]
    after, cfg = env.drive_state, env.scenario.cfg
    terms = td["reward_terms"]
    jerk_x = (after.vehicle.ax_mps2 - before.vehicle.ax_mps2) / cfg.dt_s
    assert torch.allclose(terms["jerk_long"][:, 0], jerk_x * jerk_x, rtol=1e-5)
    target = td["info", "target_lane"][:, 0].float()
    centre = (target - (cfg.n_lanes - 1) / 2) * cfg.lane_width_m
    assert torch.allclose(terms["lane"][:, 0], (after.d_m - centre).abs(), atol=1e-5)
    assert (td["info", "target_lane"] != td["info", "lane"]).all()
    assert torch.allclose(terms["time"], torch.full((4, 1), cfg.dt_s))
    near = (torch.minimum(td["info", "gap_ahead"], td["info", "gap_behind"]) < 20.0).float()
    assert torch.equal(terms["near_collision"], near)
    weights = env.scenario.weights
    assert weights["collision"] == -200.0
    total = sum(weights[k] * terms[k] for k in weights)
    assert torch.allclose(td["reward"], total, atol=1e-4)


def test_lane_change_progress_is_the_distance_driven_along_the_road():
    env = _straight("lane_change", traffic={"car_count": [0, 0], "obstacle_count": [0, 0]})
    td = env.reset()
    progress = []
    for _ in range(20):  # coasting straight on at the start speed: 20 m/s x 0.05 s = 1 m a step
        td = env.step(td.set("action", torch.tensor([[0.0, 0.0, 0.0]])))["next"]
        progress.append(td["reward_terms", "progress"].item())
    assert progress == pytest.approx([1.0] * 20, rel=0.05)
    assert sum(progress) == pytest.approx(td["info", "progress"].item(), rel=1e-4)


def test_lane_change_weights_make_driving_on_worth_more_than_a_crash_or_a_stop():
    """At v_desired in the farthest lane from the target, beside a car (every cost but jerk at
    its largest), the reward summed over the preset's discount horizon 1 / (1 - gamma) stays above
    the collision's -200; and standing still pays less than driving at v_desired."""
    with initialize_config_module("codriver.conf", version_base="1.3"):
        gamma = compose("train", overrides=["+experiment=lane_change_ppo"]).algo.gamma
    env = make_env("lane_change", **SMALL)
    w, cfg = env.scenario.weights, env.scenario.cfg
    v_mps, farthest_m = cfg.desired_speed_mps, (cfg.n_lanes - 1) * cfg.lane_width_m
    driving = w["progress"] * v_mps * cfg.dt_s + w["time"] * cfg.dt_s + w["lane"] * farthest_m + w["near_collision"]
    assert driving / (1.0 - gamma) > w["collision"] and driving / (1.0 - gamma) > w["off_road"]
    standing = w["time"] * cfg.dt_s + w["speed"] * v_mps
    assert standing < w["progress"] * v_mps * cfg.dt_s + w["time"] * cfg.dt_s
    faster = w["progress"] * (v_mps + 1.0) * cfg.dt_s + w["speed"] * 1.0  # the reward peaks at v_desired
    assert faster < w["progress"] * v_mps * cfg.dt_s


def test_reward_weights_come_from_the_config():
    env = make_env("lane_change", reward_weights={"near_collision": -3.0}, **SMALL)
    assert env.scenario.weights["near_collision"] == -3.0
    with pytest.raises(ValueError, match="unknown reward term"):
        make_env("lane_change", reward_weights={"comfort": -1.0}, **SMALL)


def test_traffic_overrides_and_bad_layout():
    env = make_env("lane_change", traffic={"max_vehicles": 12}, **SMALL)
    assert _traffic(env).s_m.shape == (1, 12)
    with pytest.raises(ValueError, match="layout"):
        make_env("overtake", layout="test9", **SMALL)
    with pytest.raises(ValueError, match="max_vehical"):
        make_env("lane_change", traffic={"max_vehical": 3}, **SMALL)


def test_render_draws_lane_lines_and_the_parked_cars_where_they_are():
    from codriver.envs.render import MARKING, TRAFFIC_COLORS, render_rgb, world_to_pixel

    env = _straight("overtake", layout="test1")
    env.reset()
    car = env.drive_state.vehicle
    center = (float(car.x_m[0]) + 80.0, float(car.y_m[0]))
    img = render_rgb(env, 0, size_px=300, view_m=200.0, center_m=center, rays=False)
    x, y, _, _, _, kind, active = env.scenario.vehicle_boxes(env.drive_state, env.task_state)
    color = np.array(TRAFFIC_COLORS[KIND_STOPPED_CAR], dtype=np.uint8)
    for k in range(2):  # the third is 240 m ahead, out of the view
        row, col = (int(round(v)) for v in world_to_pixel(float(x[0, k]), float(y[0, k]), center, 300, 200.0))
        assert (img[row - 1 : row + 2, col - 1 : col + 2] == color).all(-1).any(), k
    # the line between the two lanes is dashed along the road's centre (a straight road along +x)
    rows = np.argwhere((img == np.array(MARKING, dtype=np.uint8)).all(-1))[:, 0]
    want_row, _ = world_to_pixel(0.0, 0.0, center, 300, 200.0)
    assert len(rows) > 20 and np.abs(rows - want_row).max() <= 1
