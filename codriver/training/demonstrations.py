"""Demonstration sets for the imitation loops: loaded from disk or recorded with an expert.

``algo.demonstrations.path`` names a set written by ``codriver.collectors.demonstrations``;
without one, ``frames`` frames are recorded on the training roads by the env's expert
(``source: expert``, ``scenario_expert``) into ``<run dir>/demonstrations``. Demonstrations hold raw observations;
the loops see them through the run's observation normaliser, like every collected batch.
"""

from __future__ import annotations

from pathlib import Path

import torch
from tensordict import TensorDict, TensorDictBase

from codriver.collectors.demonstrations import load_demonstrations, record_demonstrations
from codriver.collectors.humans.experts import ExpertPolicy, scenario_expert
from codriver.keys import ACTION, OBSERVATION

EXPERT_SOURCES = ("expert",)


def expert_policy(env, source: str):
    """The env's scripted expert as a TensorDict policy writing ``ACTION``: the scenario's own
    (``scenario_expert``: the autopilot on race and tor, ``LaneExpert`` on the traffic scenarios)."""
    if source not in EXPERT_SOURCES:
        raise ValueError(f"demonstrations.source: unknown {source!r}; choose one of {EXPERT_SOURCES}")
    return ExpertPolicy(scenario_expert(env))


def demonstration_set(cfg, env, run_dir: Path, scenario: str) -> TensorDictBase:
    """[N] frames of (observation, action) from ``cfg`` (an ``algo.demonstrations`` node)."""
    if cfg.path is not None:
        demos, _ = load_demonstrations(cfg.path)
    else:
        demos, _ = record_demonstrations(
            env,
            expert_policy(env, cfg.source),
            cfg.frames,
            run_dir / "demonstrations",
            {"driver": cfg.source, "scenario": scenario},
            overwrite=True,
        )
    flat = demos.reshape(-1)
    return TensorDict(
        {OBSERVATION: flat.get(OBSERVATION).clone(), ACTION: flat.get(ACTION).clone()}, batch_size=flat.batch_size
    )


def normalize_observations(
    demos: TensorDictBase, obs_norm: tuple[torch.Tensor, torch.Tensor] | None, device: torch.device
) -> TensorDictBase:
    """``demos`` on ``device`` with the observation standardised like the env's ``ObservationNorm``."""
    demos = demos.to(device)
    if obs_norm is not None:
        loc, scale = (t.to(device) for t in obs_norm)
        demos.set(OBSERVATION, (demos.get(OBSERVATION) - loc) / scale)
    return demos
