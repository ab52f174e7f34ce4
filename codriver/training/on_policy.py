"""On-policy loop (PPO): collect B x T, GAE once per batch, ``epochs`` passes of minibatches.

Race paper Table A.3 / A.5 settings through ``conf/algo/ppo.yaml``; the learning rate decays
linearly in collected frames from ``algo.lr`` to ``algo.lr_end`` (Stable-Baselines3's linear
schedule ``[1: 2.5, 0: 0.5] * 1e-4`` of Table A.3). Advantages are computed once per batch with
the critic of that moment, as Stable-Baselines3 does (``PPOLoss.estimate_advantage``: the critic
runs once per observation). An epoch is a random permutation of the flat batch cut into
``len // minibatch_size`` disjoint minibatches (the remainder is left out of that epoch).
With ``algo.pretrain.enabled`` the actor is first fitted to the scenario expert's demonstrations
(``codriver.training.pretrain.pre_initialise_actor``: the TanhNormal's negative log-likelihood).
With ``algo.compile_update`` the minibatch loss runs compiled (``loss_forward``; ``codriver.compiling``).
"""

from __future__ import annotations

from typing import Any

import torch
from hydra.utils import instantiate
from tensordict import TensorDictBase

from codriver.compiling import compile_loss
from codriver.training.common import Trainer, adam
from codriver.training.pretrain import pre_initialise_actor

PPO_LOSS_TERMS = ("loss_objective", "loss_critic", "loss_entropy")


def minibatch_indices(frames: int, minibatch_size: int, device: torch.device | str = "cpu") -> torch.Tensor:
    """One epoch's minibatches, ``[frames // minibatch_size, minibatch_size]`` indices into the flat
    batch: a random permutation (torch's global generator), each frame in at most one minibatch."""
    count = frames // minibatch_size
    return torch.randperm(frames, device=device)[: count * minibatch_size].view(count, minibatch_size)


def linear_lr(lr_start: float, lr_end: float, frames: int, total_frames: int) -> float:
    """Learning rate after ``frames`` of ``total_frames``: linear from ``lr_start`` to ``lr_end``."""
    progress = min(max(frames / total_frames, 0.0), 1.0)
    return lr_start + (lr_end - lr_start) * progress


class OnPolicyTrainer(Trainer):
    """PPO through ``codriver.losses.ppo.PPOLoss`` (``ClipPPOLoss`` + GAE; ``algo.loss`` holds its arguments)."""

    family = "on_policy"

    def build(self) -> None:
        algo = self.cfg.algo
        fpb = self.collector_spec.frames_per_batch
        if algo.minibatch_size > fpb:
            raise ValueError(
                f"algo.minibatch_size={algo.minibatch_size} exceeds the collector's frames per "
                f"batch {fpb} (collector.num_envs x collector.steps_per_env)"
            )
        self.actor, self.critic = self.network.ppo_actor_critic(self.obs_dim, self.action_spec)
        self.actor.to(self.device)
        self.critic.to(self.device)
        if algo.pretrain.enabled and self.cfg.resume is None:  # a resumed run loads its trained actor
            pre_initialise_actor(self)
        self.loss = instantiate(algo.loss)(
            actor_network=self.actor, critic_network=self.critic, gamma=algo.gamma, lmbda=algo.gae_lambda
        )
        self.optimizer = adam(self.loss.parameters(), lr=algo.lr)
        # ClipPPOLoss branches on its clip_value buffer: a graph break, so not fullgraph
        self.loss_forward = compile_loss(self.loss, fullgraph=False) if algo.compile_update else self.loss
        keys = self.loss.tensor_keys  # what PPOLoss reads; the rest of a batch is not copied into minibatches
        self.minibatch_keys = sorted(
            {
                *self.actor.in_keys,
                *self.critic.in_keys,
                keys.action,
                keys.sample_log_prob,
                keys.advantage,
                keys.value_target,
                keys.value,
            },
            key=str,
        )

    def modules_state(self) -> dict[str, Any]:
        return {"loss": self.loss.state_dict(), "optimizer": self.optimizer.state_dict()}

    def load_modules_state(self, state: dict[str, Any]) -> None:
        self.loss.load_state_dict(state["loss"])
        self.optimizer.load_state_dict(state["optimizer"])

    def set_lr(self) -> float:
        algo = self.cfg.algo
        lr = linear_lr(algo.lr, algo.lr_end, self.frames, self.cfg.total_frames)
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        return lr

    def prepare(self, batch: TensorDictBase) -> dict[str, float]:
        """Hook before GAE (the adversarial loop replaces the reward here)."""
        return {}

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        algo = self.cfg.algo
        lr = self.set_lr()
        metrics = self.prepare(batch)
        self.loss.estimate_advantage(batch)
        flat = batch.reshape(-1).select(*self.minibatch_keys)
        sums: dict[str, torch.Tensor] = {}
        count = 0
        for _ in range(algo.epochs):
            for index in minibatch_indices(flat.shape[0], algo.minibatch_size, flat.device):
                out = self.loss_forward(flat[index])
                total = sum(out[k] for k in PPO_LOSS_TERMS if k in out.keys())
                self.optimizer.zero_grad(set_to_none=True)
                total.backward()
                grad_norm = torch.nn.utils.clip_grad_norm_(self.loss.parameters(), algo.max_grad_norm, foreach=True)
                self.optimizer.step()
                for key in (*PPO_LOSS_TERMS, "entropy", "clip_fraction", "kl_approx", "ESS"):
                    if key in out.keys():
                        sums[key] = sums.get(key, 0.0) + out[key].detach()
                sums["grad_norm"] = sums.get("grad_norm", 0.0) + grad_norm.detach()
                count += 1
        metrics.update({k: float(v) / count for k, v in sums.items()})
        metrics["lr"] = lr
        metrics["advantage_std"] = float(batch.get("advantage").std())
        return metrics
