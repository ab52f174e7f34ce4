"""Scenarios: race (closed track, laps; race paper 004) and tor (open road, autopilot, take-over
request; thesis 002). Each builds initial states for resets and decides rewards, termination and
the facts reported under ("next", "info", ...).

A scenario's ``step(drive, task, action)``, ``observe(drive, task)`` and ``reset(stream, episode)``
are pure functions of batched state (``DriveState`` plus the scenario's own ``RaceState`` / ``TorState``) with the road
bank, the car and the config as constants, so ``DrivingEnv`` can ``torch.compile`` them whole.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import torch
from tensordict import tensorclass

from codriver.envs import rewards
from codriver.envs.autopilot import Autopilot, AutopilotParams
from codriver.envs.config import ACTION_BOUNDS, ACTION_LAYOUTS, RaceConfig, ScenarioConfig, TorConfig
from codriver.envs.dynamics import step_vehicle
from codriver.envs.frenet import arc_length_delta, frenet_project, point_at_s
from codriver.envs.rng import slot_uniform
from codriver.envs.roads import RoadBank
from codriver.envs.sensors import (TOR_STATE_NAMES, VEHICLE_STATE_NAMES, edge_segments, gather_window,
                                   lidar_ranges,
                                   probe_offsets, ray_angles_rad, road_probes, tor_state_features,
                                   vehicle_state_features, window_vertices)
from codriver.envs.vehicle import VehicleParams, VehicleState

REACTION_METHODS = ("none", "accelerator", "brake", "steering")
"""("next", "info", "reaction_method") codes: index into this tuple."""
OUTCOMES = ("running", "reached_end", "off_road", "time_limit")
"""("next", "info", "outcome") codes: index into this tuple."""
_DRAW_ROAD, _DRAW_START, _DRAW_TOR, _DRAW_SPEED = 0, 1, 2, 3


@tensorclass
class DriveState:
    """What every scenario tracks per env slot; all [B]."""

    vehicle: VehicleState
    road_idx: torch.Tensor  # [B] int64, row of the road bank
    vertex_idx: torch.Tensor  # [B] int64, start vertex of the car's centre-line segment
    s_m: torch.Tensor  # [B] m, arc length of the car's foot point on the centre line
    d_m: torch.Tensor  # [B] m, lateral offset from the centre line, positive left
    heading_error_rad: torch.Tensor  # [B] rad, yaw minus road heading
    progress_m: torch.Tensor  # [B] m along the centre line since the episode start (signed)
    time_s: torch.Tensor  # [B] s since the episode start
    steps: torch.Tensor  # [B] int64 control steps since the episode start
    episode_return: torch.Tensor  # [B] sum of rewards so far


@tensorclass
class RaceState:
    laps: torch.Tensor  # [B] int64, completed laps
    lap_start_s: torch.Tensor  # [B] s, when the current lap started
    lap_time_s: torch.Tensor  # [B] s, last completed lap (0 before the first)
    sector_start_s: torch.Tensor  # [B] s, when the current sector started
    sector_times_s: torch.Tensor  # [B, S] s, latest time of each sector (0 before)


@tensorclass
class TorState:
    tor_at_m: torch.Tensor  # [B] m of progress at which the take-over request fires
    tor_issued: torch.Tensor  # [B] bool
    tor_time_s: torch.Tensor  # [B] s, episode time of the request (0 before)
    tor_position_m: torch.Tensor  # [B] m, progress where it was issued (0 before)
    reaction_time_s: torch.Tensor  # [B] s from the request to the first input (-1: none yet)
    reaction_method: torch.Tensor  # [B] int64 index into REACTION_METHODS
    throttle_on: torch.Tensor  # [B] bool, the autopilot's speed-band hysteresis
    distance_m: torch.Tensor  # [B] m driven (integral of speed)
    post_tor_distance_m: torch.Tensor  # [B] m driven since the request
    outcome: torch.Tensor  # [B] int64 index into OUTCOMES


class StepResult(NamedTuple):
    """What a step decides besides the new state (the observation is ``observe(drive, task)``)."""

    reward: torch.Tensor  # [B]
    terms: dict  # name -> [B] unweighted reward terms
    info: dict  # name -> [B] or [B, k]
    terminated: torch.Tensor  # [B] bool
    truncated: torch.Tensor  # [B] bool


class Scenario:
    """What the race and take-over scenarios share: the car, the road bank, the action layout,
    driving one control step, the lidar and the vehicle-state vector."""

    name = ""
    default_weights: dict = {}

    def __init__(self, cfg: ScenarioConfig, bank: RoadBank, params: VehicleParams):
        self.cfg, self.bank, self.params = cfg, bank, params
        device = bank.device
        self.action_names = ACTION_LAYOUTS[cfg.action_layout]
        self.action_low = torch.tensor([ACTION_BOUNDS[n][0] for n in self.action_names], device=device)
        self.action_high = torch.tensor([ACTION_BOUNDS[n][1] for n in self.action_names], device=device)
        unknown = sorted(set(cfg.reward_weights) - set(self.default_weights))
        if unknown:
            raise ValueError(f"unknown reward term(s) {unknown} in reward_weights; "
                             f"{self.name} terms: {list(self.default_weights)}")
        self.weights = {**self.default_weights, **{k: float(v) for k, v in cfg.reward_weights.items()}}
        self.max_steps = int(round(cfg.max_time_s / cfg.dt_s))
        ds_min = float(bank.ds_m.min())
        if cfg.lidar_rays:
            angles = ray_angles_rad(cfg.lidar_rays, cfg.lidar_fov_deg).to(device)
            self.ray_cos, self.ray_sin = torch.cos(angles), torch.sin(angles)
            ahead_m = cfg.lidar_ahead_m or cfg.lidar_range_m
            self.lidar_back = int(math.ceil(cfg.lidar_back_m / ds_min))
            self.lidar_width = self.lidar_back + int(math.ceil(ahead_m / ds_min)) + 1

    # -- layout ---------------------------------------------------------------------------------
    def observation_layout(self) -> dict[str, slice]:
        """Column slices of the flat observation, in order."""
        layout, start = {}, 0
        for part, names in self.observation_parts():
            layout[part] = slice(start, start + len(names))
            start += len(names)
        return layout

    def observation_names(self) -> list[str]:
        """The name of every observation column."""
        return [n for _, names in self.observation_parts() for n in names]

    def observation_parts(self) -> list[tuple[str, list[str]]]:
        raise NotImplementedError

    def _lidar_part(self) -> list[tuple[str, list[str]]]:
        n = self.cfg.lidar_rays
        return [("lidar", [f"lidar_{k}" for k in range(n)])] if n else []

    # -- actions --------------------------------------------------------------------------------
    def controls(self, action: torch.Tensor):
        """(steer_cmd, throttle, brake) [B] from an action [B, A] of the config's layout."""
        if self.cfg.action_layout == "throttle_brake":
            pedal = action[:, 1]
            return action[:, 0], pedal.clamp_min(0.0), (-pedal).clamp_min(0.0)
        return action[:, 0], action[:, 1], action[:, 2]

    def layout_action(self, steer, throttle, brake) -> torch.Tensor:
        """[B, A] action of the config's layout that gives these controls."""
        if self.cfg.action_layout == "throttle_brake":
            return torch.stack([steer, throttle - brake], -1)
        return torch.stack([steer, throttle, brake], -1)

    def clip_action(self, action: torch.Tensor) -> torch.Tensor:
        return torch.minimum(torch.maximum(action, self.action_low), self.action_high)

    # -- shared pieces --------------------------------------------------------------------------
    def start(self, road_idx, s0_m, speed_mps) -> DriveState:
        """Cars at rest heading along the centre line at arc length ``s0_m`` (or rolling at
        ``speed_mps``); [B] each."""
        x, y, heading, idx = point_at_s(self.bank, road_idx, s0_m)
        zeros = torch.zeros_like(s0_m)
        car = VehicleState.rolling(x, y, heading, zeros + speed_mps, self.params)
        return DriveState(vehicle=car, road_idx=road_idx, vertex_idx=idx, s_m=s0_m, d_m=zeros,
                          heading_error_rad=zeros.clone(), progress_m=zeros.clone(),
                          time_s=zeros.clone(), steps=torch.zeros_like(road_idx),
                          episode_return=zeros.clone(), batch_size=road_idx.shape)

    def draw_road(self, stream, episode) -> torch.Tensor:
        n_roads = self.bank.batch_size[0]
        u = slot_uniform(stream, episode, _DRAW_ROAD)
        return (u * n_roads).long().clamp(max=n_roads - 1)

    def drive(self, state: DriveState, steer, throttle, brake) -> DriveState:
        """One control step: vehicle dynamics, then the windowed Frenet projection and progress."""
        cfg, bank = self.cfg, self.bank
        car = step_vehicle(state.vehicle, steer, throttle, brake, self.params, cfg.dt_s, cfg.substeps)
        road = state.road_idx
        s, d, heading_error, idx = frenet_project(bank, road, car.x_m, car.y_m, car.yaw_rad,
                                                  state.vertex_idx, cfg.frenet_window)
        ds = arc_length_delta(s, state.s_m, bank.length_m[road], bank.closed[road])
        return DriveState(vehicle=car, road_idx=road, vertex_idx=idx, s_m=s, d_m=d,
                          heading_error_rad=heading_error, progress_m=state.progress_m + ds,
                          time_s=(state.steps + 1).to(torch.float32) * cfg.dt_s, steps=state.steps + 1,
                          episode_return=state.episode_return, batch_size=state.batch_size)

    def track_position(self, state: DriveState) -> torch.Tensor:
        """[B] lateral offset over the half width on that side (TORCS trackPos)."""
        flat = state.road_idx * self.bank.x_m.shape[1] + state.vertex_idx
        return rewards.track_position(state.d_m, torch.take(self.bank.width_left_m, flat),
                                      torch.take(self.bank.width_right_m, flat))

    def lidar(self, state: DriveState) -> torch.Tensor:
        """[B, R] lidar ranges, m, against the edges of a window around the car."""
        bank, road, car = self.bank, state.road_idx, state.vehicle
        idx = window_vertices(state.vertex_idx - self.lidar_back, self.lidar_width,
                              bank.n_points[road], bank.closed[road])
        segments = edge_segments(bank.left_x_m, bank.left_y_m, bank.right_x_m, bank.right_y_m,
                                 road[:, None] * bank.x_m.shape[1] + idx)
        return lidar_ranges(car.x_m, car.y_m, car.yaw_rad, *segments, self.ray_cos, self.ray_sin,
                            self.cfg.lidar_range_m)

    def vehicle_state(self, state: DriveState) -> torch.Tensor:
        """[B, 9] the race paper's Table A.4 vector (``sensors.VEHICLE_STATE_NAMES``)."""
        car, r = state.vehicle, self.params.wheel_radius_m
        return vehicle_state_features(car.omega_front_radps * r, car.omega_rear_radps * r,
                                      state.progress_m / self.bank.length_m[state.road_idx],
                                      state.heading_error_rad, car.vx_mps, car.vy_mps,
                                      car.yaw_rate_radps, car.ax_mps2, car.ay_mps2)

    def common_info(self, state: DriveState) -> dict:
        car = state.vehicle
        return {"progress": state.progress_m, "time": state.time_s,
                "speed": torch.sqrt(car.vx_mps * car.vx_mps + car.vy_mps * car.vy_mps),
                "track_position": self.track_position(state),
                "track_length": self.bank.length_m[state.road_idx],
                "road_id": self.bank.road_id[state.road_idx]}


class RaceScenario(Scenario):
    """Race paper (004): laps of a closed track from the start line, reward eq. (10).

    Observation: lidar (``lidar_rays`` ranges /``lidar_scale_m``), then the Table A.4 vehicle state.
    Terminated on a Table A.2 penalty event; truncated at the lap goal (with the finish reward) or
    the time limit. Lap and sector times are interpolated to the moment the line is crossed.
    """

    name = "race"
    default_weights = rewards.RACE_WEIGHTS
    cfg: RaceConfig

    def observation_parts(self):
        return self._lidar_part() + [("vehicle_state", list(VEHICLE_STATE_NAMES))]

    def info_shapes(self) -> dict:
        """name -> (trailing shape, dtype) of every ("next", "info", name) entry."""
        f, i = torch.float32, torch.int64
        return {"progress": ((1,), f), "time": ((1,), f), "speed": ((1,), f),
                "track_position": ((1,), f), "track_length": ((1,), f), "road_id": ((1,), i),
                "laps": ((1,), i), "lap_time": ((1,), f), "sector_times": ((self.cfg.sectors,), f)}

    def reset(self, stream, episode):
        cfg = self.cfg
        road = self.draw_road(stream, episode)
        length = self.bank.length_m[road]
        u = slot_uniform(stream, episode, _DRAW_START)
        s0 = u * length if cfg.random_start else torch.zeros_like(length)
        speed = cfg.start_speed_mps
        if cfg.start_speed_min_mps is not None:
            speed = cfg.start_speed_min_mps + (speed - cfg.start_speed_min_mps) * slot_uniform(stream, episode, _DRAW_SPEED)
        drive = self.start(road, s0, speed)
        zeros = torch.zeros_like(s0)
        race = RaceState(laps=torch.zeros_like(road), lap_start_s=zeros, lap_time_s=zeros.clone(),
                         sector_start_s=zeros.clone(),
                         sector_times_s=zeros[:, None].expand(-1, cfg.sectors).clone(),
                         batch_size=road.shape)
        return drive, race

    def observe(self, drive: DriveState, race: RaceState) -> torch.Tensor:
        parts = [self.lidar(drive) / self.cfg.lidar_scale_m] if self.cfg.lidar_rays else []
        return torch.cat(parts + [self.vehicle_state(drive)], -1)

    def info(self, drive: DriveState, race: RaceState) -> dict:
        return {**self.common_info(drive), "laps": race.laps, "lap_time": race.lap_time_s,
                "sector_times": race.sector_times_s}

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
            sector_times_s=torch.where(hit, (t_sector - race.sector_start_s)[:, None],
                                       race.sector_times_s),
            batch_size=race.batch_size)

        events = rewards.race_events(
            self.track_position(new), new.heading_error_rad, ds / dt, new.steps,
            drive.episode_return, off_track_limit=cfg.off_track_limit,
            backwards_speed_mps=cfg.backwards_speed_mps, low_progress_steps=cfg.low_progress_steps,
            stall_speed_mps=cfg.stall_speed_mps, stall_grace_steps=cfg.stall_grace_steps)
        finished = race.laps >= cfg.laps
        terms = {"progress": rewards.progress_reward(ds), "finish": finished.float(),
                 **{k: v.float() for k, v in events.items()},
                 "action": rewards.action_penalty(raw_action, cfg.action_penalty_scale,
                                                  cfg.action_penalty_bound)}
        reward = rewards.weighted_sum(terms, self.weights)
        new.episode_return = drive.episode_return + reward
        terminated = functools.reduce(torch.logical_or, events.values())  # every race event terminates
        truncated = (finished | (new.steps >= self.max_steps)) & ~terminated
        return new, race, StepResult(reward, terms, self.info(new, race), terminated, truncated)


class TorScenario(Scenario):
    """Thesis (002): an open road segment; the autopilot (RAVAI) drives until the take-over
    request, issued once the car passes a random fraction of the road in [tor_min_fraction,
    tor_max_fraction]; then the policy's action drives. The episode ends at the segment end
    (outcome "reached_end", truncated: the road ends by design), off the road ("off_road",
    terminated) or at the time limit ("time_limit", truncated).

    Per episode it records what the thesis' TOR manager records (section 4.8), readable in
    ("next", "info", ...) at the episode's last step: tor_position, reaction_time and
    reaction_method (the first input beyond ``reaction_threshold`` after the request: accelerator,
    brake or steering, the largest excess winning), road_id, average_speed, outcome. Before the
    request the policy's action is ignored; ("next", "info", "executed_action") holds what drove.

    Observation: [lidar,] the 20 road probes (1 on the road), the Table A.4 vehicle state, the TOR
    state (issued, seconds since /10).
    """

    name = "tor"
    default_weights = rewards.TOR_WEIGHTS
    cfg: TorConfig

    def __init__(self, cfg: TorConfig, bank: RoadBank, params: VehicleParams):
        super().__init__(cfg, bank, params)
        fwd, left = probe_offsets(cfg.probe_distances_m, cfg.probe_angles_deg)
        self.probe_fwd, self.probe_left = fwd.to(bank.device), left.to(bank.device)
        reach = int(math.ceil(max(abs(d) for d in cfg.probe_distances_m) / float(bank.ds_m.min()))) + 2
        self.probe_back, self.probe_width = reach, 2 * reach + 1
        self.autopilot = Autopilot(bank, params, AutopilotParams(
            lookahead_m=cfg.autopilot_lookahead_m, speed_min_mps=cfg.autopilot_speed_min_mps,
            speed_max_mps=cfg.autopilot_speed_max_mps))

    def observation_parts(self):
        n = len(self.probe_fwd)
        return self._lidar_part() + [("probes", [f"probe_{k}" for k in range(n)]),
                                     ("vehicle_state", list(VEHICLE_STATE_NAMES)),
                                     ("tor_state", list(TOR_STATE_NAMES))]

    def info_shapes(self) -> dict:
        f, i, b = torch.float32, torch.int64, torch.bool
        return {"progress": ((1,), f), "time": ((1,), f), "speed": ((1,), f),
                "track_position": ((1,), f), "track_length": ((1,), f), "road_id": ((1,), i),
                "tor_issued": ((1,), b), "tor_position": ((1,), f), "tor_time": ((1,), f),
                "reaction_time": ((1,), f), "reaction_method": ((1,), i),
                "average_speed": ((1,), f), "post_tor_average_speed": ((1,), f),
                "outcome": ((1,), i), "executed_action": ((len(self.action_names),), f)}

    def reset(self, stream, episode):
        cfg = self.cfg
        road = self.draw_road(stream, episode)
        length = self.bank.length_m[road]
        zeros = torch.zeros_like(length)
        drive = self.start(road, zeros, cfg.start_speed_mps)
        u = slot_uniform(stream, episode, _DRAW_TOR)
        fraction = cfg.tor_min_fraction + u * (cfg.tor_max_fraction - cfg.tor_min_fraction)
        tor = TorState(tor_at_m=fraction * length, tor_issued=torch.zeros_like(road, dtype=torch.bool),
                       tor_time_s=zeros.clone(), tor_position_m=zeros.clone(),
                       reaction_time_s=zeros - 1.0, reaction_method=torch.zeros_like(road),
                       throttle_on=torch.zeros_like(road, dtype=torch.bool),
                       distance_m=zeros.clone(), post_tor_distance_m=zeros.clone(),
                       outcome=torch.zeros_like(road), batch_size=road.shape)
        return drive, tor

    def observe(self, drive: DriveState, tor: TorState) -> torch.Tensor:
        bank, road, car = self.bank, drive.road_idx, drive.vehicle
        idx = window_vertices(drive.vertex_idx - self.probe_back, self.probe_width,
                              bank.n_points[road], bank.closed[road])
        centre = [gather_window(t, road, idx) for t in (bank.x_m, bank.y_m, bank.width_left_m,
                                                         bank.width_right_m)]
        probes = road_probes(car.x_m, car.y_m, car.yaw_rad, self.probe_fwd, self.probe_left, *centre)
        since = torch.where(tor.tor_issued, drive.time_s - tor.tor_time_s, 0.0)
        parts = [self.lidar(drive) / self.cfg.lidar_scale_m] if self.cfg.lidar_rays else []
        return torch.cat(parts + [probes, self.vehicle_state(drive),
                                  tor_state_features(tor.tor_issued, since)], -1)

    def info(self, drive: DriveState, tor: TorState, executed_action: torch.Tensor) -> dict:
        time = drive.time_s.clamp_min(1e-6)
        post_time = (drive.time_s - tor.tor_time_s).clamp_min(1e-6)
        return {**self.common_info(drive), "tor_issued": tor.tor_issued,
                "tor_position": tor.tor_position_m, "tor_time": tor.tor_time_s,
                "reaction_time": tor.reaction_time_s, "reaction_method": tor.reaction_method,
                "average_speed": tor.distance_m / time,
                "post_tor_average_speed": torch.where(tor.tor_issued,
                                                      tor.post_tor_distance_m / post_time, 0.0),
                "outcome": tor.outcome, "executed_action": executed_action}

    def step(self, drive: DriveState, tor: TorState, raw_action: torch.Tensor):
        cfg, dt = self.cfg, self.cfg.dt_s
        action = self.clip_action(raw_action)
        auto = ~tor.tor_issued
        ap_steer, ap_throttle, ap_brake, throttle_on = self.autopilot(
            drive.road_idx, drive.vertex_idx, drive.s_m, drive.vehicle, tor.throttle_on)
        steer, throttle, brake = self.controls(action)
        executed = torch.where(auto[:, None], self.layout_action(ap_steer, ap_throttle, ap_brake),
                               action)
        new = self.drive(drive, *self.controls(executed))

        excess = torch.stack([throttle, brake, steer.abs()], -1) - cfg.reaction_threshold
        best_excess, best_input = excess.max(-1)
        reacts = ~auto & (tor.reaction_method == 0) & (best_excess > 0)
        car = new.vehicle
        speed = torch.sqrt(car.vx_mps * car.vx_mps + car.vy_mps * car.vy_mps)
        issue = auto & (new.progress_m >= tor.tor_at_m)
        length = self.bank.length_m[new.road_idx]
        reached_end = new.progress_m >= length - cfg.end_margin_m
        off_road = self.track_position(new).abs() > cfg.off_road_limit
        time_limit = new.steps >= self.max_steps
        outcome = torch.where(off_road, OUTCOMES.index("off_road"),
                              torch.where(reached_end, OUTCOMES.index("reached_end"),
                                          torch.where(time_limit, OUTCOMES.index("time_limit"),
                                                      OUTCOMES.index("running"))))
        tor = TorState(
            tor_at_m=tor.tor_at_m, tor_issued=tor.tor_issued | issue,
            tor_time_s=torch.where(issue, new.time_s, tor.tor_time_s),
            tor_position_m=torch.where(issue, new.progress_m, tor.tor_position_m),
            reaction_time_s=torch.where(reacts, drive.time_s - tor.tor_time_s, tor.reaction_time_s),
            reaction_method=torch.where(reacts, best_input + 1, tor.reaction_method),
            throttle_on=torch.where(auto, throttle_on, tor.throttle_on),
            distance_m=tor.distance_m + speed * dt,
            post_tor_distance_m=tor.post_tor_distance_m + torch.where(auto, 0.0, speed * dt),
            outcome=outcome, batch_size=tor.batch_size)

        terms = {"finish_speed": rewards.distance_over_time(new.progress_m, new.time_s,
                                                            reached_end & ~off_road),
                 "on_road": rewards.on_road_progress(new.progress_m - drive.progress_m, ~auto & ~off_road),
                 "off_road": off_road.float()}
        reward = rewards.weighted_sum(terms, self.weights)
        new.episode_return = drive.episode_return + reward
        terminated = off_road
        truncated = (reached_end | time_limit) & ~terminated
        return new, tor, StepResult(reward, terms, self.info(new, tor, executed), terminated, truncated)


SCENARIOS = {"race": RaceScenario, "tor": TorScenario}
