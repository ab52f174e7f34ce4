"""Which scripted expert drives each scenario: the autopilot on race and tor, ``LaneExpert`` on the
traffic scenarios, as the simulated human of a training run and as the demonstrator of BC."""

from __future__ import annotations

import pytest
import torch
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

from codriver.collectors import load_demonstrations
from codriver.collectors.humans import AutopilotExpert, ExpertPolicy, scenario_expert
from codriver.config import register
from codriver.envs import make_env
from codriver.envs.lane_expert import LaneExpert
from codriver.keys import ACTION
from codriver.training import trainer_class
from codriver.training.common import derived_seed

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
