"""codriver.losses.TD3Loss: contract, hand-computed TD target, delayed updates, one-step bandit."""

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.modules import ValueOperator

from codriver.keys import ACTION, DONE, NEXT, OBSERVATION, REWARD, TERMINATED, TRUNCATED
from codriver.losses.td3 import TD3Loss

from ._contract import LossContract
from ._toys import (
    ACTION_SPEC,
    QUADRATIC_BANDIT,
    FixedLinear,
    make_actor,
    make_qvalue,
    make_transitions,
    updates_to_solve_bandit,
)


class TestTD3LossContract(LossContract):
    renamable_keys = ("reward", "terminated")  # TD(0) never reads "done": the contract would say so

    def make_loss_and_batch(self):
        torch.manual_seed(1)
        return TD3Loss(make_actor(), make_qvalue(), action_spec=ACTION_SPEC), make_transitions()

    def written_keys(self, loss):
        return (loss.tensor_keys.priority,)


def test_target_bootstraps_on_truncated_not_on_terminated():
    """Hug-DRL eq. (4): z = r + gamma * (1 - terminated) * min_k Q'_k(s', pi'(s') + noise)."""
    gamma = 0.9
    # actor a = 0.5 * s (1-D, inside the bounds); critics Q1 = s + a + 1, Q2 = 2 s + a
    actor = TensorDictModule(FixedLinear([[0.5]], [0.0]), [OBSERVATION], [ACTION])
    q1 = ValueOperator(FixedLinear([[1.0], [1.0]], [1.0]), in_keys=[OBSERVATION, ACTION])
    q2 = ValueOperator(FixedLinear([[2.0], [1.0]], [0.0]), in_keys=[OBSERVATION, ACTION])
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
    """Hug-DRL eq. (3): the target action is clip(pi'(s') + clip(eps, -c, c), low, high)."""
    actor = TensorDictModule(FixedLinear([[0.0]], [0.9]), [OBSERVATION], [ACTION])  # pi'(s') = 0.9
    q = ValueOperator(FixedLinear([[0.0], [1.0]], [0.0]), in_keys=[OBSERVATION, ACTION])  # Q = a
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


def test_actor_loss_is_minus_q1_and_never_passes_through_the_second_critic():
    """Hug-DRL eq. (6): loss_actor = -mean Q_1(s, pi(s)); a NaN in Q_2's action weight would reach
    the actor's gradient through any evaluation of Q_2 (0 x NaN), so Q_2 must stay out."""
    actor = TensorDictModule(FixedLinear([[0.5]], [0.0]), [OBSERVATION], [ACTION])  # pi(s) = 0.5 s
    q1 = ValueOperator(FixedLinear([[1.0], [1.0]], [1.0]), in_keys=[OBSERVATION, ACTION])  # Q1 = s + a + 1
    q2 = ValueOperator(FixedLinear([[0.0], [float("nan")]], [0.0]), in_keys=[OBSERVATION, ACTION])
    loss = TD3Loss(actor, [q1, q2], bounds=(-10.0, 10.0), gamma=0.9)
    batch = TensorDict({OBSERVATION: torch.tensor([[0.0], [2.0]])}, [2])
    loss_actor, meta = loss.actor_loss(batch)
    # Q1(s, 0.5 s) = 1.5 s + 1: 1 and 4
    torch.testing.assert_close(meta["state_action_value_actor"], torch.tensor([1.0, 4.0]))
    torch.testing.assert_close(loss_actor, torch.tensor(-2.5))
    loss_actor.backward()
    weight = loss.actor_network_params.get(("module", "weight"))
    # d(-mean Q1)/dw = -mean(dQ1/da * s) = -mean(s) = -1
    torch.testing.assert_close(weight.grad, torch.tensor([[-1.0]]))
    assert all(p.grad is None for p in loss.qvalue_network_params.values(True, True))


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


@pytest.mark.slow
def test_td3_solves_the_one_step_bandit():
    """r = -(a - 0.8 s_0)^2: the greedy policy reaches a mean error < 0.05 within 1500 updates."""

    def make(actor, critic):
        return TD3Loss(actor, critic, bounds=(-1.0, 1.0))

    assert updates_to_solve_bandit(make, QUADRATIC_BANDIT, seed=0, human_fraction=0.0) <= 1500
