"""The study's simulated manual driver: its commands reach the car exactly its lag later."""

from __future__ import annotations

import torch

from codriver.envs import make_env
from codriver.envs.lane_expert import LaneExpert
from codriver.guidance.study import ManualDriver, ManualDriverConfig


def test_manual_driver_lags_the_expert_by_its_reaction_steps():
    env = make_env("overtake", batch_size=2, seed=3, road_bank_size=2, layout="test1")
    td = env.reset()
    cfg = ManualDriverConfig(lag_steps=(3, 3), steer_noise=(0.0, 0.0), pedal_noise=(0.0, 0.0))
    driver = ManualDriver(env, cfg)
    actions = [driver(td) for _ in range(4)]
    for a in actions[:3]:
        torch.testing.assert_close(a, torch.zeros(2, 2))
    torch.testing.assert_close(actions[3], LaneExpert(env)(td))


def test_outcome_rates_are_shares_of_the_episodes():
    from codriver.envs.scenarios.multi_lane import OUTCOMES
    from codriver.guidance.study import outcome_rates

    codes = torch.tensor([OUTCOMES.index(n) for n in ("reached_end", "reached_end", "collision", "reached_end")])
    assert outcome_rates(codes) == {"reached_end": 0.75, "collision": 0.25}
