"""make_env: a DrivingEnv for a scenario name and config overrides."""

from __future__ import annotations

import torch

from codriver.envs import vehicle
from codriver.envs.config import RaceConfig, ScenarioConfig, build_config
from codriver.envs.env import DrivingEnv
from codriver.envs.roads import HELDOUT_SEED_OFFSET, RoadBank, make_road_bank
from codriver.envs.scenarios import SCENARIOS
from codriver.envs.tracks import track_bank

VEHICLE_PRESETS = {"race_car": vehicle.race_car, "road_car": vehicle.road_car}


def make_env(scenario: str, batch_size: int = 1, device="cpu", seed: int = 0,
             **overrides) -> DrivingEnv:
    """A ``DrivingEnv`` of ``batch_size`` cars for ``scenario`` "race" or "tor".

    ``overrides`` set fields of the scenario's config (``RaceConfig`` / ``TorConfig``), e.g.
    ``track="sprint"`` or ``track="path/to/track.csv"`` (race; ``track=None`` drives the procedural
    circuit bank), ``lidar_rays=20``, ``action_layout="accelerate_brake"``,
    ``vehicle="road_car"``, ``vehicle_params={"mass_kg": 1300.0}``, ``road_bank_size=16``,
    ``heldout=True``, ``compile=True``. An unknown field raises naming it.

    Examples:
        >>> env = make_env("race", batch_size=4, track="sprint")
        >>> env.rollout(3, break_when_any_done=False)["next", "info", "progress"].shape
        torch.Size([4, 3, 1])
    """
    cfg = build_config(scenario, **overrides)
    device = torch.device(device)
    bank = road_bank(cfg, device)
    if cfg.vehicle not in VEHICLE_PRESETS:
        raise ValueError(f"vehicle must be one of {sorted(VEHICLE_PRESETS)}, got {cfg.vehicle!r}")
    params = VEHICLE_PRESETS[cfg.vehicle](**cfg.vehicle_params).to(device)
    return DrivingEnv(SCENARIOS[scenario](cfg, bank, params), batch_size=batch_size, seed=seed,
                      compile_step=cfg.compile)


def road_bank(cfg: ScenarioConfig, device) -> RoadBank:
    """The scenario's roads: the race track (built-in name or CSV path) or a procedural bank of
    circuits (race with ``track=None``) or open roads (tor), training or held-out seed."""
    if isinstance(cfg, RaceConfig) and cfg.track is not None:
        return track_bank(cfg.track, device=device)
    kind = "circuit" if isinstance(cfg, RaceConfig) else "open"
    seed = cfg.road_bank_seed + (HELDOUT_SEED_OFFSET if cfg.heldout else 0)
    first_id = cfg.road_bank_size if cfg.heldout else 0
    shape = ({"min_radius_m": cfg.circuit_min_radius_m, "handle_fraction": tuple(cfg.circuit_handle_fraction),
              "n_anchors": tuple(cfg.circuit_anchors), "width_m": tuple(cfg.circuit_width_m),
              "hairpin_probability": cfg.circuit_hairpin_probability} if isinstance(cfg, RaceConfig) else {})
    return make_road_bank(kind, cfg.road_bank_size, seed, first_id=first_id, device=device,
                          length_m=tuple(cfg.road_length_m), **shape)
