"""What a training checkpoint holds and how a run resumes from it (``resume=<run dir>``).

A resumed run continues from ``last.pt`` with the same results as the uninterrupted run, bit for
bit on the same machine and thread count: at every checkpoint boundary the uninterrupted run
resets every env slot (``Trainer._restart_env``), and the resumed run's new collector does the
same reset; the checkpoint holds what that reset and everything after it depend on: the env's
per-slot random streams and episode counters (counter-based RNG, so the reset draws the same
roads and starts), the torch / numpy / python RNG states, networks, losses (target networks
included), optimisers, the observation normaliser, the exploration schedule, the human source
and (off-policy) the replay buffer, besides the frame and iteration counts and the best
evaluation score so far. What is not continued across a checkpoint boundary is the episode each
slot was in: every slot starts a new one there, in both runs. With a ``multi_sync`` collector the
worker processes own their envs: no reset at boundaries and no equivalence guarantee.

Restoring happens in two steps: ``restore`` before the collector exists (counters, modules, env
slots, normaliser, replay buffer), ``restore_policy_side`` after its construction, which runs the
policy once (see there).
"""

from __future__ import annotations

import math
import os
from typing import TYPE_CHECKING, Any

import torch

from codriver.checkpoint import load_checkpoint, rng_state, save_checkpoint, set_rng_state

if TYPE_CHECKING:
    from codriver.training.common import Trainer


def checkpoint_state(trainer: Trainer) -> dict[str, Any]:
    """Everything a resumed run needs besides the replay buffer (``Trainer.checkpointed_buffer``);
    ``policy`` is also what ``codriver-eval`` loads."""
    return {
        "frames": trainer.frames,
        "iteration": trainer.iteration,
        "best_score": trainer.best_score,
        "rng": rng_state(),
        "obs_norm": trainer.obs_norm,
        "policy": trainer.eval_policy.state_dict(),
        "modules": trainer.modules_state(),
        "human": None
        if trainer.human is None
        else {"source": trainer.human.state_dict(), "expert": trainer.expert.state_dict()},
        "env_slots": trainer.env.base_env.slot_state(),
    }


def new_best(last_eval: dict[str, float], frames: int, best_metric: str, best_score: float) -> float | None:
    """The score of ``best_metric`` (``eval/<name>``, higher is better; ``-eval/<name>``: lower is
    better, the score is its negative, e.g. ``-eval/lap_time_ratio``) in ``last_eval`` when that
    evaluation ran at ``frames`` and its finite score beats ``best_score``; else None."""
    sign = -1.0 if best_metric.startswith("-") else 1.0
    score = sign * last_eval.get(best_metric.removeprefix("-").removeprefix("eval/"), math.nan)
    if last_eval.get("frames") == frames and math.isfinite(score) and score > best_score:
        return score
    return None


def save_best(trainer: Trainer) -> None:
    """``best.pt`` at once when the evaluation just run beat the best score (``new_best``), so an
    evaluation that falls between two checkpoints is not lost (atomic, ``codriver.checkpoint``)."""
    score = new_best(trainer.last_eval, trainer.frames, trainer.cfg.checkpoint.best_metric, trainer.best_score)
    if score is not None:
        trainer.best_score = score
        save_checkpoint(trainer.run_dir, checkpoint_state(trainer), "best")


def save(trainer: Trainer) -> None:
    """``last.pt`` (with the replay buffer, if any), and ``best.pt`` too as long as no evaluation has
    had a finite score (a lap-time metric before the first lap); both atomic."""
    state = checkpoint_state(trainer)
    save_checkpoint(trainer.run_dir, state, "last", replay_buffer=trainer.checkpointed_buffer())
    if trainer.best_score == -math.inf:
        save_checkpoint(trainer.run_dir, state, "best")


def restore(trainer: Trainer, run_dir: str | os.PathLike) -> dict[str, Any]:
    """Load ``<run_dir>/checkpoints/last.pt`` into ``trainer`` (replay buffer included); returns the
    state that ``restore_policy_side`` applies once the collector is built."""
    state = load_checkpoint(run_dir, "last", replay_buffer=trainer.checkpointed_buffer(), map_location=trainer.device)
    obs_norm = state["obs_norm"]
    if (obs_norm is None) != (trainer.obs_norm is None):
        raise ValueError(f"resume={run_dir}: obs_norm.enabled differs from the checkpointed run")
    if obs_norm is not None:
        trainer.set_obs_norm(obs_norm)
    trainer.frames, trainer.iteration, trainer.best_score = state["frames"], state["iteration"], state["best_score"]
    trainer.load_modules_state(state["modules"])
    trainer.env.base_env.load_slot_state(state["env_slots"])
    return state


def restore_policy_side(trainer: Trainer, state: dict[str, Any]) -> None:
    """After the collector's construction, which runs the policy once (drawing random numbers and
    stepping the human source): restore the RNG and the human as checkpointed.

    The uninterrupted run's first step after the checkpoint starts a new episode in every slot and
    draws the human's per-episode randoms from its checkpointed generator; here ``HumanGuidance``
    sees no episode change (the construction call saw the same episodes), so the episode start is
    made explicitly, with the generator rewound to the checkpointed state so that the first step
    draws what the uninterrupted run draws.
    """
    if trainer.human is not None:
        trainer.human.load_state_dict(state["human"]["source"])
        trainer.expert.load_state_dict(state["human"]["expert"])
        trainer.human.reset(torch.ones(trainer.env.batch_size, dtype=torch.bool, device=trainer.device))
        if trainer.human.generator is not None:
            trainer.human.generator.set_state(state["human"]["source"]["generator"])
    set_rng_state(state["rng"])
