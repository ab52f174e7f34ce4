"""A tiny batched driving-like env for the collectors tests (until codriver.envs lands).

State per slot: lateral offset d (m) and speed v (m/s). Action [steer, throttle_brake] in [-1, 1]:
d += 0.1 * steer, v += throttle_brake. The observation repeats the last executed action, so a
test can check what the env really received. Terminated at |d| > 1, truncated after max_steps.
"episode" counts the episodes of each slot.
"""

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs import EnvBase, StepCounter, TransformedEnv

from codriver.keys import ACTION, EPISODE, OBSERVATION


class LaneEnv(EnvBase):
    def __init__(self, num_envs: int = 4, seed: int = 0):
        super().__init__(device="cpu", batch_size=torch.Size([num_envs]))
        n = num_envs
        self.observation_spec = Composite(
            {
                OBSERVATION: Unbounded(shape=(n, 4)),
                EPISODE: Unbounded(shape=(n, 1), dtype=torch.int64),
            },
            shape=(n,),
        )
        self.action_spec = Bounded(low=-1.0, high=1.0, shape=(n, 2))
        self.reward_spec = Unbounded(shape=(n, 1))
        self.generator = torch.Generator().manual_seed(seed)
        self.offset_m = torch.zeros(n)
        self.speed_mps = torch.zeros(n)
        self.last_action = torch.zeros(n, 2)
        self.episode = torch.full((n, 1), -1, dtype=torch.int64)

    def _set_seed(self, seed):
        if seed is not None:
            self.generator.manual_seed(seed)

    def _observation(self):
        return torch.cat([self.offset_m[:, None], self.speed_mps[:, None], self.last_action], dim=-1)

    def _reset(self, tensordict, **kwargs):
        n = self.batch_size[0]
        mask = torch.ones(n, dtype=torch.bool)
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict["_reset"].reshape(n)
        fresh = torch.rand(n, generator=self.generator) - 0.5
        self.offset_m = torch.where(mask, fresh, self.offset_m)
        self.speed_mps = torch.where(mask, 0.0, self.speed_mps)
        self.last_action = torch.where(mask[:, None], 0.0, self.last_action)
        self.episode = self.episode + mask[:, None]
        done = torch.zeros(n, 1, dtype=torch.bool)
        return TensorDict(
            {OBSERVATION: self._observation(), EPISODE: self.episode.clone(), "done": done, "terminated": done.clone()},
            batch_size=self.batch_size,
        )

    def _step(self, tensordict):
        action = tensordict[ACTION].clamp(-1.0, 1.0)
        self.offset_m = self.offset_m + 0.1 * action[:, 0]
        self.speed_mps = self.speed_mps + action[:, 1]
        self.last_action = action.clone()
        terminated = (self.offset_m.abs() > 1.0)[:, None]
        return TensorDict(
            {
                OBSERVATION: self._observation(),
                EPISODE: self.episode.clone(),
                "reward": -self.offset_m.abs()[:, None],
                "done": terminated.clone(),
                "terminated": terminated,
            },
            batch_size=self.batch_size,
        )


def make_lane_env(num_envs: int = 4, max_steps: int = 20, seed: int = 0) -> TransformedEnv:
    return TransformedEnv(LaneEnv(num_envs, seed), StepCounter(max_steps=max_steps))


def lane_expert(td):
    """Steers back to the lane centre, holds speed at 1 m/s."""
    observation = td[OBSERVATION]
    steer = (-5.0 * observation[:, 0]).clamp(-1.0, 1.0)
    throttle = (1.0 - observation[:, 1]).clamp(-1.0, 1.0)
    return torch.stack([steer, throttle], dim=-1)


@pytest.fixture
def lane_env():
    """Factory: lane_env(num_envs=4, max_steps=20, seed=0) -> TransformedEnv."""
    return make_lane_env


@pytest.fixture(name="lane_expert")
def lane_expert_fixture():
    return lane_expert
