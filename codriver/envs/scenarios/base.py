"""The scenario interface and what every scenario shares.

A scenario builds its road bank, initial states for resets, and decides rewards, termination and
the facts reported under ("next", "info", ...). Its ``reset(stream, episode)``,
``step(drive, task, action)``, ``observe(drive, task)`` and ``info(drive, task)`` are pure functions
of batched state (``DriveState`` plus the scenario's own task state, a tensorclass) with the road
bank, the car and the config as constants, so ``DrivingEnv`` can ``torch.compile`` them whole.

A new scenario subclasses ``Scenario`` in its own module of this package and gets one entry in
``SCENARIOS`` (``scenarios/__init__.py``).
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import torch
from tensordict import tensorclass

from codriver.envs import rewards
from codriver.envs.actions import action_bounds, action_names, controls, layout_action
from codriver.envs.config import ScenarioConfig
from codriver.envs.dynamics import step_vehicle
from codriver.envs.frenet import arc_length_delta, frenet_project, point_at_s
from codriver.envs.rng import slot_uniform
from codriver.envs.roads import HELDOUT_SEED_OFFSET, RoadBank, make_road_bank
from codriver.envs.sensors import (
    LIDAR_INDUCTOR_OPTIONS,
    edge_segments,
    lidar_ranges,
    ray_angles_rad,
    vehicle_state_features,
    window_vertices,
)
from codriver.envs.vehicle import VehicleParams, VehicleState

DRAW_ROAD, DRAW_START, DRAW_TOR, DRAW_SPEED = 0, 1, 2, 3
"""``slot_uniform`` draw indices, one per random quantity of a reset (a new draw takes the next
free index, so existing draws keep their values)."""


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


class StepResult(NamedTuple):
    """What a step decides besides the new state (the observation is ``observe(drive, task)``)."""

    reward: torch.Tensor  # [B]
    terms: dict  # name -> [B] unweighted reward terms
    info: dict  # name -> [B] or [B, k]
    terminated: torch.Tensor  # [B] bool
    truncated: torch.Tensor  # [B] bool


def procedural_bank(cfg: ScenarioConfig, kind: str, device, **shape) -> RoadBank:
    """``cfg.road_bank_size`` procedural roads of ``kind`` ("circuit" or "open", generator arguments
    ``shape``), from the training seed or, with ``cfg.heldout``, the held-out seed (ids continuing
    after the training ids). Banks are drawn once per process and parameters (``_cached_bank``)."""
    seed = cfg.road_bank_seed + (HELDOUT_SEED_OFFSET if cfg.heldout else 0)
    first_id = cfg.road_bank_size if cfg.heldout else 0
    shape = {"length_m": tuple(cfg.road_length_m), **shape}
    return _cached_bank(kind, cfg.road_bank_size, seed, first_id, tuple(sorted(shape.items()))).to(device)


@functools.lru_cache(maxsize=16)
def _cached_bank(kind: str, n_roads: int, seed: int, first_id: int, shape: tuple) -> RoadBank:
    """The CPU bank of ``make_road_bank``: a pure function of its arguments, and drawing 64 circuits
    takes seconds, which every env of a process (training, evaluation, each Gymnasium env) repeated."""
    return make_road_bank(kind, n_roads, seed, first_id=first_id, **dict(shape))


class Scenario:
    """The interface ``DrivingEnv`` drives, and what every scenario shares: the car, the road bank,
    the action layout, driving one control step, the lidar and the vehicle-state vector.

    A subclass sets ``name``, ``config_class``, ``default_weights`` (reward term -> weight),
    ``presets`` and ``eval_overrides``, and
    implements ``road_bank``, ``observation_parts``, ``info_shapes``, ``reset``, ``observe``,
    ``info`` and ``step``.
    """

    name = ""
    config_class: type[ScenarioConfig] = ScenarioConfig
    default_weights: dict = {}
    presets: dict[str, dict] = {"train": {}}
    """Named config overrides (``codriver.envs.presets``); "train" is every entry point's default."""
    eval_overrides: dict = {}
    """Config overrides of the evaluation episodes of a run trained on any preset."""
    compile_reset = True
    """Whether ``DrivingEnv(compile_step=True)`` compiles ``reset`` too (step and observe always are)."""
    raw_observation_parts: tuple[str, ...] = ()
    """Observation parts that the trainers' standardisation leaves as they are: a 0/1 grid that a CNN
    reads, where a scale per cell would undo the convolution's sameness across cells."""

    def __init__(self, cfg: ScenarioConfig, bank: RoadBank, params: VehicleParams):
        self.cfg, self.bank, self.params = cfg, bank, params
        device = bank.device
        self.action_names = action_names(cfg.action_layout)
        self.action_low, self.action_high = action_bounds(cfg.action_layout, device)
        unknown = sorted(set(cfg.reward_weights) - set(self.default_weights))
        if unknown:
            raise ValueError(
                f"unknown reward term(s) {unknown} in reward_weights; {self.name} terms: {list(self.default_weights)}"
            )
        self.weights = {**self.default_weights, **{k: float(v) for k, v in cfg.reward_weights.items()}}
        self.max_steps = int(round(cfg.max_time_s / cfg.dt_s))
        ds_min = float(bank.ds_m.min())
        if cfg.lidar_rays:
            angles = ray_angles_rad(cfg.lidar_rays, cfg.lidar_fov_deg).to(device)
            self.ray_cos, self.ray_sin = torch.cos(angles), torch.sin(angles)
            ahead_m = cfg.lidar_ahead_m or cfg.lidar_range_m
            self.lidar_back = int(math.ceil(cfg.lidar_back_m / ds_min))
            self.lidar_width = self.lidar_back + int(math.ceil(ahead_m / ds_min)) + 1

    # -- interface ------------------------------------------------------------------------------
    @classmethod
    def road_bank(cls, cfg: ScenarioConfig, device) -> RoadBank:
        """The roads the scenario's episodes draw from."""
        raise NotImplementedError

    def observation_parts(self) -> list[tuple[str, list[str]]]:
        """(part, column names) of the flat observation, in order."""
        raise NotImplementedError

    def info_shapes(self) -> dict:
        """name -> (trailing shape, dtype) of every ("next", "info", name) entry."""
        raise NotImplementedError

    def reset(self, stream: torch.Tensor, episode: torch.Tensor):
        """(DriveState, task state) [B] of new episodes of slots with these random streams and
        episode counters [B] (``rng.slot_uniform``)."""
        raise NotImplementedError

    def observe(self, drive: DriveState, task) -> torch.Tensor:
        """The observation [B, F] (columns: ``observation_names()``)."""
        raise NotImplementedError

    def info(self, drive: DriveState, task) -> dict:
        """name -> [B] or [B, k] facts of the state (``info_shapes``), at resets and after steps."""
        raise NotImplementedError

    def step(self, drive: DriveState, task, raw_action: torch.Tensor):
        """One control step from an action [B, A]: ``(drive, task, StepResult)``."""
        raise NotImplementedError

    def compiled_observe(self, compile_fn):
        """``observe`` as ``DrivingEnv(compile_step=True)`` runs it, from ``compile_fn(fn, options)``
        (``torch.compile`` of ``fn`` with these Inductor options): one graph with the lidar's options
        (``sensors.LIDAR_INDUCTOR_OPTIONS``)."""
        return compile_fn(self.observe, LIDAR_INDUCTOR_OPTIONS)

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

    def raw_observation_mask(self) -> torch.Tensor:
        """[F] bool: the columns of ``raw_observation_parts``."""
        layout = self.observation_layout()
        mask = torch.zeros(sum(len(names) for _, names in self.observation_parts()), dtype=torch.bool)
        for part in self.raw_observation_parts:
            if part in layout:
                mask[layout[part]] = True
        return mask

    def _lidar_part(self) -> list[tuple[str, list[str]]]:
        n = self.cfg.lidar_rays
        return [("lidar", [f"lidar_{k}" for k in range(n)])] if n else []

    # -- actions --------------------------------------------------------------------------------
    def controls(self, action: torch.Tensor):
        """(steer_cmd, throttle, brake) [B] from an action [B, A] of the config's layout."""
        return controls(action, self.cfg.action_layout)

    def layout_action(self, steer, throttle, brake) -> torch.Tensor:
        """[B, A] action of the config's layout that gives these controls."""
        return layout_action(steer, throttle, brake, self.cfg.action_layout)

    def clip_action(self, action: torch.Tensor) -> torch.Tensor:
        return torch.minimum(torch.maximum(action, self.action_low), self.action_high)

    # -- shared pieces --------------------------------------------------------------------------
    def start(self, road_idx, s0_m, speed_mps, d_m=0.0) -> DriveState:
        """Cars at rest heading along the road at arc length ``s0_m`` (or rolling at
        ``speed_mps``), ``d_m`` left of the centre line (m); [B] each."""
        x, y, heading, idx = point_at_s(self.bank, road_idx, s0_m)
        zeros = torch.zeros_like(s0_m)
        d = zeros + d_m
        car = VehicleState.rolling(
            x - torch.sin(heading) * d, y + torch.cos(heading) * d, heading, zeros + speed_mps, self.params
        )
        return DriveState(
            vehicle=car,
            road_idx=road_idx,
            vertex_idx=idx,
            s_m=s0_m,
            d_m=d,
            heading_error_rad=zeros.clone(),
            progress_m=zeros.clone(),
            time_s=zeros.clone(),
            steps=torch.zeros_like(road_idx),
            episode_return=zeros.clone(),
            batch_size=road_idx.shape,
        )

    def draw_road(self, stream, episode) -> torch.Tensor:
        n_roads = self.bank.batch_size[0]
        u = slot_uniform(stream, episode, DRAW_ROAD)
        return (u * n_roads).long().clamp(max=n_roads - 1)

    def drive(self, state: DriveState, steer, throttle, brake) -> DriveState:
        """One control step: vehicle dynamics, then the windowed Frenet projection and progress."""
        cfg, bank = self.cfg, self.bank
        car = step_vehicle(state.vehicle, steer, throttle, brake, self.params, cfg.dt_s, cfg.substeps)
        road = state.road_idx
        s, d, heading_error, idx = frenet_project(
            bank, road, car.x_m, car.y_m, car.yaw_rad, state.vertex_idx, cfg.frenet_window
        )
        ds = arc_length_delta(s, state.s_m, bank.length_m[road], bank.closed[road])
        return DriveState(
            vehicle=car,
            road_idx=road,
            vertex_idx=idx,
            s_m=s,
            d_m=d,
            heading_error_rad=heading_error,
            progress_m=state.progress_m + ds,
            time_s=(state.steps + 1).to(torch.float32) * cfg.dt_s,
            steps=state.steps + 1,
            episode_return=state.episode_return,
            batch_size=state.batch_size,
        )

    def track_position(self, state: DriveState) -> torch.Tensor:
        """[B] lateral offset over the half width on that side (TORCS trackPos)."""
        flat = state.road_idx * self.bank.x_m.shape[1] + state.vertex_idx
        return rewards.track_position(
            state.d_m, torch.take(self.bank.width_left_m, flat), torch.take(self.bank.width_right_m, flat)
        )

    def lidar(self, state: DriveState) -> torch.Tensor:
        """[B, R] lidar ranges, m, against the edges of a window around the car."""
        bank, road, car = self.bank, state.road_idx, state.vehicle
        idx = window_vertices(
            state.vertex_idx - self.lidar_back, self.lidar_width, bank.n_points[road], bank.closed[road]
        )
        segments = edge_segments(
            bank.left_x_m, bank.left_y_m, bank.right_x_m, bank.right_y_m, road[:, None] * bank.x_m.shape[1] + idx
        )
        return lidar_ranges(
            car.x_m, car.y_m, car.yaw_rad, *segments, self.ray_cos, self.ray_sin, self.cfg.lidar_range_m
        )

    def vehicle_state(self, state: DriveState) -> torch.Tensor:
        """[B, 9] the race paper's Table A.4 vector (``sensors.VEHICLE_STATE_NAMES``)."""
        car, r = state.vehicle, self.params.wheel_radius_m
        return vehicle_state_features(
            car.omega_front_radps * r,
            car.omega_rear_radps * r,
            state.progress_m / self.bank.length_m[state.road_idx],
            state.heading_error_rad,
            car.vx_mps,
            car.vy_mps,
            car.yaw_rate_radps,
            car.ax_mps2,
            car.ay_mps2,
        )

    def common_info_shapes(self) -> dict:
        """``info_shapes`` of ``common_info``."""
        f, i = torch.float32, torch.int64
        return {
            "progress": ((1,), f),
            "time": ((1,), f),
            "speed": ((1,), f),
            "track_position": ((1,), f),
            "track_length": ((1,), f),
            "road_id": ((1,), i),
        }

    def common_info(self, state: DriveState) -> dict:
        """The facts every scenario reports: progress, time, speed, track position and length, road id."""
        car = state.vehicle
        return {
            "progress": state.progress_m,
            "time": state.time_s,
            "speed": torch.sqrt(car.vx_mps * car.vx_mps + car.vy_mps * car.vy_mps),
            "track_position": self.track_position(state),
            "track_length": self.bank.length_m[state.road_idx],
            "road_id": self.bank.road_id[state.road_idx],
        }
