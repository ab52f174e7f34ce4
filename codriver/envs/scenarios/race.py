"""Race (race paper): laps of a closed track, progress reward eq. (10), Table A.2 penalties."""

from __future__ import annotations

import functools

import torch
from tensordict import tensorclass

from codriver.envs import rewards
from codriver.envs.config import RaceConfig
from codriver.envs.rng import slot_uniform
from codriver.envs.roads import RoadBank
from codriver.envs.scenarios.base import DRAW_SPEED, DRAW_START, DriveState, Scenario, StepResult, procedural_bank
from codriver.envs.sensors import VEHICLE_STATE_NAMES
from codriver.envs.tracks import track_bank

STANDING_START = {"random_start": False, "start_speed_mps": 0.0, "start_speed_min_mps": None}
"""Evaluation episodes: a standing start at the start line, whatever the training starts were."""
TRAIN = {
    "track": None,  # the procedural circuit bank (the evaluation draws from the held-out bank)
    # Starts anywhere on the lap at 25 m/s, so every corner is met at speed from the first batch
    # (with standing starts at the line PPO learned full throttle long before braking).
    "random_start": True,
    "start_speed_mps": 25.0,
    "start_speed_min_mps": None,
    # ABS on: the race paper's car has none, and its peak braking sits just past rear-wheel lock-up;
    # with ideal ABS full pedal brakes hardest (the README says what each variant learned).
    "vehicle_params": {"abs_on": 1.0},
    "circuit_width_m": [7.0, 15.0],  # down to 7 m, as at the real circuits' chicanes
    "circuit_hairpin_probability": 0.1,  # 0.50 hairpins a lap (real circuits 0.62; none: 0.02)
}
"""What ``codriver-train env=race`` trains on (the README's results)."""
PRESETS = {
    "train": TRAIN,
    "paper": {**TRAIN, "vehicle_params": {"abs_on": 0.0}},  # the race paper's car: no ABS
    "eval": {**TRAIN, **STANDING_START},
}


@tensorclass
class RaceState:
    """The race's own state per env slot."""

    laps: torch.Tensor  # [B] int64, completed laps
    lap_start_s: torch.Tensor  # [B] s, when the current lap started
    lap_time_s: torch.Tensor  # [B] s, last completed lap (0 before the first)
    sector_start_s: torch.Tensor  # [B] s, when the current sector started
    sector_times_s: torch.Tensor  # [B, S] s, latest time of each sector (0 before)


class RaceScenario(Scenario):
    """Race paper: laps of a closed track from the start line, reward eq. (10).

    Observation: lidar (``lidar_rays`` ranges /``lidar_scale_m``), then the Table A.4 vehicle state.
    Terminated on a Table A.2 penalty event; truncated at the lap goal (with the finish reward) or
    the time limit. Lap and sector times are interpolated to the moment the line is crossed.
    """

    name = "race"
    config_class = RaceConfig
    default_weights = rewards.RACE_WEIGHTS
    presets = PRESETS
    eval_overrides = STANDING_START
    cfg: RaceConfig

    @classmethod
    def road_bank(cls, cfg: RaceConfig, device) -> RoadBank:
        """The track (built-in name or CSV path) or, with ``track=None``, the procedural circuit bank."""
        if cfg.track is not None:
            return track_bank(cfg.track, device=device)
        return procedural_bank(
            cfg,
            "circuit",
            device,
            min_radius_m=cfg.circuit_min_radius_m,
            handle_fraction=tuple(cfg.circuit_handle_fraction),
            n_anchors=tuple(cfg.circuit_anchors),
            width_m=tuple(cfg.circuit_width_m),
            hairpin_probability=cfg.circuit_hairpin_probability,
        )

    def observation_parts(self):
        return self._lidar_part() + [("vehicle_state", list(VEHICLE_STATE_NAMES))]

    def info_shapes(self) -> dict:
        f, i = torch.float32, torch.int64
        return {
            **self.common_info_shapes(),
            "laps": ((1,), i),
            "lap_time": ((1,), f),
            "sector_times": ((self.cfg.sectors,), f),
        }

    def reset(self, stream, episode):
        cfg = self.cfg
        road = self.draw_road(stream, episode)
        length = self.bank.length_m[road]
        u = slot_uniform(stream, episode, DRAW_START)
        s0 = u * length if cfg.random_start else torch.zeros_like(length)
        speed = cfg.start_speed_mps
        if cfg.start_speed_min_mps is not None:
            u_speed = slot_uniform(stream, episode, DRAW_SPEED)
            speed = cfg.start_speed_min_mps + (speed - cfg.start_speed_min_mps) * u_speed
        drive = self.start(road, s0, speed)
        zeros = torch.zeros_like(s0)
        race = RaceState(
            laps=torch.zeros_like(road),
            lap_start_s=zeros,
            lap_time_s=zeros.clone(),
            sector_start_s=zeros.clone(),
            sector_times_s=zeros[:, None].expand(-1, cfg.sectors).clone(),
            batch_size=road.shape,
        )
        return drive, race

    def observe(self, drive: DriveState, race: RaceState) -> torch.Tensor:
        parts = [self.lidar(drive) / self.cfg.lidar_scale_m] if self.cfg.lidar_rays else []
        return torch.cat(parts + [self.vehicle_state(drive)], -1)

    def info(self, drive: DriveState, race: RaceState) -> dict:
        return {
            **self.common_info(drive),
            "laps": race.laps,
            "lap_time": race.lap_time_s,
            "sector_times": race.sector_times_s,
        }

    def step(self, drive: DriveState, race: RaceState, raw_action: torch.Tensor):
        cfg, dt = self.cfg, self.cfg.dt_s
        new = self.drive(drive, *self.controls(self.clip_action(raw_action)))
        length = self.bank.length_m[new.road_idx]
        ds = new.progress_m - drive.progress_m
        safe_ds = torch.where(ds > 0, ds, 1.0)

        def crossing_time(line_m):  # when progress passed line_m during the step, s
            return drive.time_s + dt * ((line_m - drive.progress_m) / safe_ds).clamp(0.0, 1.0)

        done_laps = torch.floor(new.progress_m.clamp_min(0.0) / length).long()
        new_lap = done_laps > race.laps
        t_lap = crossing_time(done_laps * length)
        sector_m = length / cfg.sectors
        sectors_before = torch.floor(drive.progress_m.clamp_min(0.0) / sector_m).long()
        sectors_now = torch.floor(new.progress_m.clamp_min(0.0) / sector_m).long()
        new_sector = sectors_now > sectors_before
        t_sector = crossing_time(sectors_now * sector_m)
        column = torch.remainder(sectors_before, cfg.sectors)
        hit = new_sector[:, None] & (column[:, None] == torch.arange(cfg.sectors, device=column.device))
        race = RaceState(
            laps=torch.maximum(race.laps, done_laps),
            lap_start_s=torch.where(new_lap, t_lap, race.lap_start_s),
            lap_time_s=torch.where(new_lap, t_lap - race.lap_start_s, race.lap_time_s),
            sector_start_s=torch.where(new_sector, t_sector, race.sector_start_s),
            sector_times_s=torch.where(hit, (t_sector - race.sector_start_s)[:, None], race.sector_times_s),
            batch_size=race.batch_size,
        )

        events = rewards.race_events(
            self.track_position(new),
            new.heading_error_rad,
            ds / dt,
            new.steps,
            drive.episode_return,
            off_track_limit=cfg.off_track_limit,
            backwards_speed_mps=cfg.backwards_speed_mps,
            low_progress_steps=cfg.low_progress_steps,
            stall_speed_mps=cfg.stall_speed_mps,
            stall_grace_steps=cfg.stall_grace_steps,
        )
        finished = race.laps >= cfg.laps
        terms = {
            "progress": rewards.progress_reward(ds),
            "time": torch.full_like(ds, cfg.dt_s),
            "finish": finished.float(),
            **{k: v.float() for k, v in events.items()},
            "action": rewards.action_penalty(raw_action, cfg.action_penalty_scale, cfg.action_penalty_bound),
        }
        reward = rewards.weighted_sum(terms, self.weights)
        new.episode_return = drive.episode_return + reward
        terminated = functools.reduce(torch.logical_or, events.values())  # every race event terminates
        truncated = (finished | (new.steps >= self.max_steps)) & ~terminated
        return new, race, StepResult(reward, terms, self.info(new, race), terminated, truncated)
