"""codriver.losses.PPOLoss: contract, clipped objective by hand, GAE wiring, value clipping, bandit."""

import math

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torch import nn
from torchrl.envs import ExplorationType, set_exploration_type
from torchrl.modules import MLP, ProbabilisticActor, TanhNormal, ValueOperator
from torchrl.modules.distributions import IndependentNormal

from codriver.keys import ACTION, DONE, NEXT, OBSERVATION, REWARD, TERMINATED
from codriver.losses.ppo import PPOLoss

from ._contract import LossContract
from ._toys import ACT_DIM, ACTION_SPEC, OBS_DIM, FixedLinear

LOG_PROB = "action_log_prob"
ADVANTAGE, VALUE_TARGET, STATE_VALUE = "advantage", "value_target", "state_value"


def make_tanh_actor(obs_dim: int = OBS_DIM, act_dim: int = ACT_DIM) -> ProbabilisticActor:
    """The project's PPO actor shape: MLP -> (loc, scale) -> TanhNormal on [-1, 1]^A."""
    net = nn.Sequential(MLP(in_features=obs_dim, out_features=2 * act_dim, num_cells=[16]), NormalParamExtractor())
    return ProbabilisticActor(
        TensorDictModule(net, [OBSERVATION], ["loc", "scale"]),
        in_keys=["loc", "scale"],
        distribution_class=TanhNormal,
        distribution_kwargs={"low": -1.0, "high": 1.0},
        return_log_prob=True,
        default_interaction_type=ExplorationType.RANDOM,
        spec=ACTION_SPEC,
    )


def make_critic(obs_dim: int = OBS_DIM) -> ValueOperator:
    return ValueOperator(MLP(in_features=obs_dim, out_features=1, num_cells=[16]), in_keys=[OBSERVATION])


def make_rollout(batch_size: int = 16) -> TensorDict:
    """A PPO minibatch: transitions with old log-probs, GAE outputs and old values."""
    action = torch.rand(batch_size, ACT_DIM) * 1.8 - 0.9
    return TensorDict(
        {
            OBSERVATION: torch.randn(batch_size, OBS_DIM),
            ACTION: action,
            LOG_PROB: torch.randn(batch_size) * 0.1 - 1.0,
            ADVANTAGE: torch.randn(batch_size, 1),
            VALUE_TARGET: torch.randn(batch_size, 1),
            STATE_VALUE: torch.randn(batch_size, 1),
            NEXT: {
                OBSERVATION: torch.randn(batch_size, OBS_DIM),
                REWARD: torch.randn(batch_size, 1),
                DONE: torch.zeros(batch_size, 1, dtype=torch.bool),
                TERMINATED: torch.zeros(batch_size, 1, dtype=torch.bool),
            },
        },
        [batch_size],
    )


class TestPPOLossContract(LossContract):
    renamable_keys = ("advantage", "value_target", "sample_log_prob")

    def make_loss_and_batch(self):
        torch.manual_seed(4)
        return PPOLoss(make_tanh_actor(), make_critic()), make_rollout()


class TestPPOLossWithoutValueClipContract(TestPPOLossContract):
    def make_loss_and_batch(self):
        torch.manual_seed(5)
        return PPOLoss(make_tanh_actor(), make_critic(), clip_value=None, normalize_advantage=False), make_rollout()


def test_defaults_are_the_race_papers():
    """Race paper Table A.3 (clip 0.2, value clip 0.2, entropy 0.01, value 0.5, gamma 0.995)
    and Table A.5 (lambda 0.95, advantage normalisation)."""
    loss = PPOLoss(make_tanh_actor(), make_critic())
    assert loss.clip_epsilon.item() == pytest.approx(0.2)
    assert loss.clip_value.item() == pytest.approx(0.2)
    assert loss.entropy_coeff.item() == pytest.approx(0.01)
    assert loss.critic_coeff.item() == pytest.approx(0.5)
    assert loss.normalize_advantage and loss.loss_critic_type == "l2"
    assert type(loss.value_estimator).__name__ == "GAE"
    assert loss.value_estimator.gamma.item() == pytest.approx(0.995)
    assert loss.value_estimator.lmbda.item() == pytest.approx(0.95)


class _Gaussian(nn.Module):
    """loc = w s + b, fixed scale: log-probabilities a test can compute by hand."""

    def __init__(self):
        super().__init__()
        self.loc = FixedLinear([[0.5]], [0.1])

    def forward(self, observation):
        loc = self.loc(observation)
        return loc, torch.full_like(loc, 0.5)


def make_gaussian_actor() -> ProbabilisticActor:
    return ProbabilisticActor(
        TensorDictModule(_Gaussian(), [OBSERVATION], ["loc", "scale"]),
        in_keys=["loc", "scale"],
        distribution_class=IndependentNormal,
        return_log_prob=True,
    )


def gaussian_batch(ratio: list[float], advantage: list[float]) -> TensorDict:
    """Rows whose importance ratio pi/pi_old is ``ratio`` under the _Gaussian actor."""
    n = len(ratio)
    observation = torch.linspace(-1, 1, n).unsqueeze(-1)
    action = torch.linspace(-0.5, 0.5, n).unsqueeze(-1)
    log_prob_now = torch.distributions.Normal(0.5 * observation + 0.1, 0.5).log_prob(action).squeeze(-1)
    batch = make_rollout(n).exclude(OBSERVATION, ACTION, (NEXT, OBSERVATION))
    batch.update(
        {
            OBSERVATION: observation,
            ACTION: action,
            LOG_PROB: log_prob_now - torch.tensor(ratio).log(),
            ADVANTAGE: torch.tensor(advantage).unsqueeze(-1),
            (NEXT, OBSERVATION): observation,
        }
    )
    return batch


def _objective_gradient(loss: PPOLoss, batch: TensorDict) -> tuple[torch.Tensor, torch.Tensor]:
    loss.zero_grad()
    out = loss(batch)
    out["loss_objective"].backward()
    module = loss.actor_network.module[0].module.loc
    return out["loss_objective"].detach(), torch.cat([module.weight.grad.flatten(), module.bias.grad.flatten()])


def test_clipped_objective_has_no_gradient_beyond_the_clip():
    """Lane-change paper eq. (3): ratio > 1 + eps with A > 0 (and ratio < 1 - eps with A < 0)
    sits on the clipped branch of min(r A, clip(r) A): the objective is constant there."""
    eps = 0.2
    loss = PPOLoss(make_gaussian_actor(), make_critic(1), clip_epsilon=eps, normalize_advantage=False)
    advantage = [1.0, 2.0, -1.0, -3.0]
    value, grad = _objective_gradient(loss, gaussian_batch([1.5, 1.3, 0.5, 0.7], advantage))
    assert torch.equal(grad, torch.zeros_like(grad))
    clipped_ratio = torch.tensor([1 + eps, 1 + eps, 1 - eps, 1 - eps])
    torch.testing.assert_close(value, -(clipped_ratio * torch.tensor(advantage)).mean())
    # inside the clip range, and on the unclipped side of min(), the gradient is there
    for ratio, adv in (([1.05], [1.0]), ([0.5], [1.0]), ([1.5], [-1.0])):
        value, grad = _objective_gradient(loss, gaussian_batch(ratio, adv))
        assert grad.abs().sum() > 1e-3, f"ratio {ratio}, advantage {adv}"
        torch.testing.assert_close(value, -torch.tensor(ratio[0] * adv[0]))


def test_value_clipping_by_hand():
    """max((V - V_targ)^2, (V_old + clip(V - V_old, +-0.2) - V_targ)^2), times c1 = 0.5."""
    critic = ValueOperator(FixedLinear([[1.0]], [0.0]), in_keys=[OBSERVATION])  # V(s) = s
    loss = PPOLoss(make_gaussian_actor(), critic, normalize_advantage=False)
    batch = gaussian_batch([1.0, 1.0, 1.0], [0.0, 0.0, 0.0])
    value_now = batch[OBSERVATION].squeeze(-1)  # -1, 0, 1
    old = torch.tensor([-1.5, 0.1, 0.0])
    target = torch.tensor([0.0, -1.0, 2.0])
    batch[STATE_VALUE] = old.unsqueeze(-1)
    batch[VALUE_TARGET] = target.unsqueeze(-1)
    clipped = old + (value_now - old).clamp(-0.2, 0.2)
    expected = 0.5 * torch.maximum((value_now - target) ** 2, (clipped - target) ** 2).mean()
    out = loss(batch)
    torch.testing.assert_close(out["loss_critic"], expected)
    torch.testing.assert_close(out["value_clip_fraction"], torch.tensor(2 / 3))


def test_gae_is_eq4_with_the_configured_gamma_and_lambda():
    """A_t = sum_k (gamma lambda)^k delta_{t+k}, delta_t = r_t + gamma V(s_t+1) (1 - term) - V(s_t)."""
    gamma, lmbda = 0.9, 0.8
    critic = ValueOperator(FixedLinear([[1.0]], [0.0]), in_keys=[OBSERVATION])  # V(s) = s
    loss = PPOLoss(make_gaussian_actor(), critic, gamma=gamma, lmbda=lmbda)
    s = torch.tensor([1.0, 2.0, 3.0])
    s_next = torch.tensor([2.0, 3.0, 4.0])
    r = torch.tensor([0.5, -1.0, 2.0])
    terminated = torch.tensor([False, False, True])
    trajectory = TensorDict(
        {
            OBSERVATION: s.reshape(1, 3, 1),
            NEXT: {
                OBSERVATION: s_next.reshape(1, 3, 1),
                REWARD: r.reshape(1, 3, 1),
                DONE: terminated.reshape(1, 3, 1),
                TERMINATED: terminated.reshape(1, 3, 1),
            },
        },
        [1, 3],
        names=[None, "time"],
    )
    delta = r + gamma * s_next * (~terminated) - s
    expected = torch.stack(
        [
            delta[0] + gamma * lmbda * (delta[1] + gamma * lmbda * delta[2]),
            delta[1] + gamma * lmbda * delta[2],
            delta[2],
        ]
    )
    with torch.no_grad():
        loss.value_estimator(trajectory)
    torch.testing.assert_close(trajectory[ADVANTAGE].flatten(), expected)
    torch.testing.assert_close(trajectory[VALUE_TARGET].flatten(), expected + s)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"gamma": 1.2}, "gamma"),
        ({"lmbda": -0.1}, "lmbda"),
        ({"clip_epsilon": 0.0}, "clip_epsilon"),
        ({"clip_value": -1.0}, "clip_value"),
        ({"entropy_coeff": -0.01}, "entropy_coeff"),
    ],
)
def test_bad_arguments_are_named(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PPOLoss(make_tanh_actor(), make_critic(), **kwargs)


def test_zero_entropy_coefficient_drops_the_entropy_loss():
    loss = PPOLoss(make_tanh_actor(), make_critic(), entropy_coeff=0.0)
    assert "loss_entropy" not in loss.out_keys and set(loss.param_groups()) == {"loss_objective", "loss_critic"}


@pytest.mark.slow
def test_ppo_solves_a_one_step_bandit():
    """r = -(a - 0.6)^2 per (terminal) step: the deterministic policy ends within 0.05 of 0.6."""
    torch.manual_seed(0)
    actor, critic = make_tanh_actor(1, 1), make_critic(1)
    loss = PPOLoss(actor, critic, entropy_coeff=0.0)
    groups = loss.param_groups()
    optim = torch.optim.Adam([*groups["loss_objective"], *groups["loss_critic"]], lr=3e-3)
    n = 256
    for _ in range(150):
        observation = torch.zeros(n, 1)
        with torch.no_grad():
            step = actor(TensorDict({OBSERVATION: observation}, [n]))
        ones = torch.ones(n, 1, dtype=torch.bool)
        step[NEXT] = TensorDict(
            {OBSERVATION: observation, REWARD: -((step[ACTION] - 0.6) ** 2), DONE: ones, TERMINATED: ones}, [n]
        )
        with torch.no_grad():
            loss.value_estimator(step)
        for _ in range(4):
            out = loss(step)
            optim.zero_grad()
            (out["loss_objective"] + out["loss_critic"]).backward()
            optim.step()
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        greedy = actor(TensorDict({OBSERVATION: torch.zeros(1, 1)}, [1]))[ACTION]
    assert abs(greedy.item() - 0.6) < 0.05, greedy.item()
    assert math.isfinite(out["loss_critic"].item())


class _CountingCritic(nn.Module):
    """V(s) = w . s + b, counting the rows it evaluates."""

    def __init__(self):
        super().__init__()
        self.linear = nn.Linear(OBS_DIM, 1)
        self.rows = 0

    def forward(self, observation):
        self.rows += observation.shape[:-1].numel()
        return self.linear(observation)


def collected_trajectories(num_envs: int, steps: int, done_at, terminated_at) -> TensorDict:
    """``[B, T]`` trajectories as a collector writes them: the observation of t + 1 is the next
    observation of t unless t is done (then a fresh start); ``done_at`` lists (env, t) pairs, the
    ones in ``terminated_at`` terminal, the others truncated."""
    next_obs = torch.randn(num_envs, steps, OBS_DIM)
    obs = torch.randn(num_envs, steps, OBS_DIM)
    done = torch.zeros(num_envs, steps, 1, dtype=torch.bool)
    terminated = torch.zeros_like(done)
    for b, t in done_at:
        done[b, t] = True
        terminated[b, t] = (b, t) in terminated_at
    for t in range(1, steps):
        carry = ~done[:, t - 1]
        obs[:, t] = torch.where(carry, next_obs[:, t - 1], obs[:, t])
    return TensorDict(
        {
            OBSERVATION: obs,
            NEXT: {OBSERVATION: next_obs, REWARD: torch.randn(num_envs, steps, 1), DONE: done, TERMINATED: terminated},
        },
        [num_envs, steps],
        names=[None, "time"],
    )


def test_estimate_advantage_equals_gae_with_half_the_critic_rows():
    """Terminal and truncated ends mid-trajectory: the same advantage, target and old value as
    TorchRL's GAE (critic on every observation and next observation), the critic run on B T
    observations plus the next observations of the done and the last steps only."""
    torch.manual_seed(7)
    counting = _CountingCritic()
    loss = PPOLoss(make_tanh_actor(), ValueOperator(counting, in_keys=[OBSERVATION]), gamma=0.9, lmbda=0.8)
    done_at = [(0, 2), (1, 4), (2, 1), (2, 5)]
    batch = collected_trajectories(3, 8, done_at, terminated_at=[(0, 2), (2, 5)])
    reference = batch.clone()
    with torch.no_grad():
        loss.value_estimator(reference)
    counting.rows = 0
    loss.estimate_advantage(batch)
    assert counting.rows == 3 * 8 + len(done_at) + 3
    for key in (ADVANTAGE, VALUE_TARGET, STATE_VALUE):
        torch.testing.assert_close(batch[key], reference[key])


def test_gaussian_entropy_is_the_pre_squash_closed_form():
    """entropy_estimate="gaussian": S = sum_i log(sigma_i sqrt(2 pi e)), loss_entropy = -c2 mean S."""
    torch.manual_seed(8)
    actor = make_tanh_actor()
    loss = PPOLoss(actor, make_critic(), entropy_estimate="gaussian", entropy_coeff=0.05)
    batch = make_rollout()
    out = loss(batch)
    scale = actor(batch.select(OBSERVATION).clone())["scale"]
    entropy = torch.log(scale * math.sqrt(2 * math.pi * math.e)).sum(-1)
    torch.testing.assert_close(out["entropy"], entropy.mean().detach())
    torch.testing.assert_close(out["loss_entropy"], -0.05 * entropy.mean())


def test_unknown_entropy_estimate_is_named():
    with pytest.raises(ValueError, match="entropy_estimate"):
        PPOLoss(make_tanh_actor(), make_critic(), entropy_estimate="analytic")
