"""Behavioural cloning beside PPO as ML-Agents runs it (``BCModule``, take-over thesis §4.6.2).

ML-Agents' ``behavioral_cloning: {strength, steps}`` is not a loss weight: the BC module owns an Adam
optimiser on the actor whose learning rate is ``strength x`` the policy's learning rate, annealed
linearly over ``steps`` env steps to 1e-10 (``ModelUtils.DecayedValue(LINEAR, strength * lr, 1e-10,
steps)``; constant when ``steps`` is 0), and it runs ``num_epoch`` passes of ``batch_size`` minibatches
over the demonstrations after every PPO update. Under Adam a loss weight barely changes the step
(Adam divides the gradient by its own scale), which is why the thesis' strength has to act on the
learning rate. As ML-Agents does, an update runs at the learning rate the previous update set, then
sets the one of the current step, and stops updating once it has reached the floor.

The per-sample term is ``codriver.losses.bc.BCLoss``'s: the negative log-likelihood of the expert's
action under the TanhNormal actor, where ML-Agents takes the squared error of a sampled action.
"""

from __future__ import annotations

from typing import Any

import torch
from tensordict import TensorDictBase

from codriver.collectors.factory import replay_buffer
from codriver.losses.bc import BCLoss

LR_FLOOR = 1e-10
"""ML-Agents' end value of the BC learning rate (it never reaches 0)."""


def bc_learning_rate(policy_lr: float, strength: float, steps: int, env_steps: int) -> float:
    """``(strength * lr - 1e-10) * (1 - min(env_steps, steps) / steps) + 1e-10``; ``strength * lr``
    when ``steps`` is 0 (ML-Agents' ``polynomial_decay`` with power 1)."""
    initial = strength * policy_lr
    if steps == 0:
        return initial
    progress = min(env_steps, steps) / steps
    return (initial - LR_FLOOR) * (1.0 - progress) + LR_FLOOR


class BCModule:
    """Behavioural cloning of ``demos`` with its own optimiser, run after each PPO update.

    Args:
        loss: a ``BCLoss`` on the PPO actor, at strength 1 without decay (the schedule is the
            learning rate's).
        demos: the demonstrations (observation as the actor reads it, expert ``action``), flat [N].
        policy_lr: the policy's initial learning rate.

    Keyword Args:
        strength: learning rate multiplier (thesis: 0.5).
        steps: env steps over which the learning rate anneals; 0 keeps it constant (thesis: 50 000).
        batch_size: demonstrations per minibatch (ML-Agents' default: the PPO batch size).
        num_epoch: passes over the demonstrations per update (ML-Agents' default: PPO's epochs).
        samples_per_update: at most this many demonstrations per epoch; 0 uses them all.
        max_grad_norm: clip of the actor's gradient norm, None for none (ML-Agents clips nothing).
    """

    def __init__(
        self,
        loss: BCLoss,
        demos: TensorDictBase,
        policy_lr: float,
        *,
        strength: float,
        steps: int,
        batch_size: int,
        num_epoch: int,
        samples_per_update: int = 0,
        max_grad_norm: float | None = None,
    ) -> None:
        if strength <= 0 or steps < 0 or batch_size < 1 or num_epoch < 1 or samples_per_update < 0:
            raise ValueError(
                f"BCModule: needs strength > 0, steps >= 0, batch_size >= 1, num_epoch >= 1, samples_per_update >= 0; "
                f"got strength={strength}, steps={steps}, batch_size={batch_size}, num_epoch={num_epoch}, "
                f"samples_per_update={samples_per_update}"
            )
        if loss.strength != 1.0 or loss.decay_steps is not None:
            raise ValueError(
                f"BCModule: the loss must be unweighted (strength 1, decay_steps None), got strength={loss.strength}, "
                f"decay_steps={loss.decay_steps}; the BC strength acts on the learning rate"
            )
        self.loss = loss
        self.policy_lr, self.strength, self.steps = policy_lr, strength, steps
        self.num_epoch, self.max_grad_norm = num_epoch, max_grad_norm
        self.current_lr = strength * policy_lr
        self.params = loss.param_groups()["loss_bc"]
        self.optimizer = torch.optim.Adam(self.params, lr=self.current_lr)
        self.samples_per_update = samples_per_update
        self.batch_size = min(batch_size, demos.numel())
        self.minibatches = replay_buffer(
            demos.numel(), self.batch_size, demos.device or "cpu", without_replacement=True
        )
        self.minibatches.extend(demos.reshape(-1))

    def update(self, env_steps: int) -> dict[str, float]:
        """``num_epoch`` epochs of BC at the current learning rate, then the rate of ``env_steps``."""
        decayed = bc_learning_rate(self.policy_lr, self.strength, self.steps, env_steps)
        if self.current_lr <= LR_FLOOR:
            return {"loss_bc": 0.0, "bc_lr": self.current_lr}
        total, count = 0.0, 0
        for _ in range(self.num_epoch):
            for minibatch in self._epoch():
                loss_bc = self.loss(minibatch)["loss_bc"]
                self.optimizer.zero_grad(set_to_none=True)
                loss_bc.backward()
                if self.max_grad_norm is not None:
                    torch.nn.utils.clip_grad_norm_(self.params, self.max_grad_norm)
                self.optimizer.step()
                total += loss_bc.detach()
                count += 1
        lr_used, self.current_lr = self.current_lr, decayed
        for group in self.optimizer.param_groups:
            group["lr"] = decayed
        return {"loss_bc": float(total) / max(count, 1), "bc_lr": lr_used}

    def _epoch(self):
        """Disjoint shuffled minibatches over all demonstrations, or ``samples_per_update`` of them."""
        if self.samples_per_update == 0:
            yield from self.minibatches
            return
        for _ in range(max(self.samples_per_update // self.batch_size, 1)):
            yield self.minibatches.sample()

    def state_dict(self) -> dict[str, Any]:
        return {"optimizer": self.optimizer.state_dict(), "current_lr": self.current_lr}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.optimizer.load_state_dict(state["optimizer"])
        self.current_lr = float(state["current_lr"])
