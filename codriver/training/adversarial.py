"""Adversarial loop (GAIL + PPO, take-over thesis §4.6.2-4.6.4): per collected batch, update the
discriminator on expert vs policy samples, write the mixed reward
``extrinsic_strength * r_env + strength * softplus(L(s, a))`` (``codriver.losses.gail.GAILReward``),
run the PPO update of ``OnPolicyTrainer`` on it, then, with ``algo.behavioral_cloning``, ML-Agents'
BC update on the demonstrations (``codriver.training.bc_module.BCModule``).
"""

from __future__ import annotations

from typing import Any

import torch
from hydra.utils import instantiate
from tensordict import TensorDictBase

from codriver.keys import ACTION, OBSERVATION
from codriver.losses.bc import BCLoss
from codriver.training.bc_module import BCModule
from codriver.training.common import derived_seed
from codriver.training.demonstrations import demonstration_set
from codriver.training.on_policy import OnPolicyTrainer


class AdversarialTrainer(OnPolicyTrainer):
    """GAIL discriminator (``algo.discriminator``) + PPO on the mixed reward."""

    family = "adversarial"

    def build(self) -> None:
        super().build()
        algo = self.cfg.algo
        seed = derived_seed(self.cfg.seed, "demonstrations")
        recorder = self.base_env(train=True, seed=seed)
        demos = demonstration_set(algo.demonstrations, recorder, self.run_dir, self.cfg.env.scenario, seed=seed)
        self.demos = self.standardised_demonstrations(demos)
        self.discriminator = instantiate(algo.discriminator)(
            observation_dim=self.obs_dim, action_dim=self.action_spec.shape[-1]
        ).to(self.device)
        self.discriminator.fit_normalizer(self.demos.get(OBSERVATION), self.demos.get(ACTION))
        self.disc_loss = instantiate(algo.discriminator_loss)(self.discriminator)
        params = {id(p): p for group in self.disc_loss.param_groups().values() for p in group}
        self.disc_optim = torch.optim.Adam(params.values(), lr=algo.discriminator_lr)
        self.reward = instantiate(algo.reward)(self.discriminator)
        self.bc = self._bc_module(algo.behavioral_cloning)

    def _bc_module(self, bc) -> BCModule | None:
        if bc is None:
            return None
        algo = self.cfg.algo
        return BCModule(
            BCLoss(self.actor),
            self.demos,
            algo.lr,
            strength=bc.strength,
            steps=bc.steps,
            batch_size=bc.batch_size or algo.minibatch_size,
            num_epoch=bc.num_epoch or algo.epochs,
            samples_per_update=bc.samples_per_update,
        )

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        metrics = super().update(batch)
        if self.bc is not None:
            metrics.update(self.bc.update(self.frames))
        return metrics

    def modules_state(self) -> dict[str, Any]:
        return {
            **super().modules_state(),
            "discriminator": self.discriminator.state_dict(),
            "disc_optim": self.disc_optim.state_dict(),
            **({"bc": self.bc.state_dict()} if self.bc is not None else {}),
        }

    def load_modules_state(self, state: dict[str, Any]) -> None:
        super().load_modules_state(state)
        self.discriminator.load_state_dict(state["discriminator"])
        self.disc_optim.load_state_dict(state["disc_optim"])
        if self.bc is not None:
            self.bc.load_state_dict(state["bc"])

    def prepare(self, batch: TensorDictBase) -> dict[str, float]:
        """Discriminator updates on (expert, policy) minibatches, then the mixed reward in ``batch``."""
        algo = self.cfg.algo
        flat = batch.reshape(-1)
        size = min(algo.discriminator_batch_size, flat.numel(), self.demos.numel())
        sums: dict[str, torch.Tensor] = {}
        for _ in range(algo.discriminator_updates_per_batch):
            expert = self.demos[torch.randint(self.demos.numel(), (size,), device=self.device)]
            policy = flat[torch.randint(flat.numel(), (size,), device=flat.device)]
            out = self.disc_loss(self.disc_loss.batch(expert, policy))
            self.disc_optim.zero_grad(set_to_none=True)
            sum(out[k] for k in self.disc_loss.param_groups()).backward()
            self.disc_optim.step()
            for key in out.keys():
                sums[key] = sums.get(key, 0.0) + out[key].detach()
        self.reward(batch)
        metrics = {k: float(v) / algo.discriminator_updates_per_batch for k, v in sums.items()}
        metrics["reward_gail"] = float(batch.get(self.reward.gail_term_key).mean())
        return metrics
