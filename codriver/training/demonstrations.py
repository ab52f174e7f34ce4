"""Demonstration sets for the imitation loops: loaded from disk or recorded with an expert.

``algo.demonstrations.path`` names a set written by ``codriver.collectors.demonstrations``, or a
directory of such sets, one per participant (the take-over study), of which every set but the one
whose ``driver`` is ``held_out`` is used (a leave-one-out fold); without a path, ``frames`` frames
are recorded on the training roads by the env's expert (``source: expert``, ``scenario_expert``)
into ``<run dir>/demonstrations``, with DART noise on the executed action if ``noise_std`` > 0 (the
label is then the expert's own action). Demonstrations hold raw observations;
the loops see them through the run's observation normaliser, like every collected batch.
"""

from __future__ import annotations

from pathlib import Path

import torch
from tensordict import TensorDict, TensorDictBase

from codriver.collectors.demonstration_stream import is_demonstration_stream
from codriver.collectors.demonstrations import METADATA_FILE, load_demonstrations, record_demonstrations
from codriver.collectors.humans.experts import ExpertPolicy, scenario_expert
from codriver.keys import ACTION, EXPERT_ACTION, OBSERVATION

EXPERT_SOURCES = ("expert",)


def expert_policy(env, source: str, noise_std: float = 0.0, seed: int = 0):
    """The env's scripted expert as a TensorDict policy writing ``ACTION``: the scenario's own
    (``scenario_expert``: the autopilot on race and tor, ``LaneExpert`` on the traffic scenarios),
    executing its action with DART noise of ``noise_std`` (``ExpertPolicy``)."""
    if source not in EXPERT_SOURCES:
        raise ValueError(f"demonstrations.source: unknown {source!r}; choose one of {EXPERT_SOURCES}")
    return ExpertPolicy(scenario_expert(env), noise_std=noise_std, action_spec=env.action_spec_unbatched, seed=seed)


def demonstration_set(cfg, env, run_dir: Path, scenario: str, seed: int = 0) -> TensorDictBase:
    """[N] frames of (observation, action) from ``cfg`` (an ``algo.demonstrations`` node); ``seed`` seeds
    the DART noise of a recording."""
    held_out = cfg.get("held_out")
    if cfg.path is not None and (Path(cfg.path) / METADATA_FILE).is_file():
        if held_out is not None:
            raise ValueError(
                f"algo.demonstrations.held_out={held_out}: {cfg.path} is one demonstration set, not a directory "
                f"of participants' sets"
            )
        demos, _ = load_demonstrations(cfg.path)
    elif cfg.path is not None:
        fold = fold_demonstrations(cfg.path, held_out).values()
        demos = torch.cat([d.reshape(-1).select(OBSERVATION, ACTION) for d in fold])
    else:
        demos, _ = record_demonstrations(
            env,
            expert_policy(env, cfg.source, cfg.noise_std, seed=seed),
            cfg.frames,
            run_dir / "demonstrations",
            {"driver": cfg.source, "scenario": scenario},
            overwrite=True,
        )
    flat = demos.reshape(-1)
    label = EXPERT_ACTION if EXPERT_ACTION in flat.keys(True) else ACTION
    return TensorDict(
        {OBSERVATION: flat.get(OBSERVATION).clone(), ACTION: flat.get(label).clone()}, batch_size=flat.batch_size
    )


def fold_demonstrations(directory: str | Path, held_out: str | None) -> dict[str, TensorDictBase]:
    """The demonstration sets under ``directory`` (one per sub-directory: a recorded set or a person's
    stream) by driver, but ``held_out``'s.

    A leave-one-out fold trains on these; ``held_out`` must name one of the drivers (a typo would
    otherwise silently train on everyone)."""
    directory = Path(directory)
    sets = (
        sorted(p for p in directory.iterdir() if (p / METADATA_FILE).is_file() or is_demonstration_stream(p))
        if directory.is_dir()
        else []
    )
    if not sets:
        raise FileNotFoundError(f"algo.demonstrations.path={directory}: no demonstration set in it or under it")
    by_driver = {}
    for path in sets:
        demos, metadata = load_demonstrations(path)
        by_driver[str(metadata["driver"])] = demos
    if held_out is not None and held_out not in by_driver:
        raise ValueError(
            f"algo.demonstrations.held_out={held_out}: no such driver under {directory}: {sorted(by_driver)}"
        )
    return {driver: demos for driver, demos in by_driver.items() if driver != held_out}


def normalize_observations(
    demos: TensorDictBase, obs_norm: tuple[torch.Tensor, torch.Tensor] | None, device: torch.device
) -> TensorDictBase:
    """``demos`` on ``device`` with the observation standardised like the env's ``ObservationNorm``."""
    demos = demos.to(device)
    if obs_norm is not None:
        loc, scale = (t.to(device) for t in obs_norm)
        demos.set(OBSERVATION, (demos.get(OBSERVATION) - loc) / scale)
    return demos
