"""Smoke training on the traffic scenarios: +experiment=overtake_td3 and +experiment=lane_change_ppo
compose and train for a few iterations (losses finite, the evaluation reports success and collision)."""

from __future__ import annotations

import pytest
import torch
from hydra import compose, initialize_config_module
from hydra.core.hydra_config import HydraConfig
from omegaconf import open_dict

from codriver.checkpoint import load_checkpoint
from codriver.config import register
from codriver.logger.reader import read_scalars
from codriver.train import run

register()


def _compose(overrides: list[str]):
    with initialize_config_module("codriver.conf", version_base="1.3"):
        cfg = compose("train", overrides=["scale=smoke", "torch_threads=1", *overrides], return_hydra_config=True)
    HydraConfig.instance().set_config(cfg)
    with open_dict(cfg):
        del cfg["hydra"]
    return cfg


@pytest.mark.parametrize("experiment,loss", [("overtake_td3", "loss_qvalue"), ("lane_change_ppo", "loss_objective")])
def test_traffic_experiment_smoke_trains(experiment, loss, tmp_path):
    cfg = _compose([f"+experiment={experiment}", "eval.episodes=1", "eval.max_steps=100", "env.road_bank_size=2"])
    pretrain = cfg.algo.pretrain
    if pretrain.enabled:  # the preset's 262,144 frames, 20 epochs and six 65,536-frame DAgger rounds: 18 min
        pretrain.demonstrations.frames, pretrain.epochs = 2048, 1
        pretrain.dagger.frames, pretrain.dagger.epochs = 512, 1
    assert cfg.env.scenario == experiment.rsplit("_", 1)[0]
    if experiment == "lane_change_ppo":
        assert list(cfg.network.actor) == [500, 300, 100] and cfg.network.activation == "tanh"
    metrics = run(cfg, tmp_path)
    assert {"collision", "outcome_reached_end", "gap_ahead"} <= set(metrics)
    assert load_checkpoint(tmp_path, "last")["frames"] == cfg.total_frames
    values = read_scalars(tmp_path / "run.mcap")[f"/train/{loss}"].values
    assert len(values) >= 1 and torch.isfinite(torch.as_tensor(values)).all()


def test_lane_change_trains_a_cnn_on_the_occupancy_grid_left_unstandardised(tmp_path):
    """``env.occupancy_grid`` with ``network=lane_change_cnn``: the PPO run trains and evaluates, and
    its observation standardisation leaves the grid's 0/1 cells as they are (loc 0, scale 1) while it
    standardises the columns before them."""
    rows, cols = 16, 8
    cfg = _compose(
        [
            "+experiment=lane_change_ppo",
            "algo.pretrain.enabled=false",
            "network=lane_change_cnn",
            f"env.occupancy_grid=[{rows},{cols}]",
            "env.occupancy_ahead_m=12",
            "eval.episodes=1",
            "eval.max_steps=50",
            "env.road_bank_size=2",
        ]
    )
    metrics = run(cfg, tmp_path)
    assert "collision" in metrics
    state = load_checkpoint(tmp_path, "last")
    loc, scale = state["obs_norm"]
    grid = slice(loc.shape[0] - rows * cols, None)
    assert bool((loc[grid] == 0).all()) and bool((scale[grid] == 1).all())
    assert not bool((scale[: grid.start] == 1).all())
    conv = [k for k in state["policy"] if ".conv." in k]
    assert conv, "the checkpointed actor has no convolution"
    values = read_scalars(tmp_path / "run.mcap")["/train/loss_objective"].values
    assert torch.isfinite(torch.as_tensor(values)).all()
