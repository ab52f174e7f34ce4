"""What every training loop shares: building envs, the run loop, evaluation, logging, checkpoints.

A ``Trainer`` subclass per algorithm family (on-policy, off-policy, pre-training, adversarial)
builds its modules in ``build()`` and consumes one collected batch in ``update(batch)``; the base
class runs the loop:

    for each batch of B x T frames:  update  ->  progress + log  ->  [evaluate]  ->  [checkpoint]

Evaluation runs the deterministic policy on the held-out road set every ``eval.every_frames``
(on circuits also ``eval/lap_time_ratio``, lap time over the road's reference lap).
Checkpoints (``checkpoints/last.pt`` and ``best.pt`` by ``checkpoint.best_metric``) are written
atomically at batch boundaries every ``checkpoint.every_frames``; what they hold and how a run
resumes from one (``resume=<run dir>``, bit for bit) is ``codriver.training.resume``.
"""

from __future__ import annotations

import abc
import hashlib
import logging
import math
import os
import random
import time
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from torchrl.envs import EnvBase, TransformedEnv

from codriver.collectors.humans.experts import scenario_expert
from codriver.config import resolve_device
from codriver.envs.transforms import wrap_env
from codriver.eval.metrics import (
    evaluate,
    race_metrics,
    scene_arrays,
    summarize_metrics,
)
from codriver.keys import DONE, NEXT, OBSERVATION
from codriver.logger.progress import TrainProgress
from codriver.training import resume
from codriver.training.demonstrations import normalize_observations

log = logging.getLogger("codriver.train")
EPISODE_RETURN = "episode_reward"
"""Written by torchrl's ``RewardSum`` on the training env: the running return of each slot."""


def derived_seed(seed: int, *parts: int | str) -> int:
    """A 31-bit seed that depends on ``seed`` and ``parts`` (e.g. the iteration) only."""
    digest = hashlib.sha256(":".join(map(str, (seed, *parts))).encode()).digest()
    return int.from_bytes(digest[:4], "little") & 0x7FFFFFFF


def adam(params, lr: float) -> torch.optim.Adam:
    """Adam with the fused kernel (one kernel for all parameters, on the CPU and GPUs alike)."""
    return torch.optim.Adam(params, lr=lr, fused=True)


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def observation_norm(
    observation: torch.Tensor, min_scale: float, raw: torch.Tensor | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean and std [F] of ``observation`` [..., F], the std at least ``min_scale``; 0 and 1 on the
    ``raw`` columns ([F] bool), which standardising then leaves as they are."""
    flat = observation.reshape(-1, observation.shape[-1]).float()
    loc, scale = flat.mean(0), flat.std(0).clamp_min(min_scale)
    if raw is None:
        return loc, scale
    raw = raw.to(loc.device)
    return torch.where(raw, 0.0, loc), torch.where(raw, 1.0, scale)


def fit_observation_norm(env: EnvBase, steps: int, min_scale: float) -> tuple[torch.Tensor, torch.Tensor]:
    """``observation_norm`` of ``env``'s observations over ``steps`` random-action steps of every
    slot, its ``raw_observation_mask`` columns left as they are."""
    with torch.no_grad():
        rollout = env.rollout(steps, break_when_any_done=False)
    return observation_norm(rollout.get(OBSERVATION), min_scale, env.raw_observation_mask())


class Trainer(abc.ABC):
    """One training run of ``cfg`` (a composed ``conf/train.yaml``) writing into ``run_dir``."""

    family: str = ""
    uses_collector: bool = True

    def __init__(self, cfg: DictConfig, run_dir: str | os.PathLike):
        self.started_s = time.monotonic()  # max_wall_s counts from here: pre-training is part of the run
        self.cfg = cfg
        self.run_dir = Path(run_dir)
        self.device = torch.device(resolve_device(cfg.device))
        seed_everything(cfg.seed)
        self.collector_spec = instantiate(cfg.collector)
        self.frames = 0
        self.iteration = 0
        self.best_score = -math.inf
        self.last_eval: dict[str, float] = {}
        self._pending_state: dict[str, Any] | None = None
        self._check_obs_norm_source()
        self.obs_norm = self._fit_obs_norm() if cfg.obs_norm.enabled else None
        self.env = self.make_env(train=True)
        self.eval_env = self.make_env(train=False)
        self.action_spec = self.env.action_spec_unbatched
        self.obs_dim = int(self.env.observation_spec[OBSERVATION].shape[-1])
        self.network = instantiate(cfg.network)
        self.human = self.make_human()
        self.build()

    # ------------------------------------------------------------------ construction
    def base_env(self, *, train: bool, **kwargs) -> EnvBase:
        """The scenario env of ``cfg.env`` (held-out roads and ``eval.env_overrides`` if not ``train``)."""
        if train:
            return instantiate(self.cfg.env, device=str(self.device), **kwargs)
        overrides = {
            "batch_size": self.cfg.eval.episodes,
            "seed": self.cfg.eval.seed,
            "heldout": True,
            **OmegaConf.to_container(self.cfg.eval.env_overrides),
            **kwargs,
        }
        return instantiate(self.cfg.env, device=str(self.device), **overrides)

    def make_human(self):
        """The human source of ``cfg.human`` around the scenario's expert (``scenario_expert``), or None
        (``human=none``)."""
        if self.cfg.human is None or self.cfg.human.get("_target_") is None:
            return None
        self.expert = scenario_expert(self.env)
        return instantiate(self.cfg.human)(
            expert=self.expert, action_spec=self.action_spec, seed=derived_seed(self.cfg.seed, "human")
        )

    def _check_obs_norm_source(self) -> None:
        algo, source = self.cfg.algo, self.cfg.obs_norm.source
        if source not in ("env", "demonstrations"):
            raise ValueError(f"obs_norm.source must be 'env' or 'demonstrations', got {source!r}")
        has_demonstrations = "demonstrations" in algo or bool(algo.get("pretrain", {}).get("enabled", False))
        if source == "demonstrations" and not has_demonstrations:
            raise ValueError(
                "obs_norm.source=demonstrations: this run has no demonstration set "
                "(algo=bc, algo=gail_ppo or algo.pretrain.enabled=true)"
            )

    def _fit_obs_norm(self) -> tuple[torch.Tensor, torch.Tensor]:
        env = self.base_env(train=True, compile=False)  # a few steps: not worth compiling
        env.set_seed(derived_seed(self.cfg.seed, "obs_norm"))
        return fit_observation_norm(env, self.cfg.obs_norm.init_steps, self.cfg.obs_norm.min_scale)

    def set_obs_norm(self, obs_norm: tuple[torch.Tensor, torch.Tensor]) -> None:
        """Standardise the run's envs (and the collector's, built later) by ``obs_norm`` (loc, scale [F])."""
        self.obs_norm = tuple(t.to(self.device) for t in obs_norm)
        for env in (self.env, self.eval_env):
            norm = env.transform[0]
            norm.loc.copy_(self.obs_norm[0])
            norm.scale.copy_(self.obs_norm[1])

    def standardised_demonstrations(self, demos: TensorDictBase) -> TensorDictBase:
        """``demos`` on the run's device, observations standardised as the env's; with
        ``obs_norm.source=demonstrations`` the standardisation is first refitted on ``demos``."""
        if self.obs_norm is not None and self.cfg.obs_norm.source == "demonstrations":
            raw = self.env.base_env.raw_observation_mask()
            self.set_obs_norm(observation_norm(demos.get(OBSERVATION), self.cfg.obs_norm.min_scale, raw))
        return normalize_observations(demos, self.obs_norm, self.device)

    def make_env(self, *, train: bool) -> TransformedEnv:
        return wrap_env(self.base_env(train=train), self.obs_norm)

    def optimizers(self, loss, lrs: dict[str, float]) -> dict[str, torch.optim.Optimizer]:
        """One Adam per ``loss.param_groups()`` entry, learning rate ``lrs[name]``."""
        groups = loss.param_groups()
        missing = sorted(set(groups) - set(lrs))
        if missing:
            raise KeyError(f"no learning rate for the parameter group(s) {missing} of {type(loss).__name__}")
        return {name: adam(params, lr=lrs[name]) for name, params in groups.items()}

    @abc.abstractmethod
    def build(self) -> None:
        """Create the policy, losses, optimisers and buffers."""

    @property
    def policy(self):
        """The policy the collector runs (exploration and human guidance included): ``build()``'s
        ``self.actor`` unless a family adds exploration around it."""
        return self.actor

    @property
    def eval_policy(self):
        """The policy evaluated deterministically (and saved for ``codriver-eval``): ``self.actor``."""
        return self.actor

    @abc.abstractmethod
    def update(self, batch: TensorDictBase) -> dict[str, float]:
        """Consume one collected batch ``[..., T]``; return scalar diagnostics."""

    # ------------------------------------------------------------------ state (codriver.training.resume)
    @abc.abstractmethod
    def modules_state(self) -> dict[str, Any]:
        """State of the networks, losses (target params included) and optimisers."""

    @abc.abstractmethod
    def load_modules_state(self, state: dict[str, Any]) -> None: ...

    def checkpointed_buffer(self):
        """The replay buffer saved beside ``last.pt`` (``codriver.checkpoint``), or None."""
        return None

    # ------------------------------------------------------------------ the loop
    @property
    def total_frames(self) -> int:
        return int(self.cfg.total_frames)

    def resume_from(self, run_dir: str | os.PathLike) -> None:
        """Continue the run checkpointed in ``run_dir`` (``resume.restore``; the RNG and human
        states wait for the collector, ``resume.restore_policy_side``)."""
        self._pending_state = resume.restore(self, run_dir)
        log.info("resumed from %s at %d frames (iteration %d)", run_dir, self.frames, self.iteration)

    def batches(self) -> Iterator[TensorDictBase]:
        """Collected batches until ``total_frames``; the env restarts at checkpoint boundaries."""
        remaining = self.total_frames - self.frames
        if remaining <= 0:
            return
        collector = self.collector_spec.make(
            self.collector_env(),
            self.policy,
            total_frames=remaining,
            device=self.device,
            seed=derived_seed(self.cfg.seed, "workers", self.iteration),
        )
        self._collector = collector
        state, self._pending_state = self._pending_state, None
        if state is not None:
            resume.restore_policy_side(self, state)
        try:
            yield from collector
        finally:
            collector.shutdown()

    def collector_env(self):
        if self.collector_spec.kind == "sync":
            return self.env
        cfg, obs_norm, device = self.cfg, self.obs_norm, str(self.device)
        return _EnvFactory(cfg, obs_norm, device)

    def _restart_env(self) -> None:
        """Start new episodes in every slot (a checkpoint boundary; see the module docstring)."""
        if self.collector_spec.kind == "sync":
            self._collector.reset()

    def frames_in(self, batch: TensorDictBase) -> int:
        return batch.numel()

    def run(self, logger=None) -> dict[str, float]:
        """Train to ``total_frames`` (or ``max_wall_s``); returns the last evaluation's metrics."""
        cfg = self.cfg
        self.logger = logger
        attach = getattr(self.human, "attach_run", None)
        if attach is not None:  # a person in the loop: their actions go to the run's log as they happen
            attach(logger=logger, obs_norm=self.obs_norm, run_dir=self.run_dir)
        progress = TrainProgress(
            self.total_frames,
            enabled=cfg.progress.enabled,
            initial_frames=self.frames,
            log_every_s=cfg.progress.log_every_s,
        )
        next_eval = _next_multiple(self.frames, cfg.eval.every_frames)
        next_ckpt = _next_multiple(self.frames, cfg.checkpoint.every_frames)
        if self.frames == 0:
            self.evaluate_and_log()
        for batch in self.batches():
            self.iteration += 1
            self.frames += self.frames_in(batch)
            metrics = self.update(batch)
            metrics.update(self.episode_stats(batch))
            self.log_scalars("train", metrics)
            progress.update(min(self.frames, self.total_frames), **{k: metrics[k] for k in self.progress_keys(metrics)})
            out_of_time = cfg.max_wall_s is not None and time.monotonic() - self.started_s >= cfg.max_wall_s
            if self.frames >= next_eval or out_of_time:
                self.evaluate_and_log()
                next_eval = _next_multiple(self.frames, cfg.eval.every_frames)
            if self.frames >= next_ckpt or out_of_time:
                self.save_checkpoint()
                next_ckpt = _next_multiple(self.frames, cfg.checkpoint.every_frames)
                if self.uses_collector:
                    self._restart_env()
            if out_of_time:
                log.info("max_wall_s=%s reached at %d frames", cfg.max_wall_s, self.frames)
                break
        if self.last_eval.get("frames") != self.frames:
            self.evaluate_and_log()
        self.save_checkpoint()
        progress.close()
        return self.last_eval

    def progress_keys(self, metrics: dict[str, float]) -> list[str]:
        return [
            k
            for k in (
                "return",
                "lr",
                "loss_objective",
                "loss_critic",
                "loss_actor",
                "loss_qvalue",
                "loss_bc",
                "loss_discriminator",
            )
            if k in metrics
        ]

    def episode_stats(self, batch: TensorDictBase) -> dict[str, float]:
        """Mean return and count of the episodes that ended in ``batch`` (NaN return if none)."""
        if (NEXT, EPISODE_RETURN) not in batch.keys(True):
            return {}
        done = batch.get((NEXT, DONE))
        returns = batch.get((NEXT, EPISODE_RETURN))[done]
        return {"return": float(returns.mean()) if returns.numel() else math.nan, "episodes": float(returns.numel())}

    def log_scalars(self, prefix: str, metrics: dict[str, float]) -> None:
        if self.logger is None:
            return
        for name, value in metrics.items():
            self.logger.log_scalar(f"{prefix}/{name}", float(value), step=self.frames)

    # ------------------------------------------------------------------ evaluation, checkpoints
    def evaluate_and_log(self) -> dict[str, float]:
        cfg = self.cfg.eval
        t0 = time.monotonic()
        rollout, poses = evaluate(self.eval_policy, self.eval_env, cfg.max_steps, seed=cfg.seed)
        metrics = summarize_metrics(race_metrics(self.eval_env, rollout, poses["road_idx"]))
        metrics["wall_s"] = time.monotonic() - t0
        self.log_scalars("eval", metrics)
        if self.logger is not None and cfg.scenes > 0 and hasattr(self.logger, "log_eval_scene"):
            arrays = scene_arrays(self.eval_env, rollout, poses, cfg.scenes)
            self.logger.log_eval_scene(self.frames, **arrays, file_metadata={"frames": self.frames})
        self.last_eval = {**metrics, "frames": self.frames}
        log.info("eval at %d frames: %s", self.frames, ", ".join(f"{k}={v:.4g}" for k, v in metrics.items()))
        resume.save_best(self)
        return metrics

    def save_checkpoint(self) -> None:
        """``last.pt`` (``resume.save``); ``best.pt`` is written by the evaluation that beats the best."""
        resume.save(self)


class _EnvFactory:
    """Picklable constructor of the wrapped training env, for ``MultiSyncCollector`` workers."""

    def __init__(self, cfg: DictConfig, obs_norm, device: str):
        self.cfg, self.obs_norm, self.device = cfg, obs_norm, device

    def __call__(self) -> TransformedEnv:
        return wrap_env(instantiate(self.cfg.env, device=self.device), self.obs_norm)


def _next_multiple(frames: int, every: int) -> int:
    return (frames // every + 1) * every
