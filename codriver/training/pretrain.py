"""Pre-training loop (BC): epochs of minibatches over a demonstration set (take-over thesis §4.6).

The actor is the PPO actor of ``network`` (TanhNormal), so ``loss_bc`` is the negative
log-likelihood of the expert's actions (``codriver.losses.bc.BCLoss``) and the result can seed a
PPO run. One "batch" of the run loop is one epoch; frames count demonstration samples seen, so
``eval.every_frames`` and ``checkpoint.every_frames`` keep their meaning. The loss's ``strength`` and
``decay_steps`` act as ML-Agents' BC does (``codriver.training.bc_module.BCModule``): on the learning
rate, ``strength x algo.lr`` annealed linearly over ``decay_steps`` demonstration samples, not as a
loss weight (which Adam would all but cancel).
"""

from __future__ import annotations

from typing import Any, Iterator

from hydra.utils import instantiate
from tensordict import TensorDictBase

from codriver.training.bc_module import BCModule
from codriver.training.common import Trainer, derived_seed
from codriver.training.demonstrations import demonstration_set, normalize_observations


class PretrainTrainer(Trainer):
    """Behavioural cloning of ``algo.demonstrations`` for ``algo.epochs`` epochs."""

    family = "pretrain"
    uses_collector = False

    def build(self) -> None:
        algo = self.cfg.algo
        self.actor, _ = self.network.ppo_actor_critic(self.obs_dim, self.action_spec)
        self.actor.to(self.device)
        loss = instantiate(algo.loss)
        self.loss = loss(actor_network=self.actor, strength=1.0, decay_steps=None)
        recorder = self.base_env(train=True, seed=derived_seed(self.cfg.seed, "demonstrations"))
        demos = demonstration_set(algo.demonstrations, recorder, self.run_dir, self.cfg.env.scenario)
        self.demos = normalize_observations(demos, self.obs_norm, self.device)
        self.bc = BCModule(
            self.loss,
            self.demos,
            algo.lr,
            strength=loss.keywords.get("strength", 1.0),
            steps=loss.keywords.get("decay_steps") or 0,
            batch_size=algo.batch_size,
            num_epoch=1,
            max_grad_norm=algo.max_grad_norm,
        )

    @property
    def total_frames(self) -> int:
        return self.cfg.algo.epochs * self.demos.numel()

    def modules_state(self) -> dict[str, Any]:
        return {"loss": self.loss.state_dict(), "bc": self.bc.state_dict()}

    def load_modules_state(self, state: dict[str, Any]) -> None:
        self.loss.load_state_dict(state["loss"])
        self.bc.load_state_dict(state["bc"])

    def batches(self) -> Iterator[TensorDictBase]:
        while self.frames < self.total_frames:
            yield self.demos

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        return self.bc.update(self.frames)
