"""TD3 (Fujimoto et al., 2018) through TorchRL's ``TD3Loss``, with codriver's defaults attached.

Hug-DRL builds on TD3: eq. (3) the target-policy smoothing noise, eq. (4) the clipped
double-Q target ``z = r + gamma * (1 - terminated) * min_k Q'_k(s', clip(pi'(s') + clip(eps, -c, c)))``,
eq. (5) the critic loss ``(z - Q_k(s, a))^2`` and eq. (6) the actor loss ``-Q_1(s, pi(s))``. All of
them are TorchRL's; this module only fixes what TorchRL leaves to the caller:

- two critics, set explicitly (``num_qvalue_nets=2``) and a squared-error critic loss (eq. 5);
- the discount through ``make_value_estimator`` (TD(0); ``gamma=`` in TorchRL's constructor raises);
- target networks updated by ``SoftUpdate`` (Polyak ``tau``), attached in the constructor as
  ``loss.target_updater``: call ``loss.target_updater.step()`` after each actor update;
- the delayed actor update as a number (``policy_update_delay``) and a predicate
  (:meth:`TD3Loss.actor_update_due`) for the training loop, which owns the schedule;
- :meth:`TD3Loss.param_groups` for one optimiser per network;
- the actor loss (eq. 6) through the first critic only (TorchRL's runs every critic and keeps the
  first), and the two critics run one after the other (``deactivate_vmap=True``: on the CPU one
  matrix product per critic is faster than TorchRL's batched ``vmap`` product).

Bootstrapping: TorchRL's TD(0) target masks the next value with ``("next", "terminated")`` only, so
a time-limit ``truncated`` transition still bootstraps (tests/losses/test_td3.py checks it).
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import TensorSpec
from torchrl.objectives import SoftUpdate, ValueEstimators
from torchrl.objectives import TD3Loss as TorchRLTD3Loss

from codriver.losses.params import trainable_parameters


class TD3Loss(TorchRLTD3Loss):
    """TorchRL's ``TD3Loss`` with two critics, a TD(0) discount, a Polyak target updater attached.

    Hug-DRL eqs. (3)-(6). Outputs (TorchRL's): ``loss_actor`` (eq. 6), ``loss_qvalue`` (eq. 5,
    summed over the two critics) and the detached ``pred_value``, ``state_action_value_actor``,
    ``next_state_value``, ``target_value``. Like TorchRL's, ``forward`` writes the per-sample TD
    error to ``loss.tensor_keys.priority`` (``"td_error"``) in its input for prioritised replay.

    Args:
        actor_network: deterministic actor writing ``"action"`` (e.g. MLP + ``TanhModule``).
        qvalue_network: ``Q(s, a)`` writing ``"state_action_value"``; copied into two critics
            (re-initialised), or a list of two modules.
        action_spec: the UNBATCHED bounded action spec (exclusive with ``bounds``).
        bounds: ``(low, high)`` of the action box (exclusive with ``action_spec``).
        num_qvalue_nets: number of critics; TD3 is defined with 2.
        policy_noise: std of the target-policy smoothing noise (eq. 3, sigma).
        noise_clip: clip of that noise (eq. 3, c).
        loss_function: critic distance, ``"l2"`` for eq. (5).
        gamma: discount of the TD(0) target (eq. 4).
        tau: Polyak coefficient of the attached ``SoftUpdate`` (``target <- (1-tau) target + tau
            online``); ``None`` attaches nothing (then attach your own updater, e.g. ``HardUpdate``).
        policy_update_delay: critic updates per actor (and target) update.
        deactivate_vmap: run the critics in a loop rather than under ``torch.vmap`` (the same values).
        **torchrl_kwargs: the rest of TorchRL's ``TD3Loss`` arguments (``delay_actor``,
            ``delay_qvalue``, ``separate_losses``, ``reduction``, ``deactivate_vmap``,
            ``use_prioritized_weights``, ...).

    Training loop::

        for n, batch in enumerate(batches, start=1):
            critic_optim.zero_grad(); loss.value_loss(batch)[0].backward(); critic_optim.step()
            if loss.actor_update_due(n):
                actor_optim.zero_grad(); loss.actor_loss(batch)[0].backward(); actor_optim.step()
                loss.target_updater.step()
    """

    target_updater: SoftUpdate | None

    def __init__(
        self,
        actor_network: TensorDictModule,
        qvalue_network: TensorDictModule | list[TensorDictModule],
        *,
        action_spec: TensorSpec | None = None,
        bounds: tuple[float, float] | None = None,
        num_qvalue_nets: int = 2,
        policy_noise: float = 0.2,
        noise_clip: float = 0.5,
        loss_function: str = "l2",
        gamma: float = 0.99,
        tau: float | None = 0.005,
        policy_update_delay: int = 2,
        deactivate_vmap: bool = True,
        **torchrl_kwargs,
    ) -> None:
        if "gamma" in torchrl_kwargs:
            raise TypeError("gamma is a named argument of codriver's TD3Loss")
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma must lie in [0, 1], got {gamma}")
        if tau is not None and not 0.0 < tau <= 1.0:
            raise ValueError(f"tau must lie in (0, 1], got {tau}")
        if int(policy_update_delay) != policy_update_delay or policy_update_delay < 1:
            raise ValueError(f"policy_update_delay must be a positive integer, got {policy_update_delay!r}")
        if policy_noise < 0 or noise_clip < 0:
            raise ValueError(f"policy_noise and noise_clip must be >= 0, got {policy_noise}, {noise_clip}")
        super().__init__(
            actor_network,
            qvalue_network,
            action_spec=action_spec,
            bounds=bounds,
            num_qvalue_nets=num_qvalue_nets,
            policy_noise=policy_noise,
            noise_clip=noise_clip,
            loss_function=loss_function,
            deactivate_vmap=deactivate_vmap,
            **torchrl_kwargs,
        )
        self.policy_update_delay = int(policy_update_delay)
        self.make_value_estimator(ValueEstimators.TD0, gamma=gamma)
        self.target_updater = None if tau is None else SoftUpdate(self, tau=tau)

    def actor_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        """Hug-DRL eq. (6): ``-Q_1(s, pi(s))`` under the detached first critic, the gradient reaching
        the actor only; metadata ``state_action_value_actor`` holds Q_1(s, pi(s))."""
        weights = self._maybe_get_priority_weight(tensordict)
        with self.actor_network_params.to_module(self.actor_network, preserve_module_state=False):
            policy_td = self.actor_network(tensordict.select(*self.actor_network.in_keys, strict=False))
        q_td = policy_td.select(*self.qvalue_network.in_keys, strict=False)
        with self._cached_detach_qvalue_network_params[0].to_module(self.qvalue_network, preserve_module_state=False):
            q1 = self.qvalue_network(q_td).get(self.tensor_keys.state_action_value).squeeze(-1)
        loss_actor = self._reduce_loss(-q1, tensordict=tensordict, weights=weights)
        self._clear_weakrefs(
            tensordict,
            "actor_network_params",
            "qvalue_network_params",
            "target_actor_network_params",
            "target_qvalue_network_params",
        )
        return loss_actor, {"state_action_value_actor": q1.detach()}

    def actor_update_due(self, num_value_updates: int) -> bool:
        """Whether the actor (and the targets) update after the ``num_value_updates``-th critic update.

        TD3's delayed policy update: one actor update every ``policy_update_delay`` critic updates,
        counted from 1.
        """
        if num_value_updates < 1:
            raise ValueError(f"num_value_updates counts from 1, got {num_value_updates}")
        return num_value_updates % self.policy_update_delay == 0

    def param_groups(self) -> dict[str, list[nn.Parameter]]:
        """``loss_actor`` trains the actor, ``loss_qvalue`` the critics (tests/losses/_contract.py)."""
        return {
            "loss_actor": trainable_parameters(self.actor_network_params),
            "loss_qvalue": trainable_parameters(self.qvalue_network_params),
        }

    def extra_repr(self) -> str:
        return (
            f"num_qvalue_nets={self.num_qvalue_nets}, policy_noise={self.policy_noise}, "
            f"noise_clip={self.noise_clip}, policy_update_delay={self.policy_update_delay}"
        )


__all__ = ["TD3Loss"]
