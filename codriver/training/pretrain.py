"""Pre-training (BC): epochs of minibatches over a demonstration set.

``PretrainTrainer`` is the ``algo=bc`` loop (take-over thesis §4.6): the actor is the PPO actor of
``network`` (TanhNormal), so ``loss_bc`` is the negative log-likelihood of the expert's actions
(``codriver.losses.bc.BCLoss``) and the result can seed a PPO run. One "batch" of the run loop is
one epoch; frames count demonstration samples seen, so ``eval.every_frames`` and
``checkpoint.every_frames`` keep their meaning. The loss's ``strength`` and ``decay_steps`` act as
ML-Agents' BC does (``codriver.training.bc_module.BCModule``): on the learning rate,
``strength x algo.lr`` annealed linearly over ``decay_steps`` demonstration samples, not as a loss
weight (which Adam would all but cancel).

``pretrain_actor`` is the supervised pre-initialisation of an actor before reinforcement learning
starts (``algo.pretrain``; Hug-DRL, Experiment A: "supervised learning pre-initializes every single
policy network"): the same ``BCLoss``, which is the squared error (pi(s) - a_expert)^2 for the TD3
family's deterministic actor and the negative log-likelihood for PPO's TanhNormal actor.
"""

from __future__ import annotations

import contextlib
import logging
import math
from typing import Any, Iterator

import torch
from hydra.utils import instantiate
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import ExplorationType, set_exploration_type

from codriver.collectors.factory import replay_buffer
from codriver.collectors.humans.experts import ExpertLabels, scenario_expert
from codriver.envs.transforms import wrap_env
from codriver.keys import ACTION, EXPERT_ACTION, OBSERVATION
from codriver.losses.bc import BCLoss
from codriver.training.bc_module import BCModule
from codriver.training.common import Trainer, derived_seed
from codriver.training.demonstrations import demonstration_set

log = logging.getLogger("codriver.train")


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
        seed = derived_seed(self.cfg.seed, "demonstrations")
        recorder = self.base_env(train=True, seed=seed)
        demos = demonstration_set(algo.demonstrations, recorder, self.run_dir, self.cfg.env.scenario, seed=seed)
        self.demos = self.standardised_demonstrations(demos)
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


REGRESSION_LOSSES = ("l1", "l2", "mse", "smooth_l1")
"""``algo.pretrain.loss_function`` values besides None: TorchRL ``BCLoss``'s losses for continuous actions."""


def bc_epoch(
    loss: BCLoss, optimizer: torch.optim.Optimizer, minibatches, max_grad_norm: float | None, schedule=None
) -> float:
    """One pass of ``loss_bc`` steps over the disjoint ``minibatches``, ``schedule`` (an lr scheduler)
    stepped after each; the mean loss of the pass."""
    total, count = 0.0, 0
    for minibatch in minibatches:
        out = loss(minibatch)
        optimizer.zero_grad(set_to_none=True)
        out["loss_bc"].backward()
        if max_grad_norm is not None:
            torch.nn.utils.clip_grad_norm_(loss.param_groups()["loss_bc"], max_grad_norm)
        optimizer.step()
        if schedule is not None:
            schedule.step()
        loss.step()
        total += out["loss_bc"].detach()
        count += 1
    return float(total) / max(count, 1)


def pretrain_actor(
    actor,
    demos: TensorDictBase,
    *,
    epochs: int,
    batch_size: int,
    lr: float,
    lr_end: float | None = None,
    max_grad_norm: float | None = None,
    loss_function: str | None = None,
) -> list[float]:
    """Fit ``actor`` to ``demos`` ([N] observation, action; observations already normalised) by
    ``epochs`` passes of Adam steps on ``BCLoss``, the learning rate falling from ``lr`` to ``lr_end``
    on a cosine over the fit's steps (Loshchilov and Hutter, SGDR, eq. 5, one period) or constant when
    ``lr_end`` is None; returns the mean loss of each pass. ``loss_function`` (``BCLoss``'s) replaces the
    likelihood; a stochastic actor's prediction is then its deterministic action."""
    if epochs < 1:
        raise ValueError(f"algo.pretrain.epochs must be >= 1, got {epochs}")
    if demos.numel() < 1:
        raise ValueError("algo.pretrain: the demonstration set is empty")
    if lr_end is not None and not 0.0 <= lr_end <= lr:
        raise ValueError(f"algo.pretrain.lr_end must lie in [0, algo.pretrain.lr = {lr}], got {lr_end}")
    loss = BCLoss(actor, loss_function=loss_function)
    optimizer = torch.optim.Adam(loss.param_groups()["loss_bc"], lr=lr)
    device = demos.get(ACTION).device
    size = min(batch_size, demos.numel())
    minibatches = replay_buffer(demos.numel(), size, device, without_replacement=True)
    minibatches.extend(demos)
    steps = epochs * (demos.numel() // size)  # the buffer's passes drop a short last minibatch
    schedule = None if lr_end is None else torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, steps, eta_min=lr_end)
    with contextlib.nullcontext() if loss_function is None else set_exploration_type(ExplorationType.DETERMINISTIC):
        return [bc_epoch(loss, optimizer, minibatches, max_grad_norm, schedule) for _ in range(epochs)]


def expert_labelled_rollout(env, actor, expert, frames: int) -> TensorDict:
    """[N >= frames] (observation, action) pairs from ``actor`` driving ``env`` deterministically, each
    state labelled with ``expert``'s action in it (``ExpertLabels``); observations as ``env`` gives them."""
    steps = math.ceil(frames / env.batch_size.numel())
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        rollout = env.rollout(steps, ExpertLabels(actor, expert), break_when_any_done=False).reshape(-1)
    return TensorDict(
        {OBSERVATION: rollout.get(OBSERVATION), ACTION: rollout.get(EXPERT_ACTION)}, batch_size=rollout.batch_size
    )


def pre_initialise_actor(trainer: Trainer) -> None:
    """Fit ``trainer.actor`` to ``algo.pretrain.demonstrations`` (recorded by the scenario's expert on
    training roads unless a saved set is named), observations normalised as the trainer's; then
    ``algo.pretrain.dagger.rounds`` DAgger rounds on training roads (``DaggerSchema``)."""
    cfg = trainer.cfg.algo.pretrain
    dagger = cfg.dagger
    if dagger.rounds < 0 or (dagger.rounds > 0 and (dagger.frames < 1 or dagger.epochs < 1)):
        raise ValueError(f"algo.pretrain.dagger: needs rounds >= 0, frames >= 1 and epochs >= 1, got {dict(dagger)}")
    if cfg.loss_function is not None and cfg.loss_function not in REGRESSION_LOSSES:
        raise ValueError(
            f"algo.pretrain.loss_function must be null or one of {REGRESSION_LOSSES}, got {cfg.loss_function!r}"
        )
    seed = derived_seed(trainer.cfg.seed, "demonstrations")
    recorder = trainer.base_env(train=True, seed=seed)
    demos = demonstration_set(cfg.demonstrations, recorder, trainer.run_dir, trainer.cfg.env.scenario, seed=seed)
    demos = trainer.standardised_demonstrations(demos)
    fit = dict(
        batch_size=cfg.batch_size,
        lr=cfg.lr,
        lr_end=cfg.lr_end,
        max_grad_norm=cfg.max_grad_norm,
        loss_function=cfg.loss_function,
    )
    losses = pretrain_actor(trainer.actor, demos, epochs=cfg.epochs, **fit)
    log.info("pre-initialised the actor on %d demonstration frames: BC loss %.4f", demos.numel(), losses[-1])
    if dagger.rounds == 0:
        return
    env = wrap_env(
        trainer.base_env(train=True, seed=derived_seed(trainer.cfg.seed, "dagger"), compile=False), trainer.obs_norm
    )
    expert = scenario_expert(env)
    for round_index in range(dagger.rounds):
        demos = torch.cat([demos, expert_labelled_rollout(env, trainer.actor, expert, dagger.frames)])
        losses = pretrain_actor(trainer.actor, demos, epochs=dagger.epochs, **fit)
        log.info("DAgger round %d: %d frames, BC loss %.4f", round_index + 1, demos.numel(), losses[-1])
