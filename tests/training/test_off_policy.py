"""The off-policy loop sets Hug-DRL's learning-episode index l (eq. 9) from the training episodes
completed over all env slots, whatever the rows' per-slot episode counters say."""

from __future__ import annotations

import torch
from hydra import compose, initialize_config_module
from omegaconf import open_dict
from tensordict.utils import unravel_key

from codriver.config import register
from codriver.keys import DONE, EPISODE, NEXT, OBSERVATION, TERMINATED
from codriver.training import trainer_class

register()


def _trainer(tmp_path, algo: str, *overrides: str):
    with initialize_config_module("codriver.conf", version_base="1.3"):
        cfg = compose(
            "train",
            overrides=[
                "+experiment=smoke",
                "torch_threads=1",
                f"algo={algo}",
                "logger=none",
                "eval.episodes=1",
                "algo.batch_size=4",
                *overrides,
            ],
        )
    with open_dict(cfg):
        cfg.algo.init_random_frames = 0
    return trainer_class(cfg.algo.family)(cfg, tmp_path)


def _batch(trainer, dones: torch.Tensor, episode_entry: int):
    n, t = dones.shape
    with torch.no_grad():
        batch = trainer.env.rollout(t, trainer.policy, break_when_any_done=False)
    batch.set((NEXT, DONE), dones[..., None])
    batch.set((NEXT, TERMINATED), dones[..., None])
    batch.set(EPISODE, torch.full((n, t, 1), episode_entry, dtype=torch.int64))
    return batch


def test_learning_episode_counts_completed_training_episodes(tmp_path):
    trainer = _trainer(tmp_path, "hug_td3")
    n = trainer.env.batch_size[0]
    assert int(trainer.loss.learning_episode) == 0
    first = torch.zeros(n, 8, dtype=torch.bool)
    first[0, 3] = first[0, 7] = True
    first[n - 1, 5] = True
    trainer.update(_batch(trainer, first, episode_entry=1000))
    assert int(trainer.loss.learning_episode) == 3
    second = torch.zeros(n, 8, dtype=torch.bool)
    second[:, 2] = True
    trainer.update(_batch(trainer, second, episode_entry=0))
    assert int(trainer.loss.learning_episode) == 3 + n
    assert int(trainer.modules_state()["loss"]["learning_episode"]) == 3 + n


def test_one_sample_call_gives_every_update_its_own_replay_minibatch(tmp_path):
    trainer = _trainer(tmp_path, "td3", "algo.updates_per_batch=5")
    n = trainer.env.batch_size[0]
    trainer.buffer.extend(_batch(trainer, torch.zeros(n, 8, dtype=torch.bool), 0).reshape(-1))
    minibatches = trainer.minibatches()
    assert minibatches.batch_size == torch.Size([5, 4])
    index = minibatches.get("index")
    assert int(index.min()) >= 0 and int(index.max()) < len(trainer.buffer) == 8 * n
    stored = trainer.buffer.storage[index.reshape(-1)]
    torch.testing.assert_close(minibatches.get(OBSERVATION).reshape(20, -1), stored.get(OBSERVATION))


def test_replay_buffer_keeps_only_what_the_loss_reads(tmp_path):
    for algo, overrides in (("td3", ()), ("hug_td3", ("human=simulated",))):
        trainer = _trainer(tmp_path / algo, algo, *overrides)
        n = trainer.env.batch_size[0]
        batch = _batch(trainer, torch.zeros(n, 8, dtype=torch.bool), 0)
        assert ("next", "info", "time") in batch.keys(True, True)  # the collector's infos are in the batch
        trainer.update(batch)
        stored = trainer.buffer.storage[torch.arange(len(trainer.buffer))]
        assert len(trainer.buffer) == 8 * n
        kept = set(stored.keys(True, True)) - {"index"}  # the buffer's own row index
        assert kept == {unravel_key(k) for k in trainer.loss.in_keys}, algo
        torch.testing.assert_close(stored.get(OBSERVATION), batch.get(OBSERVATION).reshape(8 * n, -1))
