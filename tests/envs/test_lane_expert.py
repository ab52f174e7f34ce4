"""The traffic scenarios' expert: it finishes Hug-DRL's overtaking task (train layout) without
collision in at least 95 % of held-out episodes (held-out roads, traffic seeds apart from
training's), and drives the lane-change task into its target lane without collision."""

from __future__ import annotations

import math

import pytest
import torch

from codriver.envs import make_env
from codriver.envs.lane_expert import LaneExpert
from codriver.envs.scenarios.multi_lane import OUTCOMES

HELDOUT_EPISODES = 100
"""One batched env of this many held-out overtaking episodes (95 % of them must finish)."""


def _first_outcomes(env, expert, max_steps: int, needed: int) -> torch.Tensor:
    """Each slot's outcome code at the end of its first episode (no resets: finished slots idle;
    "running" for those still going), stepping until every episode has ended or whether ``needed``
    of them reach the finish is decided."""
    td = env.reset()
    n = env.batch_size[0]
    done, outcome = torch.zeros(n, dtype=torch.bool), torch.zeros(n, dtype=torch.int64)
    for _ in range(max_steps):
        td = env.step(td.set("action", expert(td)))["next"]
        ended = td["done"][:, 0] & ~done
        outcome = torch.where(ended, td["info", "outcome"][:, 0], outcome)
        done |= td["done"][:, 0]
        finished = int((outcome == OUTCOMES.index("reached_end")).sum())
        if done.all() or finished >= needed or int(done.sum()) - finished > n - needed:
            break
    return outcome


@pytest.mark.slow
def test_expert_overtakes_to_the_finish_on_heldout_roads():
    env = make_env("overtake", batch_size=HELDOUT_EPISODES, heldout=True, seed=5000, road_bank_size=16)
    expert = LaneExpert(env)
    action = expert(env.reset())
    assert action.shape == (HELDOUT_EPISODES, 2) and env.action_spec.is_in(action)
    needed = math.ceil(0.95 * HELDOUT_EPISODES)
    outcome = _first_outcomes(env, expert, env.scenario.max_steps, needed)
    counts = dict(zip(OUTCOMES, torch.bincount(outcome, minlength=len(OUTCOMES)).tolist()))
    assert counts["reached_end"] >= needed, counts


@pytest.mark.slow
def test_expert_reaches_the_target_lane():
    env = make_env("lane_change", batch_size=16, heldout=True, seed=7, road_bank_size=8)
    expert = LaneExpert(env)
    td = env.reset()
    collided = torch.zeros(16, dtype=torch.bool)
    for _ in range(300):  # 15 s
        td = env.step(td.set("action", expert(td)))["next"]
        collided |= td["info", "collision"][:, 0]
        # its own lane changes never leave the car two lanes from the chosen one (no restart)
        assert (expert.lane_cmd - td["info", "lane"][:, 0]).abs().max() <= 1
    running = td["info", "outcome"][:, 0] == OUTCOMES.index("running")
    in_target = td["info", "lane"][:, 0] == td["info", "target_lane"][:, 0]
    assert (in_target | ~running).float().mean() >= 0.8 and running.any()
    assert not collided.any()


def test_expert_restarts_where_the_car_is_two_lanes_from_its_chosen_lane():
    """A labelled driver (DAgger) took the car two lanes away from the lane the expert had chosen:
    the expert chooses again from the car's lane, and its reference starts at the car, one
    ``lateral_speed_mps`` step from it at most, not at the far lane's centre."""
    env = make_env("lane_change", batch_size=4, seed=3, road_bank_size=2, n_lanes=4)
    expert = LaneExpert(env)
    td = env.reset()
    td = env.step(td.set("action", expert(td)))["next"]
    cfg = env.scenario.cfg
    lane = td["info", "lane"][:, 0]
    far = torch.where(lane <= 1, lane + 2, lane - 2)
    far_centre = (far.float() - 0.5 * (cfg.n_lanes - 1)) * cfg.lane_width_m
    expert.lane_cmd, expert.ref_d_m = far.clone(), far_centre.clone()
    expert(td)
    step_m = expert.p.lateral_speed_mps * cfg.dt_s
    assert ((expert.lane_cmd - lane).abs() <= 1).all()
    assert ((expert.ref_d_m - env.drive_state.d_m).abs() <= step_m + 1e-6).all()


def test_a_driver_that_does_not_follow_is_labelled_toward_a_reference_at_the_lead_bound():
    """A labelled driver (DAgger) holds the wheel straight on a straight, empty road while the expert
    changes to the target lane: its reference stops ``max_reference_lead_m`` = L from the car, so the
    label stays pure pursuit's toward a point L to the side at the lookahead l = l0 + t_l v,
    atan(wheelbase 2 L / (l^2 + L^2)) / max_steer, instead of growing toward full lock as the
    reference runs on to the lane's centre 3.75 m or more away."""
    env = make_env(
        "lane_change",
        batch_size=4,
        seed=1,
        road_bank_size=1,
        road_shapes=["straight"],
        traffic={"car_count": [0, 0], "obstacle_count": [0, 0]},
        action_layout="throttle_brake",
        vehicle_params={"max_steer_rad": 0.1},
    )
    expert = LaneExpert(env)
    lead = expert.p.max_reference_lead_m
    assert lead is not None
    td = env.reset()
    for _ in range(60):  # 3 s: the reference, at 1.2 m/s, is L = 1.5 m from the car after 1.25 s
        speed = env.drive_state.vehicle.vx_mps.clone()
        label = expert(td)
        td = env.step(td.set("action", torch.stack([torch.zeros(4), label[:, 1]], -1)))["next"]
    side = torch.sign(expert.ref_d_m - env.drive_state.d_m)
    torch.testing.assert_close((expert.ref_d_m - env.drive_state.d_m).abs(), torch.full((4,), lead))
    p, params = expert.p, env.scenario.params
    ahead = p.lookahead_m + p.lookahead_time_s * speed
    bound = torch.atan(params.wheelbase_m * 2 * lead / (ahead**2 + lead**2)) / params.max_steer_rad
    torch.testing.assert_close(label[:, 0], side * bound, atol=2e-3, rtol=0)
