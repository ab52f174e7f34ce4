"""DrivingEnv: TorchRL contract, batch/single equivalence, seeding, masked resets, bad actions."""

import pytest
import torch
from torch._dynamo.utils import counters
from torchrl.envs.utils import check_env_specs

from codriver.envs import make_env
from codriver.keys import ACTION, EPISODE, OBSERVATION, info, reward_term

SHORT = dict(track=None, road_bank_size=4, random_start=True, max_time_s=0.5)
"""Race on 4 procedural circuits from random start points, 10-step episodes: every reset draws."""


def fixed_actions(n_steps, batch, dims, seed=0):
    gen = torch.Generator().manual_seed(seed)
    return torch.rand(n_steps, batch, dims, generator=gen) * 2 - 1


def run(env, actions):
    """Step through ``actions`` [T, B, A] with step_and_maybe_reset; returns stacked outputs."""
    td = env.reset()
    out = []
    for a in actions:
        td[ACTION] = a
        step, td = env.step_and_maybe_reset(td)
        out.append(step)
    return torch.stack(out, 1)


@pytest.mark.parametrize(
    "scenario,overrides",
    [
        ("race", {}),
        ("race", dict(SHORT, action_layout="accelerate_brake")),
        ("tor", dict(road_bank_size=4)),
        ("tor", dict(road_bank_size=4, action_layout="throttle_brake")),
    ],
)
def test_check_env_specs_passes(scenario, overrides):
    env = make_env(scenario, batch_size=3, **overrides)
    check_env_specs(env, break_when_any_done="both")
    assert env.action_spec.shape == (3, len(env.action_names))


def test_action_spec_bounds_follow_the_layout():
    env = make_env("tor", batch_size=2, road_bank_size=2)
    assert env.action_names == ("steer", "accelerate", "brake")
    assert env.action_spec.space.low[0].tolist() == [-1.0, 0.0, 0.0]
    assert env.action_spec.space.high[0].tolist() == [1.0, 1.0, 1.0]
    race = make_env("race", preset=None, batch_size=2)
    assert race.action_names == ("steer", "throttle_brake")
    assert race.action_spec.space.low[0].tolist() == [-1.0, -1.0]


def test_observation_layout_names_every_column():
    env = make_env("race", preset=None, batch_size=1)
    names = env.observation_names()
    assert len(names) == env.observation_spec[OBSERVATION].shape[-1] == 17 + 9
    layout = env.observation_layout()
    assert layout["lidar"] == slice(0, 17) and layout["vehicle_state"] == slice(17, 26)
    tor = make_env("tor", batch_size=1, road_bank_size=2)
    assert list(tor.observation_layout()) == ["probes", "vehicle_state", "tor_state"]
    assert len(tor.observation_names()) == 20 + 9 + 2


@pytest.mark.parametrize("scenario,overrides", [("race", SHORT), ("tor", dict(road_bank_size=4, max_time_s=0.6))])
def test_batch_of_b_equals_b_single_envs_with_consecutive_seeds(scenario, overrides):
    n, steps = 3, 30
    batched = make_env(scenario, batch_size=n, seed=5, **overrides)
    actions = fixed_actions(steps, n, len(batched.action_names))
    got = run(batched, actions)
    assert got["next", "done"].sum() >= n * 2, "episodes must end (and reset) during the rollout"
    for i in range(n):
        single = run(make_env(scenario, batch_size=1, seed=5 + i, **overrides), actions[:, i : i + 1])
        torch.testing.assert_close(got["next", OBSERVATION][i], single["next", OBSERVATION][0], rtol=1e-5, atol=1e-5)
        torch.testing.assert_close(got["next", "reward"][i], single["next", "reward"][0], rtol=1e-5, atol=1e-5)
        assert torch.equal(got[EPISODE][i], single[EPISODE][0])


def test_fixed_seed_gives_a_fixed_rollout_and_another_seed_does_not():
    actions = fixed_actions(15, 2, 2)
    a = run(make_env("race", preset=None, batch_size=2, seed=3, **SHORT), actions)
    b = run(make_env("race", preset=None, batch_size=2, seed=3, **SHORT), actions)
    c = run(make_env("race", preset=None, batch_size=2, seed=4, **SHORT), actions)
    assert torch.equal(a["next", OBSERVATION], b["next", OBSERVATION])
    assert not torch.equal(a["next", OBSERVATION][0], c["next", OBSERVATION][0])
    env = make_env("race", preset=None, batch_size=2, seed=3, **SHORT)
    run(env, actions)
    env.set_seed(3)
    torch.testing.assert_close(run(env, actions)["next", OBSERVATION], a["next", OBSERVATION])


def test_masked_reset_changes_only_masked_rows_and_counts_episodes():
    env = make_env("race", preset=None, batch_size=3, **dict(SHORT, max_time_s=100.0))
    td = env.reset()
    assert td[EPISODE].squeeze(-1).tolist() == [0, 0, 0]
    for a in fixed_actions(5, 3, 2):
        td[ACTION] = a
        td = env.step(td)["next"]
    before_obs, before_x = td[OBSERVATION].clone(), env.drive_state.vehicle.x_m.clone()
    mask = torch.tensor([[True], [False], [True]])
    td["_reset"] = mask
    out = env.reset(td)
    assert torch.equal(out[OBSERVATION][1], before_obs[1])
    assert env.drive_state.vehicle.x_m[1] == before_x[1]
    assert not torch.equal(out[OBSERVATION][0], before_obs[0])
    assert out[EPISODE].squeeze(-1).tolist() == [1, 0, 1]
    assert env.drive_state.steps.tolist() == [0, 5, 0]
    assert not out["done"].any()


def test_step_and_maybe_reset_keeps_the_terminal_observation():
    env = make_env("race", preset=None, batch_size=2, **SHORT)
    td = env.reset()
    for a in fixed_actions(10, 2, 2):
        td[ACTION] = a
        step, td = env.step_and_maybe_reset(td)
    assert step["next", "truncated"].all(), "10 steps of 0.05 s reach the 0.5 s time limit"
    assert not torch.equal(step["next", OBSERVATION], td[OBSERVATION])
    assert td[EPISODE].squeeze(-1).tolist() == [1, 1]
    assert (td[OBSERVATION][:, 17:] == 0).sum() >= 2, "the reset rows start at rest"


def test_episode_counters_survive_in_place_changes_to_handed_out_tensors():
    """TorchRL's ``Collector.reset`` zeroes the tensors it holds in place; the env's counters must
    not be among them (they were, and a restarted collector repeated every slot's first draws)."""
    env = make_env("race", preset=None, batch_size=2, **SHORT)
    td = env.reset()
    for a in fixed_actions(10, 2, 2):
        td[ACTION] = a
        step, td = env.step_and_maybe_reset(td)
    assert td[EPISODE].squeeze(-1).tolist() == [1, 1]
    step.zero_()
    td.zero_()
    assert env.reset()[EPISODE].squeeze(-1).tolist() == [2, 2]


def test_a_restored_slot_state_repeats_the_next_resets_draws():
    env = make_env("race", preset=None, batch_size=3, seed=5, **SHORT)
    env.reset()
    saved = env.slot_state()
    first = env.reset()[OBSERVATION]
    env.reset()
    env.load_slot_state(saved)
    assert torch.equal(env.reset()[OBSERVATION], first)
    with pytest.raises(ValueError, match="slot state of 3 slots for an env of 2"):
        make_env("race", preset=None, batch_size=2, **SHORT).load_slot_state(saved)


def test_non_finite_actions_raise_naming_the_slots():
    env = make_env("race", preset=None, batch_size=4)
    td = env.reset()
    td[ACTION] = torch.zeros(4, 2)
    td[ACTION][1, 0] = float("nan")
    td[ACTION][3, 1] = float("inf")
    with pytest.raises(ValueError, match=r"slot\(s\) \[1, 3\]"):
        env.step(td)


def test_wrong_action_shape_raises():
    env = make_env("race", preset=None, batch_size=2)
    td = env.reset()
    td[ACTION] = torch.zeros(2, 3)
    with pytest.raises(ValueError, match=r"action must have shape \[2, 2\]"):
        env.step(td)


def test_out_of_range_actions_are_clipped_to_the_bounds():
    actions = torch.tensor([[[3.0, 7.0]], [[-5.0, 2.0]], [[0.5, -9.0]]])
    clipped = run(make_env("race", preset=None, batch_size=1), actions.clamp(-1, 1))
    raw = run(make_env("race", preset=None, batch_size=1), actions)
    assert torch.equal(raw["next", OBSERVATION], clipped["next", OBSERVATION])
    assert (raw["next", *reward_term("action")[1:]] > 0).all(), "the action penalty sees the raw action"


def test_info_keys_of_the_race_are_reported_every_step():
    env = make_env("race", preset=None, batch_size=2)
    td = env.rollout(3, break_when_any_done=False)
    for name in ("progress", "laps", "lap_time", "track_length"):
        assert td.get(info(name)).shape[:2] == (2, 3), name
    assert td.get(info("laps")).dtype == torch.int64
    torch.testing.assert_close(td.get(info("track_length"))[:, 0, 0], torch.full((2,), 3799.994), atol=0.1, rtol=0)


def test_unknown_override_raises_naming_it():
    with pytest.raises(ValueError, match="lidar_raz"):
        make_env("race", preset=None, lidar_raz=3)
    with pytest.raises(ValueError, match="unknown scenario"):
        make_env("highway")
    with pytest.raises(ValueError, match="unknown reward term"):
        make_env("race", preset=None, reward_weights={"speed": 1.0})


def test_overrides_reach_the_config():
    env = make_env(
        "race", preset=None, batch_size=1, lidar_rays=5, vehicle="road_car", vehicle_params={"mass_kg": 1234.0}
    )
    assert env.observation_spec[OBSERVATION].shape[-1] == 5 + 9
    assert float(env.scenario.params.mass_kg) == 1234.0
    bank = make_env("race", preset=None, track=None, road_bank_size=3, heldout=True).scenario.bank
    assert bank.road_id.tolist() == [3, 4, 5]


def test_circuit_shape_keys_reach_the_procedural_bank_and_bad_ones_raise():
    """The default 8 m hairpin limit is below ``bezier_circuit``'s own 15 m: a corner between the
    two shows the key reached the generator."""
    plain = make_env("race", preset=None, track=None, road_bank_size=4).scenario.bank
    radius_m = 1.0 / plain.curvature_1pm.abs().amax(-1)
    assert float(radius_m.min()) >= 8.0 and float(radius_m.min()) < 15.0
    bank = make_env("race", preset=None, track=None, road_bank_size=4, road_length_m=[2500.0, 3000.0]).scenario.bank
    assert 2500.0 * 0.98 <= float(bank.length_m.min()) and float(bank.length_m.max()) <= 3000.0 * 1.02
    narrow = make_env("race", preset=None, track=None, road_bank_size=4, circuit_width_m=[7.0, 7.0]).scenario.bank
    assert torch.allclose(narrow.width_left_m, torch.tensor(3.5)) and torch.allclose(
        narrow.width_right_m, torch.tensor(3.5)
    )
    fingers = make_env("race", preset=None, track=None, road_bank_size=4, circuit_hairpin_probability=0.1).scenario.bank
    assert not torch.equal(fingers.x_m, plain.x_m)
    for key, value in (
        ("circuit_anchors", [2, 5]),
        ("circuit_handle_fraction", [0.5, 0.2]),
        ("circuit_width_m", [0.0, 5.0]),
        ("circuit_hairpin_probability", 1.0),
        ("circuit_min_radius_m", 0.0),
        ("stall_grace_steps", -1),
    ):
        with pytest.raises(ValueError, match=key):
            make_env("race", preset=None, track=None, road_bank_size=1, **{key: value})


@pytest.mark.slow
def test_compiled_env_matches_eager_through_resets():
    """compile=True wraps step, observation and reset rows in torch.compile(fullgraph=True)."""
    actions = fixed_actions(12, 8, 2)
    eager = run(make_env("race", preset=None, batch_size=8, **SHORT), actions)
    env = make_env("race", preset=None, batch_size=8, compile=True, **SHORT)
    compiled = run(env, actions)
    assert compiled["next", "done"].sum() >= 8
    torch.testing.assert_close(compiled["next", OBSERVATION], eager["next", OBSERVATION], rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(compiled["next", "reward"], eager["next", "reward"], rtol=1e-4, atol=1e-4)
    graphs = counters["stats"]["unique_graphs"]
    env.pure_step(env.drive_state, env.task_state, actions[0])  # with grad enabled: the same graphs
    assert counters["stats"]["unique_graphs"] == graphs
