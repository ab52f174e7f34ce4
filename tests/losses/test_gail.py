"""codriver.losses.gail: contract, 2 log 2 and log 2 at logit 0, gradient penalty, normaliser, reward."""

import math

import pytest
import torch
from tensordict import TensorDict

from codriver.keys import ACTION, NEXT, OBSERVATION, REWARD, reward_term
from codriver.losses.gail import (
    ExpertNormalizer,
    GAILDiscriminator,
    GAILDiscriminatorLoss,
    GAILReward,
    gail_reward,
)

from ._contract import LossContract

OBS_DIM, ACT_DIM = 3, 2


def make_samples(batch_size, shift: float = 0.0) -> TensorDict:
    return TensorDict(
        {OBSERVATION: torch.randn(*batch_size, OBS_DIM) + shift, ACTION: torch.rand(*batch_size, ACT_DIM) * 2 - 1},
        batch_size,
    )


def make_gail_batch() -> TensorDict:
    """Expert [7] and policy [4, 5]: different sizes and shapes in one input."""
    return GAILDiscriminatorLoss.batch(make_samples([7], shift=1.0), make_samples([4, 5]))


def linear_discriminator(weight, bias=0.0, *, use_actions=True, normalize=False) -> GAILDiscriminator:
    """L(x) = w . x + b on the (normalised) input x."""
    discriminator = GAILDiscriminator(OBS_DIM, ACT_DIM, use_actions=use_actions, num_cells=(), normalize=normalize)
    (layer,) = discriminator.net
    with torch.no_grad():
        layer.weight.copy_(torch.as_tensor(weight, dtype=torch.float32).reshape(1, -1))
        layer.bias.fill_(bias)
    return discriminator


class TestGAILDiscriminatorLossContract(LossContract):
    renamable_keys = ("expert", "policy")

    def make_loss_and_batch(self):
        torch.manual_seed(1)
        discriminator = GAILDiscriminator(OBS_DIM, ACT_DIM, num_cells=(16, 16))
        return GAILDiscriminatorLoss(discriminator, gradient_penalty_weight=10.0), make_gail_batch()


class TestGAILObservationOnlyContract(LossContract):
    renamable_keys = ("expert",)

    def make_loss_and_batch(self):
        torch.manual_seed(1)
        discriminator = GAILDiscriminator(OBS_DIM, ACT_DIM, use_actions=False, num_cells=(16,))
        return GAILDiscriminatorLoss(discriminator), make_gail_batch()


def test_loss_is_two_log_two_and_reward_log_two_at_logit_zero():
    discriminator = linear_discriminator(torch.zeros(OBS_DIM + ACT_DIM))
    out = GAILDiscriminatorLoss(discriminator)(make_gail_batch())
    torch.testing.assert_close(out["loss_discriminator"], torch.tensor(2 * math.log(2)))
    assert out["expert_logit_mean"].item() == 0.0 and out["policy_logit_mean"].item() == 0.0
    assert gail_reward(torch.zeros(())).item() == pytest.approx(math.log(2))


def test_loss_equals_hand_bce_on_known_logits():
    """Observation-only linear D, L = obs[0]: expert mean of softplus(-L) + policy mean of softplus(L)."""
    discriminator = linear_discriminator([1.0, 0.0, 0.0], use_actions=False)
    expert_obs = torch.tensor([[2.0, 5.0, 5.0], [-1.0, 0.0, 0.0]])
    policy_obs = torch.tensor([[0.5, 1.0, 1.0], [-3.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    batch = GAILDiscriminatorLoss.batch(
        TensorDict({OBSERVATION: expert_obs}, [2]), TensorDict({OBSERVATION: policy_obs}, [3])
    )
    out = GAILDiscriminatorLoss(discriminator)(batch)

    def softplus(x):
        return math.log1p(math.exp(x))

    expected = (softplus(-2.0) + softplus(1.0)) / 2 + (softplus(0.5) + softplus(-3.0) + softplus(1.0)) / 3
    assert out["loss_discriminator"].item() == pytest.approx(expected, rel=1e-6)
    assert out["expert_accuracy"].item() == pytest.approx(1 / 2)  # logit 2 > 0, -1 < 0
    assert out["policy_accuracy"].item() == pytest.approx(1 / 3)  # only -3 < 0
    assert out["expert_logit_mean"].item() == pytest.approx(0.5)
    assert out["policy_logit_mean"].item() == pytest.approx(-0.5)


@pytest.mark.parametrize("normalize", [False, True])
def test_gradient_penalty_of_a_linear_discriminator(normalize):
    """grad_x L = w everywhere, so the penalty is weight * (||w|| - 1)^2 whatever the interpolates."""
    weight = torch.tensor([3.0, 0.0, 4.0, 0.0, 0.0])  # ||w|| = 5
    discriminator = linear_discriminator(weight, normalize=normalize)
    batch = make_gail_batch()
    if normalize:
        discriminator.fit_normalizer(batch["expert", OBSERVATION], batch["expert", ACTION])
    out = GAILDiscriminatorLoss(discriminator, gradient_penalty_weight=10.0, penalty_on="logit")(batch)
    torch.testing.assert_close(out["loss_gradient_penalty"], torch.tensor(10.0 * (math.sqrt(25 + 1e-7) - 1.0) ** 2))


def test_gradient_penalty_on_the_probability_as_ml_agents():
    """Expert and policy rows equal: every interpolate is that row, grad_x sigmoid(L) = s (1 - s) w."""
    weight = torch.tensor([3.0, 0.0, 4.0, 0.0, 0.0])  # ||w|| = 5
    discriminator = linear_discriminator(weight, bias=0.5)
    samples = make_samples([6])
    out = GAILDiscriminatorLoss(discriminator)(GAILDiscriminatorLoss.batch(samples, samples.clone()))
    probability = torch.sigmoid(torch.cat([samples[OBSERVATION], samples[ACTION]], -1) @ weight + 0.5)
    norm = torch.sqrt((probability * (1 - probability) * 5.0) ** 2 + 1e-7)
    torch.testing.assert_close(out["loss_gradient_penalty"], 10.0 * ((norm - 1) ** 2).mean())


def test_no_penalty_output_without_weight():
    loss = GAILDiscriminatorLoss(GAILDiscriminator(OBS_DIM, ACT_DIM), gradient_penalty_weight=0.0)
    assert "loss_gradient_penalty" not in loss.out_keys
    assert set(loss.param_groups()) == {"loss_discriminator"}


def test_normalizer_fitted_on_expert_data_gives_zero_mean_unit_std():
    torch.manual_seed(0)
    expert = make_samples([500], shift=3.0)
    expert[OBSERVATION] = expert[OBSERVATION] * torch.tensor([0.1, 2.0, 7.0])
    discriminator = GAILDiscriminator(OBS_DIM, ACT_DIM)
    discriminator.fit_normalizer(expert[OBSERVATION], expert[ACTION])
    inputs = discriminator.inputs(expert[OBSERVATION], expert[ACTION])
    torch.testing.assert_close(inputs.mean(0), torch.zeros(OBS_DIM + ACT_DIM), atol=1e-5, rtol=0)
    torch.testing.assert_close(inputs.std(0, unbiased=False), torch.ones(OBS_DIM + ACT_DIM), atol=1e-4, rtol=0)


def test_normalizer_running_update_equals_fitting_everything_at_once():
    torch.manual_seed(0)
    data = torch.randn(300, 4) * torch.tensor([1.0, 3.0, 0.5, 10.0]) + torch.tensor([0.0, -2.0, 5.0, 1.0])
    streamed = ExpertNormalizer(4)
    for chunk in data.split([10, 90, 200]):
        streamed.update(chunk)
    torch.testing.assert_close(streamed.mean, data.mean(0))
    torch.testing.assert_close(streamed.var, data.var(0, unbiased=False))
    assert streamed.count.item() == 300


def test_normalizer_is_the_identity_before_fitting_and_names_bad_shapes():
    normalizer = ExpertNormalizer(2)
    x = torch.tensor([[0.5, -2.0]])
    torch.testing.assert_close(normalizer(x), x)
    with pytest.raises(ValueError, match="2 features"):
        normalizer(torch.zeros(4, 3))


def test_observation_only_discriminator_ignores_actions():
    torch.manual_seed(0)
    loss = GAILDiscriminatorLoss(GAILDiscriminator(OBS_DIM, ACT_DIM, use_actions=False, num_cells=(8,)))
    assert all(key[-1] != ACTION for key in loss.in_keys)
    batch = make_gail_batch()
    changed = batch.clone()
    changed["policy", ACTION] = -changed["policy", ACTION]
    torch.testing.assert_close(loss(changed)["loss_discriminator"], loss(batch)["loss_discriminator"])


def make_rollout() -> TensorDict:
    return TensorDict(
        {
            OBSERVATION: torch.randn(4, 6, OBS_DIM),
            ACTION: torch.rand(4, 6, ACT_DIM) * 2 - 1,
            NEXT: {REWARD: torch.randn(4, 6, 1)},
        },
        [4, 6],
    )


def test_reward_module_combines_extrinsic_and_gail_terms():
    """At logit 0: gail term log 2, reward = 1.0 * r_ext + 0.01 * log 2 (take-over thesis §4.6.3-4.6.4)."""
    rollout = make_rollout()
    extrinsic = rollout[NEXT, REWARD].clone()
    GAILReward(linear_discriminator(torch.zeros(OBS_DIM + ACT_DIM)), strength=0.01, extrinsic_strength=1.0)(rollout)
    torch.testing.assert_close(rollout[reward_term("gail")], torch.full((4, 6, 1), math.log(2)))
    torch.testing.assert_close(rollout[reward_term("extrinsic")], extrinsic)
    torch.testing.assert_close(rollout[NEXT, REWARD], extrinsic + 0.01 * math.log(2))


def test_reward_is_softplus_of_the_logit_and_recomputed_not_compounded():
    weight = torch.tensor([0.5, -1.0, 0.0, 2.0, 0.0])
    discriminator = linear_discriminator(weight, bias=0.2)
    rollout = make_rollout()
    extrinsic = rollout[NEXT, REWARD].clone()
    module = GAILReward(discriminator, strength=0.5, extrinsic_strength=2.0)
    module(rollout)
    logit = torch.cat([rollout[OBSERVATION], rollout[ACTION]], -1) @ weight.unsqueeze(-1) + 0.2
    expected = 2.0 * extrinsic + 0.5 * torch.log1p(torch.exp(logit))
    torch.testing.assert_close(rollout[NEXT, REWARD], expected)
    module(rollout)  # e.g. after another discriminator update: the sum is rebuilt from the terms
    torch.testing.assert_close(rollout[NEXT, REWARD], expected)


def test_reward_module_names_a_shape_mismatch():
    rollout = make_rollout()
    rollout[NEXT, REWARD] = torch.zeros(4, 6)
    with pytest.raises(ValueError, match="shape"):
        GAILReward(GAILDiscriminator(OBS_DIM, ACT_DIM))(rollout)


def test_negative_penalty_weight_is_named():
    with pytest.raises(ValueError, match="gradient_penalty_weight"):
        GAILDiscriminatorLoss(GAILDiscriminator(OBS_DIM, ACT_DIM), gradient_penalty_weight=-1.0)
    with pytest.raises(ValueError, match="penalty_on='critic'"):
        GAILDiscriminatorLoss(GAILDiscriminator(OBS_DIM, ACT_DIM), penalty_on="critic")


@pytest.mark.slow
def test_discriminator_separates_two_shifted_gaussians():
    """Expert N(+1.5, I), policy N(-1.5, I) in 2-D: the Bayes accuracy is Phi(1.5 sqrt 2) = 0.98."""
    torch.manual_seed(0)

    def samples(n, shift):
        return TensorDict({OBSERVATION: torch.randn(n, 2) + shift, ACTION: torch.zeros(n, 1)}, [n])

    discriminator = GAILDiscriminator(2, 1, use_actions=False, num_cells=(32, 32))
    loss = GAILDiscriminatorLoss(discriminator, gradient_penalty_weight=1.0)
    discriminator.fit_normalizer(samples(2000, 1.5)[OBSERVATION], None)
    optimiser = torch.optim.Adam(loss.param_groups()["loss_discriminator"], lr=3e-3)
    for _ in range(200):
        out = loss(GAILDiscriminatorLoss.batch(samples(128, 1.5), samples(96, -1.5)))
        optimiser.zero_grad()
        (out["loss_discriminator"] + out["loss_gradient_penalty"]).backward()
        optimiser.step()
    held_out = loss(GAILDiscriminatorLoss.batch(samples(2000, 1.5), samples(2000, -1.5)))
    assert held_out["expert_accuracy"].item() > 0.9
    assert held_out["policy_accuracy"].item() > 0.9
