r"""TD3 with a human-weighted actor loss: Hug-DRL, and its baselines IA-RL and vanilla TD3.

Hug-DRL changes TD3 in three places, all of them here or in the data:

- eq. (2): the executed action is ``a = J a_human + (1 - J) a_agent`` (``codriver.collectors``
  writes it to ``"action"``), and eq. (11): the replay tuple carries ``J`` (``("human",
  "intervene")``) and the human action (``("human", "action")``); it carries no episode index;
- eq. (7): the critics regress on the EXECUTED action, which is TD3's own critic loss on the
  ``"action"`` entry (inherited unchanged from :class:`codriver.losses.td3.TD3Loss`);
- eq. (8): the actor loss gains a human-guidance term, weighted by eq. (9). Its decay ``omega^l``
  uses ``l``, "the learning episode index": a learner-time counter that the trainer sets with
  :meth:`HugTD3Loss.set_learning_episode` (training episodes completed so far over all env slots;
  the released code calls ``learn(epoch=i)`` with the current training episode), the same for
  every row of a batch and saved in the loss's state dict.

Actor loss, side by side (B the batch, sums over the action dimensions, ``pi = pi(s)``):

=====================  ==========================================================================
``form="paper"``       Hug-DRL eqs. (8)-(9):
                       ``L = mean_B[ -Q1(s, pi) + J * phi * ||a_human - pi||^2 ]``
                       ``phi = omega^l * (max(exp(Q1(s, a_human) - Q1(s, pi)), 1) - 1)``
                       with the online critic Q1.
``form="code"``        the authors' released ``TD3HUG.py`` (docs/references.md, Hug-DRL code):
                       ``L = mean_B[ (1 - J) * (-Q1(s, pi)) + J * w * ||a_human - pi||^2 ]``
                       ``w = 3 * omega^l * (omega^l + (1 - omega^l) * A)``,
                       ``A = max(exp(Q1'(s, a_human) - Q1'(s, pi)), 1) - 1`` with the TARGET critic
                       Q1': intervened rows carry no -Q term, and the weight has a decaying floor
                       ``3 omega^(2l)``. The inverted clamp of the code's all-intervened branch is a
                       bug and is not reproduced.
=====================  ==========================================================================

``weighting`` picks the guidance weight:

- ``"hug"``: phi (paper) or w (code) above;
- ``"fixed"``: the constant ``fixed_weight``, no decay: IA-RL (a Hug-DRL baseline, "fixed weighting factor";
  ``TD3IARL.py`` uses 3 with the code form's masking);
- ``"none"``: no guidance term and no masking whatever the form: vanilla TD3, eq. (6). HI-RL is
  this loss plus :class:`codriver.losses.hirl.InterventionStartPenalty` on the reward.

The weight is detached: it scales the imitation term and receives no gradient (eq. 10 treats
phi as a factor; the released code computes it under ``no_grad``). Its exponent is clamped at
``max_exponent`` so that a large Q advantage cannot overflow (``exp(20) ~ 5e8``); the paper has no
such bound. Through ``exp`` the weight depends on the reward's units: phi ~ Q1 advantage for
advantages well below 1, exponential above. Rows with ``J = 0`` never read their human action, so
it may be zeros or NaN.

With no intervened row (or ``weighting="none"``) the loss equals TorchRL's ``TD3Loss`` exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Literal

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from tensordict.utils import NestedKey
from torchrl.data import TensorSpec

from codriver.keys import HUMAN_ACTION, HUMAN_INTERVENE
from codriver.losses.td3 import TD3Loss

Weighting = Literal["hug", "fixed", "none"]
Form = Literal["paper", "code"]

RELEASED_CODE_SCALE = 3.0
"""The constant 3 of the released TD3HUG.py / TD3IARL.py guidance weight."""


def q_advantage(q_human: torch.Tensor, q_policy: torch.Tensor, max_exponent: float) -> torch.Tensor:
    """``max(exp(q_human - q_policy), 1) - 1`` = ``expm1(clamp(q_human - q_policy, 0, max_exponent))``.

    The Q-advantage factor of Hug-DRL eq. (9); zero wherever the human action is not better.
    """
    return torch.expm1((q_human - q_policy).clamp(min=0.0, max=max_exponent))


def hug_weight_paper(advantage: torch.Tensor, decay: torch.Tensor) -> torch.Tensor:
    """Hug-DRL eq. (9): ``phi = omega^l * advantage`` (``decay = omega^l``)."""
    return decay * advantage


def hug_weight_code(advantage: torch.Tensor, decay: torch.Tensor) -> torch.Tensor:
    """Released TD3HUG.py: ``w = 3 * omega^l * (omega^l + (1 - omega^l) * advantage)``."""
    return RELEASED_CODE_SCALE * decay * (decay + (1.0 - decay) * advantage)


class HugTD3Loss(TD3Loss):
    """TD3 whose actor loss adds a human-guidance term: Hug-DRL eqs. (7)-(9), IA-RL, TD3.

    See the module docstring for the two forms and the three weightings. Outputs: TD3's
    (``loss_actor``, ``loss_qvalue``, ``pred_value``, ``state_action_value_actor``,
    ``next_state_value``, ``target_value``) plus the detached diagnostics

    - ``guidance_weight``: mean weight (phi, w or ``fixed_weight``) over the intervened rows (0
      when there is none);
    - ``intervention_fraction``: mean of J over the batch;
    - ``guidance_term``: the batch mean of the imitation part of ``loss_actor``.

    Keys (``set_keys``): TD3's, plus ``human_action`` (``("human", "action")``, [B, A]) and
    ``human_intervene`` (``("human", "intervene")``, [B, 1] bool, J). The decay's episode index l
    is :attr:`learning_episode`, set by :meth:`set_learning_episode`.

    Args:
        actor_network, qvalue_network, action_spec, bounds, num_qvalue_nets, policy_noise,
            noise_clip, loss_function, gamma, tau, policy_update_delay, **torchrl_kwargs:
            as :class:`codriver.losses.td3.TD3Loss` (TorchRL's ``TD3Loss`` arguments).
        weighting: ``"hug"`` (eq. 9), ``"fixed"`` (IA-RL) or ``"none"`` (TD3).
        form: ``"paper"`` (eqs. 8-9) or ``"code"`` (the authors' released code).
        omega: learning-episode decay of eq. (9), slightly below 1 (the released code uses 0.997).
        fixed_weight: the IA-RL weight (``weighting="fixed"``; 3 in the released code).
        max_exponent: clamp of the Q advantage inside ``exp`` (overflow guard).
    """

    @dataclass
    class _AcceptedKeys(TD3Loss._AcceptedKeys):
        """TD3's keys plus the human-guidance entries of the replay tuple (Hug-DRL eq. 11)."""

        human_action: NestedKey = HUMAN_ACTION
        human_intervene: NestedKey = HUMAN_INTERVENE

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    out_keys: ClassVar[list[str]] = [*TD3Loss.out_keys, "guidance_weight", "intervention_fraction", "guidance_term"]

    def __init__(
        self,
        actor_network: TensorDictModule,
        qvalue_network: TensorDictModule | list[TensorDictModule],
        *,
        action_spec: TensorSpec | None = None,
        bounds: tuple[float, float] | None = None,
        weighting: Weighting = "hug",
        form: Form = "paper",
        omega: float = 0.997,
        fixed_weight: float = RELEASED_CODE_SCALE,
        max_exponent: float = 20.0,
        **td3_kwargs,
    ) -> None:
        if weighting not in ("hug", "fixed", "none"):
            raise ValueError(f"weighting must be 'hug', 'fixed' or 'none', got {weighting!r}")
        if form not in ("paper", "code"):
            raise ValueError(f"form must be 'paper' or 'code', got {form!r}")
        if not 0.0 < omega <= 1.0:
            raise ValueError(f"omega must lie in (0, 1], got {omega}")
        if fixed_weight < 0.0:
            raise ValueError(f"fixed_weight must be >= 0, got {fixed_weight}")
        if max_exponent <= 0.0:
            raise ValueError(f"max_exponent must be > 0, got {max_exponent}")
        self.weighting = weighting
        self.form = form
        super().__init__(actor_network, qvalue_network, action_spec=action_spec, bounds=bounds, **td3_kwargs)
        self.register_buffer("omega", torch.tensor(float(omega)))
        self.register_buffer("fixed_weight", torch.tensor(float(fixed_weight)))
        self.register_buffer("learning_episode", torch.zeros((), dtype=torch.int64))
        self.max_exponent = float(max_exponent)

    def set_learning_episode(self, episode: int) -> None:
        """Set ``l`` of eq. (9): the number of training episodes completed so far."""
        if isinstance(episode, bool) or not isinstance(episode, int) or episode < 0:
            raise ValueError(f"the learning episode index must be a non-negative int, got {episode!r}")
        self.learning_episode.fill_(episode)

    def _set_in_keys(self):
        super()._set_in_keys()
        human_keys = {
            "none": [self.tensor_keys.human_intervene],
            "fixed": [self.tensor_keys.human_intervene, self.tensor_keys.human_action],
            "hug": [self.tensor_keys.human_intervene, self.tensor_keys.human_action],
        }[self.weighting]
        self._in_keys = list({*self._in_keys, *human_keys})

    def _row_entry(self, tensordict: TensorDictBase, key: NestedKey, like: torch.Tensor) -> torch.Tensor:
        """A [..., 1] per-row entry as a tensor shaped like the per-row Q values ``like``."""
        value = tensordict.get(key, None)
        if value is None:
            raise KeyError(f"HugTD3Loss(weighting={self.weighting!r}) needs the entry {key!r} in its batch")
        if value.shape[-1:] == (1,) and value.shape[:-1] == like.shape:
            return value.squeeze(-1)
        if value.shape == like.shape:
            return value
        raise ValueError(f"{key!r} has shape {tuple(value.shape)}, expected {(*like.shape, 1)}")

    def _q1(self, td: TensorDictBase, params: TensorDictBase) -> torch.Tensor:
        """Q1 of ``td`` under stacked critic ``params``: the first critic alone (``params[:1]``)."""
        first = td.select(*self.qvalue_network.in_keys, strict=False).unsqueeze(0)
        return self._vmap_qvalue_network00(first, params[:1]).get(self.tensor_keys.state_action_value).squeeze(-1)[0]

    def _guidance_weight(
        self, tensordict: TensorDictBase, policy_td: TensorDictBase, human_action: torch.Tensor, q_policy: torch.Tensor
    ) -> torch.Tensor:
        """Per-row weight of the imitation term, detached: phi (eq. 9), w (code) or the constant.

        ``policy_td`` holds the actor's ``pi(s)`` at ``tensor_keys.action``, ``human_action`` the
        human action (``pi(s)`` where J = 0), ``q_policy`` Q1(s, pi(s)) under the online critic.
        """
        if self.weighting == "fixed":
            return self.fixed_weight.expand_as(q_policy)
        with torch.no_grad():
            decay = self.omega.pow(self.learning_episode.to(q_policy.dtype))
            human_td = policy_td.select(*self.qvalue_network.in_keys, strict=False).clone(False)
            human_td.set(self.tensor_keys.action, human_action)
            if self.form == "paper":
                q_human = self._q1(human_td, self._cached_detach_qvalue_network_params)
                advantage = q_advantage(q_human, q_policy.detach(), self.max_exponent)
                return hug_weight_paper(advantage, decay)
            policy_action_td = policy_td.select(*self.qvalue_network.in_keys, strict=False).detach()
            both = torch.cat([human_td, policy_action_td])  # one target-critic pass for both actions
            q_human, q_policy_target = self._q1(both, self.target_qvalue_network_params).chunk(2)
            return hug_weight_code(q_advantage(q_human, q_policy_target, self.max_exponent), decay)

    def _human_action(
        self, tensordict: TensorDictBase, intervened: torch.Tensor, policy_action: torch.Tensor
    ) -> torch.Tensor:
        """The recorded human action on intervened rows and ``pi(s)`` (detached) elsewhere."""
        recorded = tensordict.get(self.tensor_keys.human_action, None)
        if recorded is None:
            raise KeyError(f"HugTD3Loss needs the entry {self.tensor_keys.human_action!r} in its batch")
        if recorded.shape != policy_action.shape:
            raise ValueError(
                f"{self.tensor_keys.human_action!r} has shape {tuple(recorded.shape)}, "
                f"expected the action shape {tuple(policy_action.shape)}"
            )
        return torch.where(intervened.unsqueeze(-1), recorded, policy_action.detach())

    def _policy(self, tensordict: TensorDictBase) -> tuple[TensorDictBase, torch.Tensor]:
        """``pi(s)`` (with gradient to the actor) and Q_k(s, pi(s)) [K, ...] under the detached critics."""
        with self.actor_network_params.to_module(self.actor_network, preserve_module_state=False):
            policy_td = self.actor_network(tensordict.select(*self.actor_network.in_keys, strict=False))
        q_policy_td = policy_td.select(*self.qvalue_network.in_keys, strict=False).expand(
            self.num_qvalue_nets, *policy_td.batch_size
        )
        state_action_value_actor = (
            self._vmap_qvalue_network00(q_policy_td, self._cached_detach_qvalue_network_params)
            .get(self.tensor_keys.state_action_value)
            .squeeze(-1)
        )
        return policy_td, state_action_value_actor

    def guidance_weight(self, tensordict: TensorDictBase) -> torch.Tensor:
        """The per-row guidance weight of a batch (phi of eq. 9, w, or ``fixed_weight``), 0 where J = 0.

        Shaped like the batch ([B]); detached. ``weighting="none"`` gives zeros.
        """
        with torch.no_grad():
            policy_td, state_action_value_actor = self._policy(tensordict)
            q_policy = state_action_value_actor[0]
            intervened = self._row_entry(tensordict, self.tensor_keys.human_intervene, q_policy).bool()
            if self.weighting == "none":
                return torch.zeros_like(q_policy)
            human_action = self._human_action(tensordict, intervened, policy_td.get(self.tensor_keys.action))
            weight = self._guidance_weight(tensordict, policy_td, human_action, q_policy)
            return torch.where(intervened, weight, torch.zeros_like(weight))

    def actor_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        """Hug-DRL eq. (8) (or the released code's form); TD3's eq. (6) with no guidance."""
        weights = self._maybe_get_priority_weight(tensordict)
        policy_td, state_action_value_actor = self._policy(tensordict)
        q_policy = state_action_value_actor[0]
        intervened = self._row_entry(tensordict, self.tensor_keys.human_intervene, q_policy).bool()
        zero = torch.zeros_like(q_policy)

        if self.weighting == "none":
            per_row = -q_policy
            weight = guidance = zero.detach()
        else:
            policy_action = policy_td.get(self.tensor_keys.action)
            human_action = self._human_action(tensordict, intervened, policy_action)
            weight = torch.where(intervened, self._guidance_weight(tensordict, policy_td, human_action, q_policy), zero)
            guidance = weight.detach() * (human_action - policy_action).pow(2).sum(-1)
            q_term = -q_policy if self.form == "paper" else torch.where(intervened, zero, -q_policy)
            per_row = q_term + guidance

        loss_actor = self._reduce_loss(per_row, tensordict=tensordict, weights=weights)
        num_intervened = intervened.sum()
        metadata = {
            "state_action_value_actor": state_action_value_actor.detach(),
            "guidance_weight": (weight.detach().sum() / num_intervened.clamp_min(1)),
            "intervention_fraction": intervened.to(q_policy.dtype).mean(),
            "guidance_term": guidance.detach().mean(),
        }
        self._clear_weakrefs(
            tensordict,
            "actor_network_params",
            "qvalue_network_params",
            "target_actor_network_params",
            "target_qvalue_network_params",
        )
        return loss_actor, metadata

    def extra_repr(self) -> str:
        return f"weighting={self.weighting!r}, form={self.form!r}, {super().extra_repr()}"


__all__ = ["RELEASED_CODE_SCALE", "HugTD3Loss", "hug_weight_code", "hug_weight_paper", "q_advantage"]
