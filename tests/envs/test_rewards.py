"""Reward terms: closed forms of eqs. (8)-(9) and Table A.2; the reward is the weighted sum."""

import math

import pytest
import torch

from codriver.envs import make_env
from codriver.envs.rewards import (
    RACE_WEIGHTS,
    TOR_WEIGHTS,
    action_penalty,
    distance_over_time,
    progress_reward,
    race_events,
    track_position,
    weighted_sum,
)
from codriver.keys import ACTION, REWARD, info, reward_term


def test_progress_reward_is_the_arc_length_gained():
    ds = torch.tensor([2.5, -0.3, 0.0])
    assert torch.equal(progress_reward(ds), ds)


def test_action_penalty_is_zero_inside_the_bound_and_quadratic_beyond():
    # eq. (9) with p_sc = 15, p_bnd = 1.2: the hinge opens at |a| = 15 * 0.2 = 3
    a = torch.tensor([[0.0, 1.0], [3.0, -3.0], [4.5, 0.0], [-6.0, 1.5]])
    got = action_penalty(a, scale=15.0, bound=1.2)
    want = [0.0, 0.0, (4.5 / 15 - 0.2) ** 2, (6.0 / 15 - 0.2) ** 2]
    torch.testing.assert_close(got, torch.tensor(want))
    # p_bnd = 1 gives the plain quadratic (|a| / p_sc)^2
    torch.testing.assert_close(action_penalty(a[:1, 1:], 2.0, 1.0), torch.tensor([0.25]))


def test_track_position_uses_the_half_width_on_the_cars_side():
    got = track_position(torch.tensor([3.0, -3.0, 0.0]), torch.tensor([6.0, 6.0, 6.0]), torch.tensor([2.0, 2.0, 2.0]))
    torch.testing.assert_close(got, torch.tensor([0.5, -1.5, 0.0]))


def test_race_events_follow_table_a2():
    events = race_events(
        track_pos=torch.tensor([1.19, -1.21, 0.0, 0.0, 0.0]),
        heading_error_rad=torch.tensor([0.0, 0.0, 0.6 * math.pi, 0.0, 0.0]),
        progress_rate_mps=torch.tensor([10.0, 10.0, 10.0, -1.0, 10.0]),
        steps=torch.tensor([10, 10, 10, 10, 501]),
        episode_return=torch.tensor([1.0, 1.0, 1.0, 1.0, -0.5]),
        off_track_limit=1.2,
        backwards_speed_mps=0.5,
        low_progress_steps=500,
    )
    assert events["off_track"].tolist() == [False, True, False, False, False]
    assert events["turning_back"].tolist() == [False, False, True, False, False]
    assert events["moving_backwards"].tolist() == [False, False, False, True, False]
    assert events["low_progress"].tolist() == [False, False, False, False, True]
    assert not any(events["stalled"].tolist()), "off by default"


def test_stalled_after_the_grace_steps_only():
    events = race_events(
        track_pos=torch.zeros(4),
        heading_error_rad=torch.zeros(4),
        progress_rate_mps=torch.tensor([0.5, 0.5, 1.5, 0.0]),
        steps=torch.tensor([100, 101, 101, 300]),
        episode_return=torch.ones(4),
        off_track_limit=1.2,
        backwards_speed_mps=0.5,
        low_progress_steps=500,
        stall_speed_mps=1.0,
        stall_grace_steps=100,
    )
    assert events["stalled"].tolist() == [False, True, False, True]


def test_distance_over_time_only_at_the_end():
    got = distance_over_time(torch.tensor([300.0, 300.0]), torch.tensor([20.0, 20.0]), torch.tensor([True, False]))
    assert got.tolist() == [15.0, 0.0]


def test_weighted_sum():
    terms = {"a": torch.tensor([1.0, 2.0]), "b": torch.tensor([True, False])}
    assert weighted_sum(terms, {"a": 2.0, "b": -10.0}).tolist() == [-8.0, 4.0]


@pytest.mark.parametrize(
    "scenario,weights,overrides",
    [
        ("race", RACE_WEIGHTS, {"reward_weights": {"progress": 2.0, "action": -0.5, "time": -1.0}}),
        (
            "tor",
            TOR_WEIGHTS,
            {"reward_weights": {"on_road": 1.0}, "road_bank_size": 2, "tor_min_fraction": 0.0, "tor_max_fraction": 0.0},
        ),
    ],
)
def test_env_reward_is_the_weighted_sum_of_its_emitted_terms(scenario, weights, overrides):
    env = make_env(scenario, batch_size=4, **overrides)
    weights = {**weights, **overrides["reward_weights"]}
    gen = torch.Generator().manual_seed(0)
    td = env.reset()
    total = 0.0
    for _ in range(20):
        td[ACTION] = torch.rand(4, len(env.action_names), generator=gen) * 4 - 2  # partly out of range
        step, td = env.step_and_maybe_reset(td)
        want = sum(w * step.get(reward_term(name)) for name, w in weights.items())
        torch.testing.assert_close(step["next", REWARD], want)
        total += float(step["next", REWARD].abs().sum())
    assert total > 0


def test_race_progress_term_is_eq8_metres_along_the_centre_line():
    env = make_env("race", preset=None, batch_size=2, start_speed_mps=20.0)
    coast = torch.zeros(10, 2, 2)  # no steering, no throttle or brake: about 20 m/s throughout
    td = env.rollout(10, actions=coast, break_when_any_done=False)
    progress = td.get(info("progress"))[..., 0]
    term = td.get(reward_term("progress"))[..., 0]
    torch.testing.assert_close(term.sum(1), progress[:, -1], rtol=1e-5, atol=1e-4)
    assert (progress[:, -1] > 9.0).all(), "about 20 m/s for 0.5 s"


def test_race_eq7_time_term_pays_nothing_at_the_reference_speed():
    """Eq. (7) with the time term: r = ds / v_ref - ts; a car coasting at about v_ref = 20 m/s earns
    about 0 a step, and the time term is the step time."""
    env = make_env("race", preset=None, batch_size=2, start_speed_mps=20.0, reward_weights={"time": -1.0})
    td = env.rollout(10, actions=torch.zeros(10, 2, 2), break_when_any_done=False)
    torch.testing.assert_close(td.get(reward_term("time")), torch.full((2, 10, 1), 0.05))
    progress_m = td.get(info("progress"))[:, -1, 0]
    torch.testing.assert_close(td["next", REWARD].sum((1, 2)), progress_m / 20.0 - 10 * 0.05)
    assert td["next", REWARD].abs().max() < 0.01, "coasting near 20 m/s: ds / v_ref and ts about cancel"
