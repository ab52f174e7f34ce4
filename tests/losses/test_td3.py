"""codriver.losses.TD3Loss: contract, hand-computed TD target, delayed updates, one-step bandit."""

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.data import Bounded
from torchrl.modules import MLP, TanhModule, ValueOperator

from codriver.keys import ACTION, DONE, NEXT, OBSERVATION, REWARD, TERMINATED, TRUNCATED
from codriver.losses.td3 import TD3Loss

from ._contract import LossContract

OBS_DIM, ACT_DIM, BATCH = 3, 2, 16
ACTION_SPEC = Bounded(-1.0, 1.0, shape=(ACT_DIM,))


def make_actor(obs_dim: int = OBS_DIM, act_dim: int = ACT_DIM, spec=ACTION_SPEC) -> TensorDictSequential:
    """Deterministic tanh-squashed MLP actor, observation -> action."""
    return TensorDictSequential(
        TensorDictModule(MLP(in_features=obs_dim, out_features=act_dim, num_cells=[16]), [OBSERVATION], ["param"]),
        TanhModule(["param"], [ACTION], spec=spec),
    )


def make_qvalue(obs_dim: int = OBS_DIM, act_dim: int = ACT_DIM) -> ValueOperator:
    return ValueOperator(MLP(in_features=obs_dim + act_dim, out_features=1, num_cells=[16]), in_keys=[OBSERVATION, ACTION])


def make_batch(batch_size: int = BATCH, obs_dim: int = OBS_DIM, act_dim: int = ACT_DIM) -> TensorDict:
    """A random transition batch with the DESIGN.md keys (some terminated, some truncated)."""
    terminated = torch.rand(batch_size, 1) < 0.25
    truncated = ~terminated & (torch.rand(batch_size, 1) < 0.25)
    return TensorDict(
        {
            OBSERVATION: torch.randn(batch_size, obs_dim),
            ACTION: torch.rand(batch_size, act_dim) * 2 - 1,
            NEXT: {
                OBSERVATION: torch.randn(batch_size, obs_dim),
                REWARD: torch.randn(batch_size, 1),
                DONE: terminated | truncated,
                TERMINATED: terminated,
                TRUNCATED: truncated,
            },
        },
        [batch_size],
    )


class TestTD3LossContract(LossContract):
    renamable_keys = ("reward", "terminated")  # TD(0) never reads "done": the contract would say so

    def make_loss_and_batch(self):
        torch.manual_seed(1)
        return TD3Loss(make_actor(), make_qvalue(), action_spec=ACTION_SPEC), make_batch()

    def written_keys(self, loss):
        return (loss.tensor_keys.priority,)


class _Linear(nn.Module):
    """y = x @ w + b with fixed weights: a network whose outputs a test can compute by hand."""

    def __init__(self, weight: list[list[float]], bias: list[float]):
        super().__init__()
        self.weight = nn.Parameter(torch.tensor(weight))
        self.bias = nn.Parameter(torch.tensor(bias))

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        return torch.cat(inputs, -1) @ self.weight + self.bias


def test_target_bootstraps_on_truncated_not_on_terminated():
    """Hug-DRL (000) eq. (4): z = r + gamma * (1 - terminated) * min_k Q'_k(s', pi'(s') + noise)."""
    gamma = 0.9
    # actor a = 0.5 * s (1-D, inside the bounds); critics Q1 = s + a + 1, Q2 = 2 s + a
    actor = TensorDictModule(_Linear([[0.5]], [0.0]), [OBSERVATION], [ACTION])
    q1 = ValueOperator(_Linear([[1.0], [1.0]], [1.0]), in_keys=[OBSERVATION, ACTION])
    q2 = ValueOperator(_Linear([[2.0], [1.0]], [0.0]), in_keys=[OBSERVATION, ACTION])
    loss = TD3Loss(actor, [q1, q2], bounds=(-1.0, 1.0), policy_noise=0.0, gamma=gamma)
    batch = TensorDict(
        {
            OBSERVATION: torch.tensor([[0.0], [0.0]]),
            ACTION: torch.tensor([[0.0], [0.0]]),
            NEXT: {
                OBSERVATION: torch.tensor([[1.0], [1.0]]),
                REWARD: torch.tensor([[1.0], [2.0]]),
                TERMINATED: torch.tensor([[False], [True]]),
                TRUNCATED: torch.tensor([[True], [False]]),
                DONE: torch.tensor([[True], [True]]),
            },
        },
        [2],
    )
    # s' = 1, pi'(s') = 0.5: Q1' = 2.5, Q2' = 2.5 -> min 2.5
    expected = torch.tensor([1.0 + gamma * 2.5, 2.0])
    _, meta = loss.value_loss(batch)
    torch.testing.assert_close(meta["target_value"], expected)
    # Q_k(s, a) at s = a = 0: Q1 = 1, Q2 = 0; l2 loss summed over critics, mean over the batch
    z = expected
    hand_loss = ((z - 1.0) ** 2 + (z - 0.0) ** 2).mean()
    torch.testing.assert_close(loss.value_loss(batch)[0], hand_loss)


def test_target_policy_noise_is_clipped_and_action_bounded():
    """Hug-DRL (000) eq. (3): the target action is clip(pi'(s') + clip(eps, -c, c), low, high)."""
    actor = TensorDictModule(_Linear([[0.0]], [0.9]), [OBSERVATION], [ACTION])  # pi'(s') = 0.9
    q = ValueOperator(_Linear([[0.0], [1.0]], [0.0]), in_keys=[OBSERVATION, ACTION])  # Q = a
    loss = TD3Loss(actor, [q, q], bounds=(-1.0, 1.0), policy_noise=10.0, noise_clip=0.3, gamma=1.0)
    n = 256
    batch = TensorDict(
        {
            OBSERVATION: torch.zeros(n, 1),
            ACTION: torch.zeros(n, 1),
            NEXT: {
                OBSERVATION: torch.zeros(n, 1),
                REWARD: torch.zeros(n, 1),
                TERMINATED: torch.zeros(n, 1, dtype=torch.bool),
                DONE: torch.zeros(n, 1, dtype=torch.bool),
            },
        },
        [n],
    )
    torch.manual_seed(0)
    target = loss.value_loss(batch)[1]["target_value"]  # = the noisy target action
    # noise of std 10 clipped to +-0.3, then the action clipped to 1: values in {0.6, 1.0}
    assert target.min() == pytest.approx(0.6) and target.max() == pytest.approx(1.0)
    assert ((target - 0.6).abs() < 1e-6).float().mean() > 0.3


def test_delayed_actor_updates_and_soft_target_updates():
    loss = TD3Loss(make_actor(), make_qvalue(), action_spec=ACTION_SPEC, policy_update_delay=3, tau=0.25)
    assert [n for n in range(1, 10) if loss.actor_update_due(n)] == [3, 6, 9]
    with pytest.raises(ValueError, match="num_value_updates"):
        loss.actor_update_due(0)
    online = loss.actor_network_params.get(("module", "0", "module", "0", "bias"))
    target = loss.target_actor_network_params.get(("module", "0", "module", "0", "bias"))
    before = target.detach().clone()
    with torch.no_grad():
        online.add_(1.0)
    loss.target_updater.step()
    torch.testing.assert_close(target, before + 0.25 * (online.detach() - before))


@pytest.mark.parametrize(
    "kwargs, match",
    [({"gamma": 1.5}, "gamma"), ({"tau": 0.0}, "tau"), ({"policy_update_delay": 0}, "policy_update_delay")],
)
def test_bad_arguments_are_named(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TD3Loss(make_actor(), make_qvalue(), action_spec=ACTION_SPEC, **kwargs)
