"""What the Hug-DRL study adds to the off-policy loop: the actor's supervised pre-initialisation on
the expert's demonstrations, and the training statistics the study reports."""

from __future__ import annotations

import json
import math

import pytest
import torch
from hydra import compose, initialize_config_module
from tensordict import TensorDict
from torchrl.envs import ExplorationType, set_exploration_type

from codriver.config import register
from codriver.keys import DONE, HUMAN_INTERVENE, INFO, NEXT, OBSERVATION, REWARD
from codriver.training import trainer_class
from codriver.training.pretrain import pretrain_actor

register()


def _trainer(tmp_path, *overrides):
    with initialize_config_module("codriver.conf", version_base="1.3"):
        cfg = compose(
            "train",
            overrides=[
                "+experiment=smoke",
                "torch_threads=1",
                "algo=td3",
                "logger=none",
                "eval.episodes=1",
                *overrides,
            ],
        )
    return trainer_class(cfg.algo.family)(cfg, tmp_path)


def _mse_to(actor, demos):
    with torch.no_grad():
        return float(((actor(demos.select(OBSERVATION).clone()).get("action") - demos.get("action")) ** 2).mean())


def test_pre_initialised_actor_imitates_the_expert_and_the_targets_start_from_it(tmp_path):
    pretrain = ["algo.pretrain.enabled=true", "algo.pretrain.demonstrations.frames=256", "algo.pretrain.epochs=40"]
    trainer = _trainer(tmp_path / "pre", *pretrain)
    fresh = _trainer(tmp_path / "fresh")
    demos = TensorDict.load_memmap(tmp_path / "pre" / "demonstrations" / "data").reshape(-1)
    loc, scale = trainer.obs_norm
    demos.set(OBSERVATION, (demos.get(OBSERVATION) - loc) / scale)
    assert _mse_to(trainer.actor, demos) < 0.5 * _mse_to(fresh.actor, demos)
    for name, value in trainer.loss.target_actor_network_params.flatten_keys().items():
        assert torch.equal(value, trainer.loss.actor_network_params.flatten_keys()[name]), name


def test_pre_initialised_ppo_actor_imitates_the_expert_in_its_deterministic_action(tmp_path):
    """``algo.pretrain`` on PPO: the TanhNormal actor fitted by its negative log-likelihood; its
    deterministic action (tanh of the location) moves toward the expert's."""
    pretrain = ["algo.pretrain.enabled=true", "algo.pretrain.demonstrations.frames=256", "algo.pretrain.epochs=40"]
    trainer = _trainer(tmp_path / "pre", "algo=ppo", "algo.minibatch_size=64", *pretrain)
    fresh = _trainer(tmp_path / "fresh", "algo=ppo", "algo.minibatch_size=64")
    demos = TensorDict.load_memmap(tmp_path / "pre" / "demonstrations" / "data").reshape(-1)
    loc, scale = trainer.obs_norm
    demos.set(OBSERVATION, (demos.get(OBSERVATION) - loc) / scale)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        assert _mse_to(trainer.actor, demos) < 0.5 * _mse_to(fresh.actor, demos)


def test_obs_norm_from_demonstrations_standardises_the_set_and_every_env(tmp_path):
    """``obs_norm.source=demonstrations``: loc and scale are the raw set's own mean and std (floored at
    ``min_scale``), the set the clone saw has zero mean and unit std wherever the floor did not act,
    and the training and evaluation envs standardise by the same numbers."""
    pretrain = ["algo.pretrain.enabled=true", "algo.pretrain.demonstrations.frames=256", "algo.pretrain.epochs=1"]
    trainer = _trainer(tmp_path, "algo=ppo", "algo.minibatch_size=64", "obs_norm.source=demonstrations", *pretrain)
    raw = TensorDict.load_memmap(tmp_path / "demonstrations" / "data").get(OBSERVATION)
    raw = raw.reshape(-1, raw.shape[-1]).float()
    loc, scale = trainer.obs_norm
    torch.testing.assert_close(loc, raw.mean(0))
    torch.testing.assert_close(scale, raw.std(0).clamp_min(trainer.cfg.obs_norm.min_scale))
    standardised = (raw - loc) / scale
    unfloored = raw.std(0) > trainer.cfg.obs_norm.min_scale
    assert standardised.mean(0).abs().max() < 1e-4
    torch.testing.assert_close(standardised.std(0)[unfloored], torch.ones(int(unfloored.sum())))
    for env in (trainer.env, trainer.eval_env):
        torch.testing.assert_close(env.transform[0].loc, loc)
        torch.testing.assert_close(env.transform[0].scale, scale)


def test_obs_norm_source_needs_demonstrations_and_a_known_name(tmp_path):
    with pytest.raises(ValueError, match="obs_norm.source=demonstrations: this run has no demonstration set"):
        _trainer(tmp_path / "none", "obs_norm.source=demonstrations")
    with pytest.raises(ValueError, match="obs_norm.source must be 'env' or 'demonstrations', got 'demos'"):
        _trainer(tmp_path / "typo", "obs_norm.source=demos")


def test_pretrain_fits_a_linear_expert_and_rejects_no_epochs():
    generator = torch.Generator().manual_seed(0)
    obs = torch.randn(512, 3, generator=generator)
    demos = TensorDict({OBSERVATION: obs, "action": torch.tanh(obs @ torch.tensor([[0.5], [-0.3], [0.2]]))}, [512])
    actor = _trainer_free_actor()
    losses = pretrain_actor(actor, demos, epochs=60, batch_size=64, lr=3e-3)
    assert losses[-1] < 0.05 * losses[0] and _mse_to(actor, demos) < 1e-3
    try:
        pretrain_actor(actor, demos, epochs=0, batch_size=64, lr=1e-3)
    except ValueError as error:
        assert "algo.pretrain.epochs" in str(error)
    else:
        raise AssertionError("epochs=0 must be rejected")


def test_pretrain_by_squared_error_fits_the_ppo_actors_deterministic_action_and_leaves_its_scale():
    """``loss_function="l2"`` on a TanhNormal actor: the squared error of tanh(loc) to a tanh-linear
    expert falls under 1e-3, and the state-independent scale is not trained."""
    from torchrl.data import Bounded

    from codriver.networks import NetworkSpec

    obs = torch.randn(512, 3, generator=torch.Generator().manual_seed(0))
    demos = TensorDict({OBSERVATION: obs, "action": torch.tanh(obs @ torch.tensor([[0.5], [-0.3], [0.2]]))}, [512])
    torch.manual_seed(0)
    actor, _ = NetworkSpec(log_std_init=-1.0).ppo_actor_critic(3, Bounded(-torch.ones(1), torch.ones(1), shape=(1,)))
    scale_before = [p.detach().clone() for n, p in actor.named_parameters() if "scale" in n]
    assert scale_before
    pretrain_actor(actor, demos, epochs=60, batch_size=64, lr=3e-3, loss_function="l2")
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        assert _mse_to(actor, demos) < 1e-3
    scale_after = [p.detach() for n, p in actor.named_parameters() if "scale" in n]
    assert all(torch.equal(a, b) for a, b in zip(scale_before, scale_after))


def test_an_unknown_pretrain_loss_function_is_refused_naming_the_key(tmp_path):
    with pytest.raises(ValueError, match=r"algo.pretrain.loss_function must be null or one of .*got 'l3'"):
        _trainer(tmp_path, "algo=ppo", "algo.pretrain.enabled=true", "algo.pretrain.loss_function=l3")


def test_pretrain_learning_rate_falls_on_a_cosine_to_lr_end(monkeypatch):
    """SGDR eq. 5 over one period: step t of T uses lr_end + (lr - lr_end) (1 + cos(pi t / T)) / 2, with
    T = epochs x floor(N / batch) (500 frames in minibatches of 64: 7 a pass, the short eighth dropped)."""
    used = []
    adam_step = torch.optim.Adam.step

    def recording_step(self, *args, **kwargs):
        used.append(self.param_groups[0]["lr"])
        return adam_step(self, *args, **kwargs)

    monkeypatch.setattr(torch.optim.Adam, "step", recording_step)
    obs = torch.randn(500, 3, generator=torch.Generator().manual_seed(0))
    demos = TensorDict({OBSERVATION: obs, "action": torch.tanh(obs[:, :1])}, [500])
    pretrain_actor(_trainer_free_actor(), demos, epochs=3, batch_size=64, lr=1e-2, lr_end=1e-4)
    steps = 3 * 7
    expected = [1e-4 + (1e-2 - 1e-4) * (1 + math.cos(math.pi * t / steps)) / 2 for t in range(steps)]
    assert used == pytest.approx(expected, rel=1e-9)
    with pytest.raises(ValueError, match="algo.pretrain.lr_end"):
        pretrain_actor(_trainer_free_actor(), demos, epochs=1, batch_size=64, lr=1e-3, lr_end=1e-2)


def _trainer_free_actor():
    from torchrl.data import Bounded

    from codriver.networks import NetworkSpec

    torch.manual_seed(0)
    return NetworkSpec().td3_actor(3, Bounded(-torch.ones(1), torch.ones(1), shape=(1,)))


def test_study_statistics_of_a_batch(tmp_path):
    trainer = _trainer(tmp_path)
    dt_s = trainer.cfg.env.dt_s
    reward = torch.tensor([[1.0, 2.0, 3.0, 4.0], [0.0, 0.0, 0.0, -2.0]]).unsqueeze(-1)
    done = torch.tensor([[False, True, False, False], [False, False, False, True]]).unsqueeze(-1)
    time_s = torch.tensor([[5, 6, 1, 2], [1, 2, 3, 4]]).unsqueeze(-1) * dt_s
    intervene = torch.tensor([[True, True, False, True], [False, True, True, False]]).unsqueeze(-1)
    batch = TensorDict(
        {NEXT: {REWARD: reward, DONE: done, INFO: {"time": time_s}}, HUMAN_INTERVENE: intervene}, batch_size=[2, 4]
    )
    stats = trainer.study_stats(batch)
    assert stats["reward_per_step"] == math.fsum([1, 2, 3, 4, 0, 0, 0, -2]) / 8
    assert stats["episode_length"] == (6 + 4) / 2  # the episodes that ended: 6 and 4 steps
    assert stats["intervention_rate"] == 5 / 8
    assert stats["intervention_starts"] == 3  # slot 0: steps 0 and 3 (a new episode); slot 1: step 1
    again = trainer.study_stats(batch)  # slot 0 intervened on at the end of the last batch: step 0 is no start
    assert again["intervention_starts"] == 2


def test_participants_tally_their_session_and_hirl_reports_the_env_reward(tmp_path):
    trainer = _trainer(
        tmp_path, "algo=hirl_td3", "env=overtake", "human=population", "human.num_participants=3",
        "collector.num_envs=4", "env.road_bank_size=2", "obs_norm.init_steps=2",
    )  # fmt: skip
    steps = 6
    with torch.no_grad():
        batch = trainer.env.rollout(steps, trainer.policy, break_when_any_done=False)
    intervene = torch.zeros(4, steps, 1, dtype=torch.bool)
    intervene[0, 1:4] = intervene[3, 0] = intervene[1, 5] = True  # starts: slot 0 at 1, slot 3 at 0, slot 1 at 5
    batch.set(HUMAN_INTERVENE, intervene)
    env_reward = batch.get((NEXT, REWARD)).clone()
    stats = trainer.update(batch)
    assert stats["reward_per_step"] == pytest.approx(float(env_reward.mean()))  # not the penalised reward
    assert float((batch.get((NEXT, REWARD)) - env_reward).sum()) == pytest.approx(3 * -10.0)
    trainer.save_checkpoint()
    rows = json.loads((tmp_path / "participants.json").read_text())["participants"]
    assert [r["slots"] for r in rows] == [2, 1, 1]  # slots 0 and 3 are participant 0
    assert [r["steps"] for r in rows] == [2 * steps, steps, steps]
    assert [r["human_steps"] for r in rows] == [4, 1, 0]
    assert [r["interventions"] for r in rows] == [2, 1, 0]
    per_slot = env_reward.squeeze(-1).double().sum(-1)
    assert rows[0]["reward"] == pytest.approx(float(per_slot[0] + per_slot[3]))
    assert rows[2]["reward"] == pytest.approx(float(per_slot[2]))
    traits = trainer.human.describe()["participants"]
    assert rows[1]["reaction_delay_s"] == pytest.approx(traits["reaction_delay_s"][1])


def test_max_wall_s_counts_the_time_before_the_loop(tmp_path):
    """The wall-clock limit runs from the trainer's start, so the time its pre-training took counts: a
    trainer that started max_wall_s ago stops after its first batch instead of at total_frames."""
    trainer = _trainer(tmp_path, "algo=ppo", "algo.minibatch_size=64", "max_wall_s=1000", "total_frames=100000")
    trainer.started_s -= 1000.0
    trainer.run()
    assert 0 < trainer.frames < 100000 and trainer.frames == trainer.collector_spec.frames_per_batch
