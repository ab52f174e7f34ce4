"""A training run with ``algo.compile_update=true`` compiles during its first iterations only: over 20
further iterations Dynamo builds no new graph (no recompile of the PPO minibatch loss, of the TD3 critic
and actor losses, and for PPO with ``env.compile=true`` of the training env's step and reset). The
evaluation env stays eager: compiling it too, for its own batch size, made the PPO run 4.5 min instead
of 3 min on 2 cores with an empty inductor cache (1 min with a warm one)."""

from __future__ import annotations

import pytest
import torch
from hydra import compose, initialize_config_module

from codriver.config import register
from codriver.train import run
from codriver.training import trainer_class

register()
WARMUP, TIMED = 3, 20
FRAMES_PER_BATCH = 16 * 16  # scale=smoke: 16 envs x 16 steps


def _compiled_graphs() -> int:
    return int(torch._dynamo.utils.counters["stats"]["unique_graphs"])


@pytest.mark.slow
@pytest.mark.parametrize("algo, compile_env", [("ppo", True), ("td3", False)])
def test_no_recompile_after_warmup(algo, compile_env, tmp_path, monkeypatch):
    warmup = WARMUP + (2 if algo == "td3" else 0)  # td3: two batches of uniform actions, no update
    with initialize_config_module("codriver.conf", version_base="1.3"):
        cfg = compose(
            "train",
            overrides=[
                "+experiment=smoke",
                f"algo={algo}",
                "torch_threads=1",
                "logger=none",
                f"env.compile={compile_env}",
                "+eval.env_overrides.compile=false",  # the evaluation env's own compile would only add minutes
                "algo.compile_update=true",
                f"total_frames={(warmup + TIMED) * FRAMES_PER_BATCH}",
                "eval.episodes=1",
                "eval.max_steps=20",
                "eval.every_frames=1_000_000",
                "checkpoint.every_frames=1_000_000",
            ],
        )
    trainer_type = trainer_class(cfg.algo.family)
    update = trainer_type.update
    graphs_after: list[int] = []

    def counted_update(self, batch):
        metrics = update(self, batch)
        graphs_after.append(_compiled_graphs())
        return metrics

    monkeypatch.setattr(trainer_type, "update", counted_update)
    before = _compiled_graphs()
    run(cfg, tmp_path)
    assert len(graphs_after) == warmup + TIMED
    assert graphs_after[warmup - 1] > before  # the env and the losses were compiled
    new_graphs = [n - graphs_after[warmup - 1] for n in graphs_after[warmup:]]
    assert new_graphs == [0] * TIMED, f"graphs compiled after warm-up, per iteration: {new_graphs}"
