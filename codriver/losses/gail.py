r"""GAIL: a discriminator on logits, its loss, and the reward PPO trains on.

Exports: ``ExpertNormalizer``, ``GAILDiscriminator``, ``GAILDiscriminatorLoss``, ``GAILReward``,
``gail_reward``.

Sign convention (as in the ``imitation`` library's GAIL): the discriminator
returns a **logit** :math:`L(s, a)` with :math:`D(s, a) = \sigma(L)` the probability that
:math:`(s, a)` comes from the **expert**. High logit = expert; expert samples are labelled 1,
policy samples 0. The policy is rewarded for looking like the expert:
:math:`r = -\log(1 - D) = -\log \sigma(-L) = \operatorname{softplus}(L)`, non-decreasing in L.

Why not TorchRL's ``GAILLoss`` (torchrl 0.14): it applies ``BCELoss`` (a loss on
probabilities) to an entry named ``d_logits``, so a discriminator that really returns logits is
trained silently wrong, and one that returns probabilities loses precision where
:math:`\log(1 - D)` saturates; it needs equal expert and policy batch sizes, has no input
normalisation, and sums its gradient penalty into an output named ``loss``. Wrapping it would
keep every one of these, so ``GAILDiscriminatorLoss`` is a ``LossModule`` of its own.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import torch
import torch.nn.functional as F
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase, dispatch
from tensordict.utils import NestedKey
from torch import nn
from torchrl.modules import MLP
from torchrl.objectives import LossModule

from codriver.keys import ACTION, NEXT, OBSERVATION, REWARD, reward_term

__all__ = [
    "ExpertNormalizer",
    "GAILDiscriminator",
    "GAILDiscriminatorLoss",
    "GAILReward",
    "gail_reward",
]

PENALTY_TARGETS = ("probability", "logit")
SAFE_NORM_EPS = 1e-7
"""ML-Agents' ``DiscriminatorNetwork.EPSILON``: under the square root of the gradient penalty's norm."""


def gail_reward(logit: torch.Tensor) -> torch.Tensor:
    r"""GAIL reward :math:`-\log(1 - D) = \operatorname{softplus}(L)` of a discriminator logit L.

    imitation's ``RewardNetFromDiscriminatorLogit`` (``-logsigmoid(-logits)``); ML-Agents'
    ``GAILRewardProvider`` (``-log(1 - D)``). It is ``log 2`` at L = 0 (D = 1/2).
    """
    return F.softplus(logit)


class ExpertNormalizer(nn.Module):
    r"""Running mean and standard deviation of discriminator inputs, fitted on expert data only.

    ``forward(x) = clamp((x - mean) / sqrt(var + eps), -clip, clip)`` per feature. ``update``
    merges a batch into the running moments (Chan et al.'s parallel mean/variance), so streaming
    expert batches gives the same statistics as fitting the whole set at once; ``fit`` restarts
    from that set. Before any update it is the identity (mean 0, var 1). ML-Agents updates its
    GAIL normaliser from expert batches only and clips at ±5 (take-over thesis §4.6.3
    ``network_settings: normalize: true``).

    Buffers: ``mean`` [F], ``var`` [F] (population variance), ``count`` [] (samples seen).
    """

    def __init__(self, num_features: int, *, eps: float = 1e-8, clip: float = 5.0) -> None:
        super().__init__()
        if num_features <= 0:
            raise ValueError(f"ExpertNormalizer: num_features must be positive, got {num_features}")
        self.eps = eps
        self.clip = clip
        self.register_buffer("mean", torch.zeros(num_features))
        self.register_buffer("var", torch.ones(num_features))
        self.register_buffer("count", torch.zeros((), dtype=torch.int64))

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        """Merge the expert samples ``x`` [..., F] into the running moments."""
        samples = self._check_features(x).reshape(-1, x.shape[-1])
        batch_count = samples.shape[0]
        if batch_count == 0:
            return
        batch_mean = samples.mean(0)
        batch_var = samples.var(0, unbiased=False)
        if self.count == 0:
            self.mean.copy_(batch_mean)
            self.var.copy_(batch_var)
        else:
            total = self.count + batch_count
            delta = batch_mean - self.mean
            merged_m2 = (
                self.var * self.count + batch_var * batch_count + delta.pow(2) * self.count * batch_count / total
            )
            self.mean.add_(delta * batch_count / total)
            self.var.copy_(merged_m2 / total)
        self.count += batch_count

    @torch.no_grad()
    def fit(self, x: torch.Tensor) -> None:
        """Reset, then fit the moments to the expert set ``x`` [..., F]."""
        self.count.zero_()
        self.update(x)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Normalised ``x`` [..., F]."""
        self._check_features(x)
        return ((x - self.mean) / torch.sqrt(self.var + self.eps)).clamp(-self.clip, self.clip)

    def _check_features(self, x: torch.Tensor) -> torch.Tensor:
        if x.ndim == 0 or x.shape[-1] != self.mean.shape[0]:
            raise ValueError(
                f"ExpertNormalizer: expected {self.mean.shape[0]} features in the last dimension, "
                f"got shape {tuple(x.shape)}"
            )
        return x


class GAILDiscriminator(nn.Module):
    r"""Discriminator logit :math:`L(s, a) = f(\operatorname{norm}([s, a]))` (or of s alone).

    ``use_actions`` feeds observation-action pairs (take-over thesis §4.6.3 ``use_actions: true``);
    without it the discriminator sees observations only (GAIL on states). The normaliser is part
    of the discriminator: it is fitted on expert data (``fit_normalizer``), it is saved with the
    discriminator's state, and the reward module sees exactly the inputs the loss trained on.
    ML-Agents, unlike this module, also appends the done flag to the actions.

    Args:
        observation_dim: F_obs, features of ``observation``.
        action_dim: A, features of ``action`` (ignored when ``use_actions`` is False).

    Keyword Args:
        use_actions: discriminate (s, a) pairs instead of s.
        num_cells: hidden widths (thesis: ``hidden_units: 128, num_layers: 2``).
        activation_class: hidden activation (ML-Agents: Swish = SiLU).
        normalize: normalise inputs with an ``ExpertNormalizer``; the identity when False.
    """

    def __init__(
        self,
        observation_dim: int,
        action_dim: int,
        *,
        use_actions: bool = True,
        num_cells: Sequence[int] = (128, 128),
        activation_class: type[nn.Module] = nn.SiLU,
        normalize: bool = True,
    ) -> None:
        super().__init__()
        self.use_actions = use_actions
        self.in_features = observation_dim + (action_dim if use_actions else 0)
        self.normalizer = ExpertNormalizer(self.in_features) if normalize else nn.Identity()
        self.net = MLP(
            in_features=self.in_features, out_features=1, num_cells=list(num_cells), activation_class=activation_class
        )

    def raw_inputs(self, observation: torch.Tensor, action: torch.Tensor | None) -> torch.Tensor:
        """[..., F] un-normalised input: ``cat(observation, action)`` or ``observation``."""
        if not self.use_actions:
            return observation
        if action is None:
            raise ValueError("GAILDiscriminator(use_actions=True) needs an action")
        return torch.cat([observation, action], dim=-1)

    def inputs(self, observation: torch.Tensor, action: torch.Tensor | None) -> torch.Tensor:
        """[..., F] normalised input, the space the gradient penalty is taken in."""
        return self.normalizer(self.raw_inputs(observation, action))

    def fit_normalizer(self, observation: torch.Tensor, action: torch.Tensor | None) -> None:
        """Fit the input normaliser on the expert set (a no-op without normalisation)."""
        if isinstance(self.normalizer, ExpertNormalizer):
            self.normalizer.fit(self.raw_inputs(observation, action))

    def forward(self, observation: torch.Tensor, action: torch.Tensor | None = None) -> torch.Tensor:
        """[..., 1] logit; high = expert."""
        return self.net(self.inputs(observation, action))


class GAILDiscriminatorLoss(LossModule):
    r"""Discriminator loss of GAIL (Ho & Ermon 2016), binary cross-entropy on logits.

    .. math::

        \mathcal{L}_D = \mathbb{E}_{E}\left[-\log \sigma(L(s, a))\right]
                      + \mathbb{E}_{\pi}\left[-\log(1 - \sigma(L(s, a)))\right],
        \qquad
        \mathcal{L}_{GP} = \lambda\, \mathbb{E}_{\hat x}\left[\left(\sqrt{\lVert \nabla_{\hat x} D(\hat x) \rVert_2^2
            + 10^{-7}} - 1\right)^2\right]

    with the expert labelled 1 and the policy 0 (module docstring for the sign convention). The
    two means are summed, as the take-over thesis' discriminator does (§4.6.3: ``totalLoss =
    expertLoss + generatedLoss``) and TorchRL's ``GAILLoss``; at L = 0 the loss is
    :math:`2 \log 2`. The gradient penalty (WGAN-GP form, Gulrajani et al. 2017 eq. (3)) is taken as
    ML-Agents' ``DiscriminatorNetwork.compute_gradient_magnitude`` takes it: on the probability
    :math:`D = \sigma(L)` (``penalty_on="probability"``; ``"logit"`` for WGAN-GP's critic form), with the
    safe norm :math:`\sqrt{\lVert g \rVert^2 + 10^{-7}}`, at :math:`\hat x = \epsilon x_E + (1 - \epsilon)
    x_\pi` with :math:`\epsilon \sim U(0, 1)` drawn per element (ML-Agents draws ``rand(input.shape)``),
    weight :math:`\lambda = 10` (its ``gradient_penalty_weight``). Deviations: the gradient is taken in
    the normalised input space of the discriminator (unit-free) and with respect to the whole input
    (observation and action), where ML-Agents keeps only the gradient of its first observation tensor
    (``autograd.grad(...)[0]``). Expert and policy rows are paired in order, over the first
    :math:`\min(B_E, B_\pi)` of each.

    Input: one TensorDict (batch size ``[]``) holding two sub-TensorDicts whose batch sizes may
    differ, ``"expert"`` ([B_E] or [B_E, T]) and ``"policy"`` ([B_pi] or [B_pi, T]), each with
    ``"observation"`` and, with ``use_actions``, ``"action"``; :meth:`batch` builds it.

    Args:
        discriminator: a ``GAILDiscriminator`` (its ``use_actions`` decides the action keys read).

    Keyword Args:
        gradient_penalty_weight: :math:`\lambda`; 0 turns the penalty and its output off.
        penalty_on: ``"probability"`` (ML-Agents) or ``"logit"`` (WGAN-GP on the critic's output).

    Keys (``set_keys``): ``expert`` (default ``"expert"``), ``policy`` (``"policy"``),
    ``observation`` (``"observation"``) and ``action`` (``"action"``), the latter two inside each.

    Outputs: ``loss_discriminator``, ``loss_gradient_penalty`` (when the weight is > 0), and
    detached diagnostics ``expert_accuracy`` (share of expert logits > 0), ``policy_accuracy``
    (share of policy logits < 0), ``expert_logit_mean``, ``policy_logit_mean``.
    Parameter groups: every ``loss_*`` trains the discriminator.
    """

    @dataclass
    class _AcceptedKeys:
        """Keys read by ``GAILDiscriminatorLoss``.

        Attributes:
            expert: sub-TensorDict of expert samples.
            policy: sub-TensorDict of policy samples.
            observation: [..., F_obs] observation, inside each sub-TensorDict.
            action: [..., A] action, inside each sub-TensorDict (with ``use_actions``).
        """

        expert: NestedKey = "expert"
        policy: NestedKey = "policy"
        observation: NestedKey = OBSERVATION
        action: NestedKey = ACTION

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys

    def __init__(
        self,
        discriminator: GAILDiscriminator,
        *,
        gradient_penalty_weight: float = 10.0,
        penalty_on: Literal["probability", "logit"] = "probability",
    ) -> None:
        if gradient_penalty_weight < 0:
            raise ValueError(
                f"GAILDiscriminatorLoss: gradient_penalty_weight must be >= 0, got {gradient_penalty_weight}"
            )
        if penalty_on not in PENALTY_TARGETS:
            raise ValueError(f"GAILDiscriminatorLoss: penalty_on={penalty_on!r}, expected one of {PENALTY_TARGETS}")
        super().__init__()
        self.discriminator = discriminator
        self.gradient_penalty_weight = float(gradient_penalty_weight)
        self.penalty_on = penalty_on

    @staticmethod
    def batch(expert: TensorDictBase, policy: TensorDictBase) -> TensorDict:
        """The loss input: ``{"expert": expert, "policy": policy}`` with batch size ``[]``."""
        return TensorDict({"expert": expert, "policy": policy}, batch_size=[])

    @property
    def out_keys(self) -> list[str]:
        keys = ["loss_discriminator"]
        if self.gradient_penalty_weight > 0:
            keys.append("loss_gradient_penalty")
        return [*keys, "expert_accuracy", "policy_accuracy", "expert_logit_mean", "policy_logit_mean"]

    @property
    def in_keys(self) -> list[NestedKey]:
        leaves = [self.tensor_keys.observation]
        if self.discriminator.use_actions:
            leaves.append(self.tensor_keys.action)
        return [_join(group, leaf) for group in (self.tensor_keys.expert, self.tensor_keys.policy) for leaf in leaves]

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    def param_groups(self) -> dict[str, list[nn.Parameter]]:
        """Parameters each ``loss_*`` output trains: all of them train the discriminator."""
        params = list(self.discriminator.parameters())
        return {key: params for key in self.out_keys if key.startswith("loss_")}

    def _inputs(self, samples: TensorDictBase) -> torch.Tensor:
        observation = samples.get(self.tensor_keys.observation)
        action = samples.get(self.tensor_keys.action) if self.discriminator.use_actions else None
        inputs = self.discriminator.inputs(observation, action)
        return inputs.reshape(-1, inputs.shape[-1])

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Losses and diagnostics on ``{"expert": ..., "policy": ...}``."""
        expert_inputs = self._inputs(tensordict.get(self.tensor_keys.expert))
        policy_inputs = self._inputs(tensordict.get(self.tensor_keys.policy))
        expert_logit = self.discriminator.net(expert_inputs)  # [B_E, 1]
        policy_logit = self.discriminator.net(policy_inputs)  # [B_pi, 1]
        loss_discriminator = F.binary_cross_entropy_with_logits(
            expert_logit, torch.ones_like(expert_logit)
        ) + F.binary_cross_entropy_with_logits(policy_logit, torch.zeros_like(policy_logit))
        out = {"loss_discriminator": loss_discriminator}
        if self.gradient_penalty_weight > 0:
            out["loss_gradient_penalty"] = self.gradient_penalty_weight * self._gradient_penalty(
                expert_inputs.detach(), policy_inputs.detach()
            )
        expert_logit, policy_logit = expert_logit.detach(), policy_logit.detach()
        out.update(
            expert_accuracy=(expert_logit > 0).float().mean(),
            policy_accuracy=(policy_logit < 0).float().mean(),
            expert_logit_mean=expert_logit.mean(),
            policy_logit_mean=policy_logit.mean(),
        )
        return TensorDict(out)

    def _gradient_penalty(self, expert_inputs: torch.Tensor, policy_inputs: torch.Tensor) -> torch.Tensor:
        pairs = min(expert_inputs.shape[0], policy_inputs.shape[0])
        expert_inputs, policy_inputs = expert_inputs[:pairs], policy_inputs[:pairs]
        mix = torch.rand(expert_inputs.shape, dtype=expert_inputs.dtype, device=expert_inputs.device)
        interpolates = (mix * expert_inputs + (1 - mix) * policy_inputs).requires_grad_(True)
        output = self.discriminator.net(interpolates)
        if self.penalty_on == "probability":
            output = torch.sigmoid(output)
        (gradient,) = torch.autograd.grad(output.sum(), interpolates, create_graph=True)
        safe_norm = (gradient.pow(2).sum(-1) + SAFE_NORM_EPS).sqrt()
        return (safe_norm - 1).pow(2).mean()


class GAILReward(TensorDictModuleBase):
    r"""Writes the GAIL reward and the reward PPO trains on into a rollout (in place).

    .. math::

        r_{GAIL} = \operatorname{softplus}(L(s, a)), \qquad
        r = \text{extrinsic\_strength} \cdot r_{ext} + \text{strength} \cdot r_{GAIL}

    Take-over thesis §4.6.3-4.6.4: GAIL ``strength: 0.01``, extrinsic ``strength: 1.0``. The terms are
    kept unweighted (docs/design.md, "Contracts"): ``("next", "reward_terms", "gail")`` and
    ``("next", "reward_terms", "extrinsic")``; ``("next", "reward")`` becomes the weighted sum.
    The extrinsic reward is read from ``("next", "reward_terms", "extrinsic")`` when present, else
    from ``("next", "reward")``, so applying the module again after a discriminator update
    recomputes the sum instead of compounding it.

    Deviation: ML-Agents gives every reward signal its own value head and GAE and averages the
    advantages; here one critic learns the summed reward.

    Args:
        discriminator: the ``GAILDiscriminator`` the loss trains (its logit is read without grad).

    Keyword Args:
        strength: weight of the GAIL term.
        extrinsic_strength: weight of the environment's reward.
        observation_key, action_key: where (s, a) are read in the rollout.
    """

    def __init__(
        self,
        discriminator: GAILDiscriminator,
        *,
        strength: float = 0.01,
        extrinsic_strength: float = 1.0,
        observation_key: NestedKey = OBSERVATION,
        action_key: NestedKey = ACTION,
    ) -> None:
        super().__init__()
        self.discriminator = discriminator
        self.strength = float(strength)
        self.extrinsic_strength = float(extrinsic_strength)
        self.observation_key = observation_key
        self.action_key = action_key
        self.reward_key = (NEXT, REWARD)
        self.gail_term_key = reward_term("gail")
        self.extrinsic_term_key = reward_term("extrinsic")
        self.in_keys = [observation_key, *([action_key] if discriminator.use_actions else []), self.reward_key]
        self.out_keys = [self.reward_key, self.gail_term_key, self.extrinsic_term_key]

    @torch.no_grad()
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Set the GAIL term, the extrinsic term and the combined reward; returns ``tensordict``."""
        action = tensordict.get(self.action_key) if self.discriminator.use_actions else None
        gail = gail_reward(self.discriminator(tensordict.get(self.observation_key), action))
        extrinsic = tensordict.get(self.extrinsic_term_key, default=None)
        if extrinsic is None:
            extrinsic = tensordict.get(self.reward_key)
        if gail.shape != extrinsic.shape:
            raise ValueError(
                f"GAILReward: discriminator logit has shape {tuple(gail.shape)} but the reward "
                f"{self.reward_key!r} has shape {tuple(extrinsic.shape)}"
            )
        tensordict.set(self.gail_term_key, gail)
        tensordict.set(self.extrinsic_term_key, extrinsic)
        tensordict.set(self.reward_key, self.extrinsic_strength * extrinsic + self.strength * gail)
        return tensordict


def _as_tuple(key: NestedKey) -> tuple[str, ...]:
    return key if isinstance(key, tuple) else (key,)


def _join(group: NestedKey, leaf: NestedKey) -> tuple[str, ...]:
    """The nested key of ``leaf`` inside the sub-TensorDict ``group``."""
    return (*_as_tuple(group), *_as_tuple(leaf))
