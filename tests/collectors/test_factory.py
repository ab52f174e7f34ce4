"""Collector / replay-buffer / exploration factories."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.data import Bounded
from torchrl.envs import ExplorationType, set_exploration_type

from codriver.collectors.factory import CollectorSpec, exploration_policy, replay_buffer
from codriver.envs import make_env
from codriver.networks import NetworkSpec


def test_frames_per_batch_is_workers_x_envs_x_steps_and_rounding():
    assert CollectorSpec(num_envs=8, steps_per_env=4).frames_per_batch == 32
    spec = CollectorSpec(num_envs=8, steps_per_env=4, kind="multi_sync", num_workers=3)
    assert spec.frames_per_batch == 96 and spec.round_frames(97) == 192 and spec.round_frames(96) == 96


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"kind": "ray"}, "collector.kind"),
        ({"num_envs": 0}, "collector.num_envs"),
        ({"num_workers": 2}, "multi_sync"),
    ],
)
def test_bad_collector_spec_names_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        CollectorSpec(**kwargs)


def test_sync_collector_yields_b_by_t_batches():
    env = make_env("race", preset=None, batch_size=4, track=None, road_bank_size=2)
    policy = NetworkSpec(actor=[8]).td3_actor(env.observation_spec["observation"].shape[-1], env.action_spec_unbatched)
    collector = CollectorSpec(num_envs=4, steps_per_env=5).make(env, policy, total_frames=40)
    shapes = [tuple(batch.shape) for batch in collector]
    collector.shutdown()
    assert shapes == [(4, 5), (4, 5)]


def test_minibatch_buffer_is_one_disjoint_pass():
    rb = replay_buffer(64, 16, "cpu", without_replacement=True)
    rb.extend(TensorDict({"i": torch.arange(64)}, [64]))
    seen = torch.cat([mb["i"] for mb in rb])
    assert sorted(seen.tolist()) == list(range(64))


def test_exploration_noise_only_when_exploring_and_clipped():
    spec = Bounded(-1.0, 1.0, shape=(2,))
    actor = TensorDictModule(lambda obs: torch.full((obs.shape[0], 2), 0.9), ["observation"], ["action"])
    policy = exploration_policy(actor, spec, sigma_init=2.0, sigma_end=0.1, annealing_frames=100)
    td = TensorDict({"observation": torch.zeros(256, 3)}, [256])
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        assert torch.equal(policy(td.clone())["action"], torch.full((256, 2), 0.9))
    with set_exploration_type(ExplorationType.RANDOM):
        noisy = policy(td.clone())["action"]
    assert noisy.std() > 0.3 and noisy.abs().max() <= 1.0
    policy[-1].step(100)
    assert float(policy[-1].sigma) == pytest.approx(0.1)


def test_exploration_sigma_anneals_linearly_per_frame_in_one_step():
    spec = Bounded(-1.0, 1.0, shape=(2,))
    actor = TensorDictModule(lambda obs: obs[..., :2], ["observation"], ["action"])
    noise = exploration_policy(actor, spec, sigma_init=0.5, sigma_end=0.05, annealing_frames=1000)[-1]
    noise.step(100)  # 0.5 - 100 x 0.45 / 1000
    assert float(noise.sigma) == pytest.approx(0.455, abs=1e-6)
    noise.step(0)
    assert float(noise.sigma) == pytest.approx(0.455, abs=1e-6)
    noise.step(10_000)  # past the annealing frames: held at sigma_end
    assert float(noise.sigma) == pytest.approx(0.05, abs=1e-7)
