"""Deterministic evaluation runs: one episode per env slot, metrics from the rollout.

``evaluate(policy, env, max_steps)`` rolls the batched env out under
``ExplorationType.DETERMINISTIC`` (the TanhNormal mean, no exploration noise) from a fresh reset
and keeps, for every slot, its *first* episode (the steps up to and including its first ``done``).
``episode_metrics`` turns that rollout into per-episode figures:

- ``return``: sum of rewards; ``length``: steps; ``finished``: the episode ended (done) within
  ``max_steps``; ``terminated``: it ended by termination (off track, wrong way, collision...);
- every scenario fact ``("next", "info", name)`` at the episode's last step (laps, lap time,
  progress, TOR outcome, average speed, ...), so new facts of a scenario appear without code here;
- race: ``lap_completed`` (laps >= 1) and ``lap_time_s`` (NaN where no lap was completed).
"""
from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase, ExplorationType, set_exploration_type

from codriver.keys import DONE, INFO, NEXT, REWARD, TERMINATED


def evaluate(policy, env: EnvBase, max_steps: int, seed: int | None = None) -> TensorDictBase:
    """Roll ``env`` out for ``max_steps`` with the deterministic ``policy``; returns ``[B, T]``."""
    if seed is not None:
        env.set_seed(seed)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        return env.rollout(max_steps, policy, break_when_any_done=False, break_when_all_done=True,
                           auto_cast_to_device=True)


def first_episode_mask(rollout: TensorDictBase) -> torch.Tensor:
    """[B, T] bool: steps of each slot's first episode (up to and including its first done)."""
    done = rollout.get((NEXT, DONE)).squeeze(-1)
    dones_before = done.long().cumsum(-1) - done.long()
    return dones_before == 0


def episode_metrics(rollout: TensorDictBase) -> dict[str, torch.Tensor]:
    """Per-episode metrics [B] of the first episode in every slot (see the module docstring)."""
    valid = first_episode_mask(rollout)
    done = rollout.get((NEXT, DONE)).squeeze(-1) & valid
    length = valid.sum(-1)
    last = (length - 1).clamp_min(0)
    metrics = {
        "return": (rollout.get((NEXT, REWARD)).squeeze(-1) * valid).sum(-1),
        "length": length.float(),
        "finished": done.any(-1).float(),
        "terminated": (rollout.get((NEXT, TERMINATED)).squeeze(-1) & done).any(-1).float(),
    }
    info = rollout.get((NEXT, INFO), None)
    if info is not None:
        for name in info.keys(include_nested=True, leaves_only=True):
            value = info.get(name)
            if value.ndim != 3 or value.shape[-1] != 1:
                continue
            label = name if isinstance(name, str) else "/".join(name)
            at_end = value.squeeze(-1).gather(-1, last[:, None]).squeeze(-1)
            metrics[label] = at_end.float()
    if "laps" in metrics:
        metrics["lap_completed"] = (metrics["laps"] >= 1).float()
        if "lap_time" in metrics:
            metrics["lap_time_s"] = torch.where(metrics["laps"] >= 1, metrics["lap_time"],
                                                torch.full_like(metrics["lap_time"], math.nan))
    return metrics


def summarize_metrics(metrics: dict[str, torch.Tensor]) -> dict[str, float]:
    """Means over episodes (NaN entries ignored: a lap time only counts completed laps)."""
    out = {}
    for name, value in metrics.items():
        value = value.float()
        finite = value[~torch.isnan(value)]
        out[name] = float(finite.mean()) if finite.numel() else math.nan
    return out
