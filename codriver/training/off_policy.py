"""Off-policy loop (TD3 family): replay buffer on the env's device, initial random frames, a fixed
number of updates per collected batch (their minibatches drawn in one sample), delayed actor,
soft target updates.

One loop serves TD3, Hug-DRL, IA-RL and HI-RL (Hug-DRL): the loss (``algo.loss``)
decides how the actor uses the human action, ``HumanGuidance`` (collectors/guidance.py) writes
the executed action of eq. (2) and the intervention flag J into every collected step, so the
replay tuple carries J (eq. 11); the loop counts the training episodes completed over all env
slots and sets that count on the loss as the learning-episode index l of eq. (9); HI-RL adds
``algo.intervention_penalty`` to the reward of every step where an intervention starts.

With ``algo.pretrain.enabled`` the actor is first fitted to the scenario expert's demonstrations
(supervised pre-initialisation, Hug-DRL Experiment A) and the losses' target networks start from it.

During the first ``algo.init_random_frames`` frames the agent's action is uniform in the action
box (human guidance, when there is one, still applies) and no update runs.

With ``algo.compile_update`` the critic and actor losses run compiled (``critic_loss``, ``actor_loss``;
``codriver.compiling``) with the critics under ``torch.vmap``, the form Dynamo traces natively (the
``deactivate_vmap`` loop edits pytree's global registry at every call; compiled, the two forms took
1,522 and 1,484 ms CPU per update of 64 steps of 1024 on this CPU).
"""

from __future__ import annotations

import math
import time
from typing import Any

import torch
from hydra.utils import instantiate
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import ExplorationType, exploration_type

from codriver.collectors.factory import exploration_policy, replay_buffer
from codriver.collectors.guidance import HumanGuidance
from codriver.collectors.humans.participants import ParticipantPopulation
from codriver.compiling import compile_loss
from codriver.eval.participant_tally import PARTICIPANTS_FILE, ParticipantTally, participant_rows, write_participants
from codriver.keys import ACTION, DONE, HUMAN_INTERVENE, INFO, NEXT, REWARD
from codriver.losses.hirl import InterventionStartPenalty, intervention_starts
from codriver.losses.hug_td3 import HugTD3Loss
from codriver.training.common import Trainer
from codriver.training.pretrain import pre_initialise_actor


class UniformWarmup(TensorDictModuleBase):
    """Runs ``policy``, or, while ``active`` and exploring, writes a uniform action in the box."""

    def __init__(self, policy: TensorDictModuleBase, action_spec) -> None:
        super().__init__()
        self.policy = policy
        self.action_spec = action_spec
        self.active = False
        self.in_keys = list(policy.in_keys)
        self.out_keys = list(policy.out_keys)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        if self.active and exploration_type() in (ExplorationType.RANDOM, None):
            return tensordict.set(ACTION, self.action_spec.rand(tensordict.batch_size).to(tensordict.device))
        return self.policy(tensordict)


class OffPolicyTrainer(Trainer):
    """TD3 / Hug-TD3 / IA-RL / HI-RL (``algo.loss`` picks the actor loss)."""

    family = "off_policy"

    def build(self) -> None:
        algo = self.cfg.algo
        if algo.requires_human and self.human is None:
            raise ValueError(
                f"algo={algo.name} learns from human guidance: choose a human source (human=simulated), not human=none"
            )
        self.actor = self.network.td3_actor(self.obs_dim, self.action_spec).to(self.device)
        if algo.pretrain.enabled and self.cfg.resume is None:  # a resumed run loads its trained actor
            pre_initialise_actor(self)
        qvalue = self.network.qvalue(self.obs_dim, self.action_spec.shape[-1]).to(self.device)
        self.loss = instantiate(algo.loss)(
            actor_network=self.actor,
            qvalue_network=qvalue,
            action_spec=self.action_spec,
            gamma=algo.gamma,
            tau=algo.tau,
            policy_update_delay=algo.policy_delay,
            **({"deactivate_vmap": False} if algo.compile_update else {}),
        )
        self.critic_loss, self.actor_loss = self.loss.value_loss, self.loss.actor_loss
        if algo.compile_update:
            self.critic_loss = compile_loss(self.critic_loss, fullgraph=True)
            self.actor_loss = compile_loss(self.actor_loss, fullgraph=True)
        self.optim = self.optimizers(self.loss, {"loss_actor": algo.lr_actor, "loss_qvalue": algo.lr_critic})
        explore = exploration_policy(
            self.actor,
            self.action_spec,
            sigma_init=algo.exploration.sigma_init,
            sigma_end=algo.exploration.sigma_end,
            annealing_frames=algo.exploration.annealing_frames,
        )
        self.noise = explore[-1]
        self.warmup = UniformWarmup(explore, self.action_spec)
        self._policy = self.warmup if self.human is None else self.guided(self.warmup)
        window = getattr(self.human, "window", None)
        self.realtime = window is not None and hasattr(window, "idle")
        # a sample is one batch's minibatches, or with a person at the window one update's minibatch
        sample_rows = algo.batch_size if self.realtime else algo.updates_per_batch * algo.batch_size
        self.buffer = replay_buffer(algo.buffer_size, sample_rows, self.device)
        self.value_updates = 0
        self._sums: dict[str, torch.Tensor] = {}
        self._counts: dict[str, int] = {}
        self.pending_updates = 0
        self.update_s = 0.0
        if self.realtime:  # a person drives: the learner runs between frames (learn_until)
            window.idle = self.learn_until
        self.intervention_carry: torch.Tensor | None = None  # J and not done at the last step of the last batch
        penalty = algo.get("intervention_penalty")
        self.penalty = None if penalty is None else InterventionStartPenalty(penalty, carry_over=True)
        self.tally = ParticipantTally() if isinstance(self.human, ParticipantPopulation) else None

    def guided(self, policy):
        return HumanGuidance(policy, self.human)

    @property
    def policy(self):
        return self._policy

    def modules_state(self) -> dict[str, Any]:
        return {
            "loss": self.loss.state_dict(),
            "optim": {name: opt.state_dict() for name, opt in self.optim.items()},
            "noise": self.noise.state_dict(),
            "value_updates": self.value_updates,
            "participant_tally": None if self.tally is None else self.tally.state_dict(),
        }

    def load_modules_state(self, state: dict[str, Any]) -> None:
        self.loss.load_state_dict(state["loss"])
        for name, opt in self.optim.items():
            opt.load_state_dict(state["optim"][name])
        self.noise.load_state_dict(state["noise"])
        self.value_updates = state["value_updates"]
        if self.tally is not None:
            self.tally.load_state_dict(state.get("participant_tally"))

    def checkpointed_buffer(self):
        return self.buffer if self.cfg.checkpoint.save_replay_buffer else None

    def batches(self):
        self.warmup.active = self.frames < self.cfg.algo.init_random_frames
        for batch in super().batches():
            yield batch
            self.warmup.active = self.frames < self.cfg.algo.init_random_frames

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        algo = self.cfg.algo
        warm = self.warmup.active
        frames = batch.numel()
        stats = self.study_stats(batch)  # of the env's reward, before HI-RL's penalty
        if self.penalty is not None:
            self.penalty(batch)
        self.buffer.extend(self.replay_rows(batch))
        self.noise.step(frames)
        if isinstance(self.loss, HugTD3Loss):  # l of eq. (9): training episodes completed so far
            self.loss.set_learning_episode(int(self.loss.learning_episode) + int(batch.get((NEXT, DONE)).sum()))
        metrics: dict[str, float] = {
            "sigma": float(self.noise.sigma),
            "buffer": float(len(self.buffer)),
            **stats,
        }
        if warm or len(self.buffer) < algo.batch_size:
            return metrics
        if self.realtime:  # owed now, run in the window's idle time (learn_until)
            self.pending_updates += algo.updates_per_batch
            metrics["pending_updates"] = float(self.pending_updates)
            metrics.update(self._drain_sums())
            return metrics
        for sample in self.minibatches():
            self.gradient_step(sample)
        metrics.update(self._drain_sums())
        return metrics

    def replay_rows(self, batch: TensorDictBase) -> TensorDictBase:
        """The rows of ``batch`` the replay buffer keeps: the entries the loss reads (``loss.in_keys``),
        flat; the collector's other entries (infos, reward terms, counters) would only slow sampling."""
        return batch.select(*self.loss.in_keys).reshape(-1)

    def minibatches(self) -> TensorDictBase:
        """This batch's ``updates_per_batch`` replay minibatches ``[U, batch_size]``, drawn in one
        ``sample`` call: uniform with replacement, as U calls would draw them (the buffer does not
        change between the updates of one batch)."""
        algo = self.cfg.algo
        return self.buffer.sample().reshape(algo.updates_per_batch, algo.batch_size)

    def gradient_step(self, sample: TensorDictBase | None = None) -> None:
        """One critic update on the replay ``sample`` (by default a fresh one: ``batch_size`` rows in
        real time) and, when due, one actor and target update; the losses add to the sums the next
        ``update`` reports."""
        if sample is None:
            sample = self.buffer.sample()
        sums = self._sums
        loss_q, _ = self.critic_loss(sample)
        self._step("loss_qvalue", loss_q)
        self.value_updates += 1
        sums["loss_qvalue"] = sums.get("loss_qvalue", 0.0) + loss_q.detach()
        self._counts["loss_qvalue"] = self._counts.get("loss_qvalue", 0) + 1
        if self.loss.actor_update_due(self.value_updates):
            loss_a, meta = self.actor_loss(sample)
            self._step("loss_actor", loss_a)
            self.loss.target_updater.step()
            self._counts["actor"] = self._counts.get("actor", 0) + 1
            sums["loss_actor"] = sums.get("loss_actor", 0.0) + loss_a.detach()
            for key, value in meta.items():
                if torch.is_tensor(value) and value.numel() == 1:
                    sums[key] = sums.get(key, 0.0) + value.detach().float()

    def learn_until(self, deadline_s: float) -> None:
        """Run owed updates while one more fits before ``deadline_s`` (``time.monotonic``), by the
        running mean duration of an update: the learner works between a person's frames."""
        while self.pending_updates > 0 and time.monotonic() + self.update_s < deadline_s:
            t0 = time.monotonic()
            with torch.enable_grad():  # called from inside the collector's no-grad step
                self.gradient_step()
            self.pending_updates -= 1
            self.update_s += 0.2 * (time.monotonic() - t0 - self.update_s)

    def _drain_sums(self) -> dict[str, float]:
        """Mean losses since the last report (critic losses per critic update, the rest per actor update)."""
        q_updates, actor_updates = self._counts.get("loss_qvalue", 0), self._counts.get("actor", 0)
        means = {
            key: float(value) / (q_updates if key == "loss_qvalue" else max(actor_updates, 1))
            for key, value in self._sums.items()
        }
        self._sums, self._counts = {}, {}
        return means

    def study_stats(self, batch: TensorDictBase) -> dict[str, float]:
        """What Hug-DRL reports during training: the mean reward per step, the mean length (steps) of
        the episodes that ended in ``batch`` (NaN if none), and with a human the share of guided steps
        and the number of interventions started (an intervention running on from the previous batch
        is not counted again); with simulated participants it adds the batch to their tally."""
        reward = batch.get((NEXT, REWARD))
        stats = {"reward_per_step": float(reward.float().mean())}
        done = batch.get((NEXT, DONE))
        time_s = batch.get((NEXT, INFO, "time"), None)
        if time_s is not None:
            ended = time_s[done]
            stats["episode_length"] = float((ended / self.cfg.env.dt_s).round().mean()) if ended.numel() else math.nan
        intervene = batch.get(HUMAN_INTERVENE, None)
        if intervene is not None:
            starts, self.intervention_carry = intervention_starts(
                intervene, done, time_dim=batch.ndim - 1, previous=self.intervention_carry
            )
            stats["intervention_rate"] = float(intervene.float().mean())
            stats["intervention_starts"] = float(starts.sum())
            if self.tally is not None:
                self.tally.add(reward=reward, intervene=intervene, starts=starts, done=done)
        return stats

    def save_checkpoint(self) -> None:
        """The checkpoints, and with simulated participants ``participants.json`` (their tallies)."""
        super().save_checkpoint()
        if self.tally is not None and self.tally.per_slot is not None:
            population = self.human.describe()
            rows = participant_rows(self.tally, self.human.slot_participant, population["participants"])
            write_participants(self.run_dir / PARTICIPANTS_FILE, rows, frames=self.frames, population=population)

    def _restart_env(self) -> None:
        super()._restart_env()
        self.intervention_carry = None
        if self.penalty is not None:  # the next batch starts new episodes: nothing carries over
            self.penalty.reset()

    def _step(self, group: str, loss: torch.Tensor) -> None:
        opt = self.optim[group]
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if self.cfg.algo.max_grad_norm is not None:
            torch.nn.utils.clip_grad_norm_(self.loss.param_groups()[group], self.cfg.algo.max_grad_norm, foreach=True)
        opt.step()
