"""Factories for TorchRL collectors, replay buffers and exploration noise (config group ``collector``).

One batch of a ``Collector`` over the batched env of B slots holds ``B x T`` frames, shaped
``[B, T]`` with names ``[None, "time"]``. With ``kind: multi_sync`` a ``MultiSyncCollector`` steps
``num_workers`` envs of B slots each in worker processes and stacks them to ``[W, B, T]``; the
loops flatten the leading dims. Replay buffers live on the env's device, so a GPU env never
copies its data to the CPU.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import torch
from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from torchrl.collectors import Collector, MultiSyncCollector
from torchrl.data import Bounded, LazyTensorStorage, TensorDictReplayBuffer
from torchrl.data.replay_buffers.samplers import RandomSampler, SamplerWithoutReplacement
from torchrl.envs import EnvBase
from torchrl.modules import AdditiveGaussianModule

COLLECTOR_KINDS = ("sync", "multi_sync")


@dataclass
class CollectorSpec:
    """How data is collected: ``num_envs`` env slots x ``steps_per_env`` steps per batch."""

    num_envs: int = 256
    steps_per_env: int = 64
    kind: str = "sync"
    num_workers: int = 1
    compile_policy: bool = False

    def __post_init__(self) -> None:
        if self.kind not in COLLECTOR_KINDS:
            raise ValueError(f"collector.kind: unknown {self.kind!r}; choose one of {COLLECTOR_KINDS}")
        for name in ("num_envs", "steps_per_env", "num_workers"):
            if getattr(self, name) < 1:
                raise ValueError(f"collector.{name} must be >= 1, got {getattr(self, name)}")
        if self.kind == "sync" and self.num_workers != 1:
            raise ValueError("collector.num_workers > 1 needs collector.kind=multi_sync")

    @property
    def workers(self) -> int:
        return self.num_workers if self.kind == "multi_sync" else 1

    @property
    def frames_per_batch(self) -> int:
        """Frames in one collected batch: workers x B x T."""
        return self.workers * self.num_envs * self.steps_per_env

    def round_frames(self, frames: int) -> int:
        """``frames`` rounded up to a whole number of batches (what the collector will yield)."""
        return -(-max(frames, 0) // self.frames_per_batch) * self.frames_per_batch

    def make(
        self,
        env: EnvBase | Callable[[], EnvBase],
        policy: TensorDictModuleBase,
        *,
        total_frames: int,
        device: str | torch.device = "cpu",
        seed: int = 0,
    ):
        """A ``Collector`` (``sync``, the env keeps its own seed) or ``MultiSyncCollector``
        (``multi_sync``: ``env`` a constructor; the workers' envs are re-seeded apart from ``seed``).
        Random warm-up actions are the trainer's (``algo.init_random_frames``), not the collector's."""
        common = dict(
            frames_per_batch=self.frames_per_batch,
            total_frames=self.round_frames(total_frames),
            device=device,
            storing_device=device,
            auto_register_policy_transforms=False,
        )
        if self.kind == "sync":
            if not isinstance(env, EnvBase):
                env = env()
            return Collector(env, policy, compile_policy=self.compile_policy or None, **common)
        if isinstance(env, EnvBase):
            raise TypeError("collector.kind=multi_sync needs an env constructor (each worker builds its own env)")
        collector = MultiSyncCollector([env] * self.num_workers, policy, cat_results="stack", **common)
        collector.set_seed(seed)
        return collector


def replay_buffer(
    capacity: int, batch_size: int, device: str | torch.device, *, without_replacement: bool = False
) -> TensorDictReplayBuffer:
    """A ``TensorDictReplayBuffer`` over a ``LazyTensorStorage`` on ``device``.

    ``without_replacement`` gives the on-policy minibatch buffer: iterating it is one epoch of
    disjoint minibatches; otherwise samples are uniform with replacement (off-policy replay).
    """
    if capacity < 1 or batch_size < 1:
        raise ValueError(f"replay buffer: capacity ({capacity}) and batch_size ({batch_size}) must be >= 1")
    sampler = SamplerWithoutReplacement(drop_last=True) if without_replacement else RandomSampler()
    return TensorDictReplayBuffer(
        storage=LazyTensorStorage(capacity, device=device), sampler=sampler, batch_size=batch_size
    )


class LinearlyAnnealedGaussian(AdditiveGaussianModule):
    """TorchRL's ``AdditiveGaussianModule`` whose ``step(frames)`` anneals sigma in closed form:
    ``sigma <- max(sigma_end, sigma - frames (sigma_init - sigma_end) / annealing_num_steps)``, the
    value TorchRL's ``step`` reaches by one decrement per frame (a Python loop of ``frames`` tensor
    updates: 66 ms for a batch of 1024 frames)."""

    def step(self, frames: int = 1) -> None:
        if frames < 0:
            raise ValueError(f"frames must be >= 0, got {frames}")
        decrement = frames * (self.sigma_init - self.sigma_end) / self.annealing_num_steps
        self.sigma.copy_(torch.maximum(self.sigma_end, self.sigma - decrement))


def exploration_policy(
    actor: TensorDictModuleBase, action_spec: Bounded, *, sigma_init: float, sigma_end: float, annealing_frames: int
) -> TensorDictSequential:
    """TD3 exploration: ``actor`` + additive Gaussian noise, annealed by ``.step(frames)``.

    The noise acts only under ``ExplorationType.RANDOM`` (the collectors' mode), never in
    deterministic evaluation; actions are clipped back into the box (``safe=True``).
    """
    noise = LinearlyAnnealedGaussian(
        spec=action_spec,
        sigma_init=sigma_init,
        sigma_end=sigma_end,
        annealing_num_steps=max(int(annealing_frames), 1),
        safe=True,
    )
    return TensorDictSequential(actor, noise)
