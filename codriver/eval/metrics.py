"""Deterministic evaluation runs: one episode per env slot, metrics from the rollout.

``evaluate(policy, env, max_steps)`` rolls the batched env out under
``ExplorationType.DETERMINISTIC`` (the TanhNormal mean, no exploration noise) from a fresh reset
and keeps, for every slot, its *first* episode (the steps up to and including its first ``done``).
``episode_metrics`` turns that rollout into per-episode figures:

- ``return``: sum of rewards; ``length``: steps; ``finished``: the episode ended (done) within
  ``max_steps``; ``terminated``: it ended by termination (off track, wrong way, collision...);
- every scenario fact ``("next", "info", name)`` [B, T, 1] at the episode's last step (laps, lap
  time, progress, average speed, ...), so new facts of a scenario appear without code here; the
  coded TOR facts ``outcome`` and ``reaction_method`` become one indicator per category;
- race: ``lap_completed`` (laps >= 1), ``lap_time_s`` (NaN where no lap was completed) and
  ``ended_<event>`` for each termination event of ``rewards.RACE_EVENTS`` (1 where that event
  ended the episode: what to look at when a policy fails on a new track); ``race_metrics`` adds
  each episode's ``reference_lap_time_s`` (its circuit's centre-line reference lap) and
  ``lap_time_ratio``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase, ExplorationType, set_exploration_type

from codriver.envs import OUTCOMES, REACTION_METHODS
from codriver.envs.rewards import RACE_EVENTS
from codriver.keys import DONE, INFO, NEXT, REWARD, TERMINATED, reward_term

CATEGORIES = {"outcome": OUTCOMES, "reaction_method": REACTION_METHODS}
"""Integer-coded TOR facts, reported as one indicator per category (``outcome_reached_end`` is the
positive-outcome rate once averaged)."""


def evaluate(
    policy,
    env: EnvBase,
    max_steps: int,
    seed: int | None = None,
    on_step: Callable[[EnvBase, TensorDictBase], None] | None = None,
) -> tuple[TensorDictBase, dict]:
    """Roll ``env`` out for ``max_steps`` with the deterministic ``policy``.

    Returns the rollout ``[B, T]`` and the cars' poses after every step (``x_m``, ``y_m``,
    ``yaw_rad``, ``speed_mps``: [B, T]) with ``road_idx`` [B], read from the ``DrivingEnv``'s
    state, for plots and Foxglove scenes. ``on_step(base_env, next_td)`` is called after every
    step with that step's "next" entries (``done`` at the root), e.g. to render frames; a slot
    whose episode has ended is no longer stepped.
    """
    if seed is not None:
        env.set_seed(seed)
    base = getattr(env, "base_env", env)
    steps: list[torch.Tensor] = []

    def record(_env, _td) -> None:
        car = base.drive_state.vehicle
        steps.append(torch.stack([car.x_m, car.y_m, car.yaw_rad, car.vx_mps], -1))
        if on_step is not None:
            on_step(base, _td)

    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        first = env.reset()
        road_idx = base.drive_state.road_idx.clone()
        rollout = env.rollout(
            max_steps,
            policy,
            break_when_any_done=False,
            break_when_all_done=True,
            auto_cast_to_device=True,
            callback=record,
            auto_reset=False,
            tensordict=first,
        )
    if len(steps) < rollout.shape[1]:  # rollout() skips the callback after its last step
        record(env, rollout[:, -1].get(NEXT))
    stacked = torch.stack(steps[: rollout.shape[1]], 1)  # [B, T, 4]
    poses = {name: stacked[..., i] for i, name in enumerate(("x_m", "y_m", "yaw_rad", "speed_mps"))}
    poses["road_idx"] = road_idx
    return rollout, poses


def first_episode_mask(rollout: TensorDictBase) -> torch.Tensor:
    """[B, T] bool: steps of each slot's first episode (up to and including its first done)."""
    done = rollout.get((NEXT, DONE)).squeeze(-1)
    dones_before = done.long().cumsum(-1) - done.long()
    return dones_before == 0


def at_step(value: torch.Tensor, step: torch.Tensor) -> torch.Tensor:
    """[B]: each slot's entry of ``value`` [B, T, 1] at its own time ``step`` [B]."""
    return value.squeeze(-1).gather(-1, step[:, None]).squeeze(-1)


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
            at_end = at_step(value, last)
            if label in CATEGORIES:
                for code, category in enumerate(CATEGORIES[label]):
                    metrics[f"{label}_{category}"] = (at_end == code).float()
                continue
            metrics[label] = at_end.float()
    for event in RACE_EVENTS:
        term = rollout.get(reward_term(event), None)
        if term is not None:
            metrics[f"ended_{event}"] = ((at_step(term, last) != 0) & done.any(-1)).float()
    if "laps" in metrics:
        metrics["lap_completed"] = (metrics["laps"] >= 1).float()
        if "lap_time" in metrics:
            metrics["lap_time_s"] = torch.where(
                metrics["laps"] >= 1, metrics["lap_time"], torch.full_like(metrics["lap_time"], math.nan)
            )
    return metrics


def add_lap_time_ratio(metrics: dict[str, torch.Tensor], reference_lap_time_s) -> dict[str, torch.Tensor]:
    """``metrics`` with ``lap_time_ratio`` = ``lap_time_s`` / the track's reference lap time (a
    float, or [B] per episode; ``codriver.eval.reference``: 1.0 is the point-mass limit on the
    centre line; NaN where no lap was completed); unchanged where there is no lap time."""
    if "lap_time_s" not in metrics:
        return metrics
    return {**metrics, "lap_time_ratio": metrics["lap_time_s"] / reference_lap_time_s}


def race_metrics(env: EnvBase, rollout: TensorDictBase, road_idx: torch.Tensor) -> dict[str, torch.Tensor]:
    """``episode_metrics`` and, where the env's roads are circuits, each episode's centre-line
    ``reference_lap_time_s`` (its road's, ``road_idx`` [B] from ``evaluate``) and ``lap_time_ratio``."""
    from codriver.eval.reference import PointMass, road_reference_lap_times_s

    metrics = episode_metrics(rollout)
    scenario = getattr(getattr(env, "base_env", env), "scenario", None)
    if "lap_time_s" not in metrics or scenario is None:
        return metrics
    try:
        car = PointMass.of(scenario.params)
    except ValueError:  # cars that differ across the env slots (randomised): no one reference
        return metrics
    per_episode = road_reference_lap_times_s(scenario.bank, car, road_idx.cpu().numpy())
    if per_episode is None:
        return metrics
    reference_s = torch.as_tensor(per_episode, dtype=torch.float32, device=metrics["lap_time_s"].device)
    return {**add_lap_time_ratio(metrics, reference_s), "reference_lap_time_s": reference_s}


def summarize_metrics(metrics: dict[str, torch.Tensor]) -> dict[str, float]:
    """Means over episodes (NaN entries ignored: a lap time only counts completed laps)."""
    out = {}
    for name, value in metrics.items():
        value = value.float()
        finite = value[~torch.isnan(value)]
        out[name] = float(finite.mean()) if finite.numel() else math.nan
    return out


def road_polylines(bank) -> list[np.ndarray]:
    """Per road of a ``RoadBank``: [3, P_r, 2] m, its centre line, left and right edges."""
    roads = []
    for r in range(bank.x_m.shape[0]):
        p = int(bank.n_points[r])
        lines = [
            (bank.x_m[r, :p], bank.y_m[r, :p]),
            (bank.left_x_m[r, :p], bank.left_y_m[r, :p]),
            (bank.right_x_m[r, :p], bank.right_y_m[r, :p]),
        ]
        roads.append(torch.stack([torch.stack(xy, -1) for xy in lines]).cpu().numpy())
    return roads


def scene_arrays(env: EnvBase, rollout: TensorDictBase, poses: dict, episodes: int) -> dict:
    """Keyword arguments of ``codriver.logger.scenes.write_scene_file`` for the first ``episodes``
    evaluation episodes: every road of the bank (centre line, left and right edges), the cars'
    paths, headings and speeds, the steps of each first episode, and its return / laps."""
    base = getattr(env, "base_env", env)
    bank = base.scenario.bank
    n = min(episodes, rollout.shape[0])
    roads = road_polylines(bank)
    metrics = episode_metrics(rollout[:n])
    meta = [{name: float(value[i]) for name, value in metrics.items()} for i in range(n)]
    return {
        "roads_xy": roads,
        "trajectories_xy": torch.stack([poses["x_m"][:n], poses["y_m"][:n]], -1).cpu().numpy(),
        "yaw_rad": poses["yaw_rad"][:n].cpu().numpy(),
        "speed_mps": poses["speed_mps"][:n].cpu().numpy(),
        "valid": first_episode_mask(rollout[:n]).cpu().numpy(),
        "road_index": poses["road_idx"][:n].cpu().numpy(),
        "closed_roads": bool(bank.closed.all()),
        "dt_s": float(base.scenario.cfg.dt_s),
        "episode_metadata": meta,
    }
