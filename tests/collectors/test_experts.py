"""Which scripted expert drives each scenario: the autopilot on race and tor, ``LaneExpert`` on the
traffic scenarios, as the simulated human of a training run and as the demonstrator of BC."""

from __future__ import annotations

import pytest
import torch
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf
from tensordict.nn import TensorDictModule

from codriver.collectors import load_demonstrations
from codriver.collectors.humans import AutopilotExpert, ExpertPolicy, scenario_expert
from codriver.config import register
from codriver.envs import make_env
from codriver.envs.lane_expert import LaneExpert
from codriver.keys import ACTION, EXPERT_ACTION, OBSERVATION
from codriver.training import trainer_class
from codriver.training.common import derived_seed
from codriver.training.pretrain import expert_labelled_rollout

register()
TINY = [
    "+experiment=smoke",
    "collector.num_envs=4",
    "collector.steps_per_env=32",
    "eval.episodes=1",
    "obs_norm.init_steps=2",
    "env.road_bank_size=2",
    "logger=none",
]


def _trainer(overrides, tmp_path):
    with initialize_config_module("codriver.conf", version_base="1.3"):
        cfg = compose("train", overrides=[*TINY, *overrides])
    OmegaConf.resolve(cfg)
    return trainer_class(cfg.algo.family)(cfg, tmp_path)


@pytest.mark.parametrize(
    "scenario, expected",
    [("race", AutopilotExpert), ("tor", AutopilotExpert), ("overtake", LaneExpert), ("lane_change", LaneExpert)],
)
def test_each_scenario_gets_its_expert(scenario, expected):
    env = make_env(scenario, batch_size=2, road_bank_size=2)
    expert = scenario_expert(env)
    assert type(expert) is expected
    td = env.reset()
    assert env.action_spec.is_in(ExpertPolicy(expert)(td)[ACTION])


def test_simulated_human_on_overtake_drives_the_lane_expert(tmp_path):
    trainer = _trainer(["algo=hug_td3", "env=overtake", "human=simulated"], tmp_path)
    assert isinstance(trainer.expert, LaneExpert) and trainer.human.expert is trainer.expert
    assert trainer.expert.env is trainer.env.base_env


def test_overtake_demonstrations_come_from_the_lane_expert(tmp_path):
    trainer = _trainer(["algo=bc", "env=overtake", "algo.demonstrations.frames=64"], tmp_path)
    demos, metadata = load_demonstrations(tmp_path / "demonstrations")
    assert metadata["driver"] == "expert" and metadata["scenario"] == "overtake"

    def replay(expert_class):
        twin = trainer.base_env(train=True, seed=derived_seed(trainer.cfg.seed, "demonstrations"))
        return twin.rollout(demos.shape[1], ExpertPolicy(expert_class(twin)), break_when_any_done=False)[ACTION]

    torch.testing.assert_close(demos[ACTION], replay(LaneExpert))
    assert not torch.allclose(demos[ACTION], replay(AutopilotExpert))


def test_dart_noise_is_added_to_the_executed_action_only_and_clipped_to_the_box():
    """DART: ACTION = clip(expert + N(0, std^2)) to the layout's box (accelerate_brake: steer in [-1, 1],
    pedals in [0, 1]) with the policy's own generator; the label is the expert's."""
    env = make_env("lane_change", batch_size=64, road_bank_size=2)
    expert = scenario_expert(env)
    policy = ExpertPolicy(expert, noise_std=0.5, action_spec=env.action_spec_unbatched, seed=3)
    td = policy(env.reset())
    clean = expert(td)
    noise = torch.randn(clean.shape, generator=torch.Generator().manual_seed(3)) * 0.5
    torch.testing.assert_close(td[EXPERT_ACTION], clean)
    low, high = torch.tensor([-1.0, 0.0, 0.0]), torch.tensor([1.0, 1.0, 1.0])  # steer, accelerate, brake
    torch.testing.assert_close(td[ACTION], torch.maximum(torch.minimum(clean + noise, high), low))
    assert (td[ACTION][:, 1:] == 0.0).any(), "a std of 0.5 must clip some pedal entries at 0"
    with pytest.raises(ValueError, match="action_spec"):
        ExpertPolicy(expert, noise_std=0.1)


def test_dart_demonstrations_label_the_expert_action(tmp_path):
    trainer = _trainer(
        ["algo=bc", "env=lane_change", "algo.demonstrations.frames=64", "algo.demonstrations.noise_std=0.2"], tmp_path
    )
    demos, _ = load_demonstrations(tmp_path / "demonstrations")
    assert not torch.allclose(demos[ACTION], demos[EXPERT_ACTION])
    loc, scale = trainer.obs_norm
    torch.testing.assert_close(trainer.demos[ACTION], demos[EXPERT_ACTION].reshape(-1, demos[ACTION].shape[-1]))
    raw_observation = demos[OBSERVATION].reshape(-1, loc.shape[-1])
    torch.testing.assert_close(trainer.demos[OBSERVATION], (raw_observation - loc) / scale)


def _braking_policy(env):
    """Straight ahead on full brake: an action the lane expert never gives at the start of a road."""
    action = torch.tensor([0.0, 0.0, 1.0]).expand(env.batch_size[0], 3)  # steer, accelerate, brake
    return TensorDictModule(lambda observation: action.clone(), in_keys=[OBSERVATION], out_keys=[ACTION])


def test_dagger_rollout_is_driven_by_the_learner_and_labelled_by_the_expert():
    """DAgger's data: the states are those of the learner's own rollout, the labels the expert's
    action in each of them (not the executed one)."""
    env = make_env("lane_change", batch_size=4, road_bank_size=2, seed=5)
    learner = _braking_policy(env)
    data = expert_labelled_rollout(env, learner, scenario_expert(env), frames=4 * 6)
    same = make_env("lane_change", batch_size=4, road_bank_size=2, seed=5)
    expert = scenario_expert(same)
    td, observations, labels = same.reset(), [], []
    for _ in range(6):
        labels.append(expert(td))
        observations.append(td[OBSERVATION])
        _, td = same.step_and_maybe_reset(learner(td))
    torch.testing.assert_close(data[OBSERVATION], torch.stack(observations, 1).reshape(-1, data[OBSERVATION].shape[-1]))
    torch.testing.assert_close(data[ACTION], torch.stack(labels, 1).reshape(-1, 3))
    assert (data[ACTION][:, 2] < 1.0).all(), "the labels must be the expert's, not the executed full brake"


def test_dagger_rounds_refit_the_clone_and_reject_bad_settings(tmp_path):
    pretrain = ["algo=ppo", "algo.minibatch_size=64", "algo.pretrain.enabled=true"]
    pretrain.append("algo.pretrain.demonstrations.frames=64")
    clone = _trainer(pretrain, tmp_path / "clone")
    rounds = ["algo.pretrain.dagger.rounds=1", "algo.pretrain.dagger.frames=64"]
    dagger = _trainer([*pretrain, *rounds], tmp_path / "dagger")
    params = dict(clone.actor.named_parameters())
    assert any(not torch.equal(value, params[name]) for name, value in dagger.actor.named_parameters())
    with pytest.raises(ValueError, match="algo.pretrain.dagger"):
        _trainer([*pretrain, "algo.pretrain.dagger.rounds=1", "algo.pretrain.dagger.epochs=0"], tmp_path / "bad")
