"""PPO-clip (Schulman et al., 2017) through TorchRL's ``ClipPPOLoss`` and ``GAE``, codriver's defaults.

Lane-change paper eqs. (1)-(4) and race paper eq. (11):

- eq. (3), the clipped surrogate ``L_CLIP = E[min(r A, clip(r, 1 - eps, 1 + eps) A)]``, with
  ``r = pi(a|s) / pi_old(a|s)`` from the stored ``"action_log_prob"``: ``loss_objective = -L_CLIP``;
- eq. (2), value loss ``c1 (V(s) - V_targ)^2`` (``loss_critic``) and entropy bonus ``c2 S``
  (``loss_entropy = -c2 S``); optimise ``loss_objective + loss_critic + loss_entropy``;
- eq. (4), the advantage by GAE(gamma, lambda), TorchRL's ``GAE`` estimator set in the constructor
  (run it on the ``[B, T]`` batch under ``no_grad`` before the minibatches, as TorchRL's scripts do;
  ``forward`` falls back on it when the batch has no ``"advantage"``). ``estimate_advantage`` gives the
  same result on a collected trajectory batch with about half the critic evaluations.

Entropy bonus: the TanhNormal actor's entropy has no closed form. ``entropy_estimate="sample"``
(TorchRL's default) estimates the entropy of the squashed action, ``-log pi(a|s)`` at
``samples_mc_entropy`` reparameterised samples; ``"gaussian"`` takes the closed-form entropy of the
Gaussian before the tanh, ``sum_i log(sigma_i sqrt(2 pi e))``, which is what Stable-Baselines3's
``ent_coef`` weights (its Gaussian actions are clipped, not squashed). The two differ by
``E[sum_i log(1 - tanh(u_i)^2)]`` (<= 0): the sampled entropy also penalises actions pushed into
the saturated ends of the box, the Gaussian one only rewards a wider pre-squash spread.

Defaults: the race paper's Table A.3 (clip range 0.2, value clip range 0.2, entropy
coefficient 0.01, value coefficient 0.5, discount 0.995) and, where A.3 is silent, the
Stable-Baselines3 defaults of Table A.5 (GAE lambda 0.95, advantage normalisation on) and SB3's
squared-error value loss. Learning rate, epochs, minibatch size and the gradient-norm clip (0.5)
belong to the training loop (``algo`` config).

Value clipping differs from SB3 in one respect: TorchRL takes the larger (pessimistic) of the
clipped and unclipped squared errors (OpenAI baselines), SB3 the clipped one alone. Both clip the
new value to ``old +- clip_value`` with the old value read from ``"state_value"`` (written by GAE).
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import ProbabilisticTensorDictSequential, TensorDictModule
from torch import distributions as d
from torch import nn
from torchrl.modules import TanhNormal
from torchrl.objectives import ClipPPOLoss, ValueEstimators
from torchrl.objectives.value.functional import vec_generalized_advantage_estimate

from codriver.losses.params import trainable_parameters

ENTROPY_ESTIMATES = ("sample", "gaussian")


class PPOLoss(ClipPPOLoss):
    """TorchRL's ``ClipPPOLoss`` with a GAE estimator and the race paper's defaults.

    Not TorchRL's (unclipped) ``PPOLoss``: this is the clipped objective, lane-change paper
    eqs. (2)-(3). Outputs ``loss_objective``, ``loss_critic``, ``loss_entropy`` and the detached
    ``clip_fraction``, ``entropy``, ``value_clip_fraction`` (with value clipping),
    ``explained_variance``, ``ESS``, ``kl_approx``, ``max_ratio``, ``mean_ratio``.

    Args:
        actor_network: a probabilistic actor writing ``"action"`` and ``"action_log_prob"``.
        critic_network: ``V(s)`` writing ``"state_value"``.
        clip_epsilon: eps of eq. (3) (race paper Table A.3 "policy clip range").
        entropy_coeff: c2 of eq. (2) (Table A.3); 0 turns the entropy term off.
        critic_coeff: c1 of eq. (2) (Table A.3 "value function coefficient").
        clip_value: value clip range (Table A.3); ``None`` for no value clipping.
        normalize_advantage: per-minibatch advantage standardisation (Table A.5).
        loss_critic_type: distance of the value loss, ``"l2"`` as in SB3.
        gamma: discount (Table A.3).
        lmbda: GAE lambda, eq. (4) (Table A.5).
        entropy_estimate: ``"sample"`` (Monte-Carlo entropy of the squashed action) or
            ``"gaussian"`` (closed-form entropy before the tanh); see the module docstring.
        **torchrl_kwargs: the rest of ``ClipPPOLoss``'s arguments (``samples_mc_entropy``,
            ``separate_losses``, ``reduction``, ``log_explained_variance``, ...).
    """

    def __init__(
        self,
        actor_network: ProbabilisticTensorDictSequential,
        critic_network: TensorDictModule,
        *,
        clip_epsilon: float = 0.2,
        entropy_coeff: float = 0.01,
        critic_coeff: float = 0.5,
        clip_value: float | None = 0.2,
        normalize_advantage: bool = True,
        loss_critic_type: str = "l2",
        gamma: float = 0.995,
        lmbda: float = 0.95,
        entropy_estimate: str = "sample",
        **torchrl_kwargs,
    ) -> None:
        for name, value in (("gamma", gamma), ("lmbda", lmbda)):
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must lie in [0, 1], got {value}")
        if not clip_epsilon > 0.0:
            raise ValueError(f"clip_epsilon must be > 0, got {clip_epsilon}")
        if entropy_coeff < 0.0 or critic_coeff < 0.0:
            raise ValueError(f"entropy_coeff and critic_coeff must be >= 0, got {entropy_coeff}, {critic_coeff}")
        if clip_value is not None and not clip_value > 0.0:
            raise ValueError(f"clip_value must be > 0 or None, got {clip_value}")
        if entropy_estimate not in ENTROPY_ESTIMATES:
            raise ValueError(f"entropy_estimate: unknown {entropy_estimate!r}; choose one of {ENTROPY_ESTIMATES}")
        if critic_network is None:
            raise ValueError("PPOLoss needs a critic_network (GAE and the value loss of eq. 2 use it)")
        super().__init__(
            actor_network,
            critic_network,
            clip_epsilon=clip_epsilon,
            entropy_bonus=entropy_coeff > 0.0,
            entropy_coeff=entropy_coeff,
            critic_coeff=critic_coeff,
            clip_value=clip_value,
            normalize_advantage=normalize_advantage,
            loss_critic_type=loss_critic_type,
            **torchrl_kwargs,
        )
        self.entropy_estimate = entropy_estimate
        self.make_value_estimator(ValueEstimators.GAE, gamma=gamma, lmbda=lmbda)

    def _get_entropy(self, dist: d.Distribution, adv_shape: torch.Size) -> torch.Tensor:
        if self.entropy_estimate == "gaussian" and isinstance(dist, TanhNormal):
            return dist.base_dist.entropy().unsqueeze(-1)  # Independent(Normal): summed over the action
        return super()._get_entropy(dist, adv_shape)

    @torch.no_grad()
    def estimate_advantage(self, batch: TensorDictBase) -> TensorDictBase:
        """GAE (eq. 4) of a collected ``[*B, T]`` batch into ``"advantage"``, ``"value_target"`` and
        ``"state_value"``, equal to ``value_estimator(batch)`` with half the critic evaluations.

        Valid for trajectories as a collector writes them: where step t is not done, the next
        observation of t is the observation of t + 1, so ``V(s_{t+1})`` is read from the values of
        the observations; the critic runs on the next observation only at done steps (a
        truncated step bootstraps from it) and at the last step of each trajectory.
        """
        estimator = self.value_estimator
        keys = estimator.tensor_keys
        critic = self.critic_network
        time_dim = _time_dim(batch)
        value = critic(batch.select(*critic.in_keys)).get(keys.value)
        done = batch.get(("next", keys.done))
        terminated = batch.get(("next", keys.terminated), done)
        bootstrap = done.clone()
        bootstrap.narrow(time_dim, batch.shape[time_dim] - 1, 1).fill_(True)
        bootstrap = bootstrap.reshape(batch.shape)
        next_value = value.roll(-1, time_dim)
        next_obs = batch.get("next").select(*critic.in_keys)[bootstrap]
        next_value[bootstrap] = critic(next_obs).get(keys.value)
        advantage, value_target = vec_generalized_advantage_estimate(
            estimator.gamma.to(value.device),
            estimator.lmbda.to(value.device),
            value,
            next_value,
            batch.get(("next", keys.reward)),
            done=done,
            terminated=terminated,
            time_dim=time_dim,
        )
        batch.set(keys.value, value)
        batch.set(keys.advantage, advantage)
        batch.set(keys.value_target, value_target)
        return batch

    @property
    def out_keys(self):
        """``ClipPPOLoss.out_keys`` plus ``explained_variance``, which its ``forward`` also writes."""
        if self._out_keys is None:
            keys = list(super().out_keys)
            if self.log_explained_variance and "explained_variance" not in keys:
                keys.insert(keys.index("loss_critic") + 1, "explained_variance")
            self._out_keys = keys
        return self._out_keys

    @out_keys.setter
    def out_keys(self, values):
        self._out_keys = values

    def param_groups(self) -> dict[str, list[nn.Parameter]]:
        """``loss_objective`` and ``loss_entropy`` train the actor, ``loss_critic`` the critic."""
        actor = trainable_parameters(self.actor_network_params)
        groups = {"loss_objective": actor, "loss_critic": trainable_parameters(self.critic_network_params)}
        if self.entropy_bonus:
            groups["loss_entropy"] = actor
        return groups


def _time_dim(batch: TensorDictBase) -> int:
    """The dim named ``"time"`` (a collector's batch), else the last, as TorchRL's estimators."""
    names = list(batch.names)
    return names.index("time") if "time" in names else batch.ndim - 1


__all__ = ["ENTROPY_ESTIMATES", "PPOLoss"]
