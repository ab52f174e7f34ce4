"""What the traffic scenarios (``overtake``, ``lane_change``) share: a bank of multi-lane roads
(``lanes``), K vehicles of traffic per env slot (``traffic``) that react to the ego car, collisions,
the sensors and the facts reported every step.

Per step the traffic moves first, seeing the ego car where it was (``traffic.step_traffic``), then
the ego car drives; collisions are tested between the new poses (oriented boxes, separating axes),
and the road is left once the ego car's body crosses an edge.

Observation (``observation_parts``), in order:
- ``lidar``: ``lidar_rays`` ranges over ``lidar_fov_deg`` to the nearer of the road edges and the
  vehicles' boxes, / ``lidar_scale_m``;
- ``vehicle_state``: the race paper's Table A.4 vector of the ego car (``sensors``);
- ``vehicles``: the ``nearest_vehicles`` nearest vehicles in the ego frame, 7 columns each as
  highway-env's Kinematics observation (presence, x, y, vx, vy, cos h, sin h);
- ``lane``: lane index / max(n_lanes - 1, 1), the offset from the lane centre / lane width, the
  offset to the target lane's centre / lane width, and for the lanes right of, at and left of the
  ego car the bumper gaps ahead and behind / ``gap_range_m`` (0 where that lane does not exist);
- ``lane_speeds`` (when ``observe_lane_speeds``): for the same lanes, the speeds of the nearest vehicles
  ahead and behind relative to the ego car's / ``SPEED_SCALE_MPS`` (0 where there is none within
  ``gap_range_m``), what a lane's worth to the expert and the safety of entering it depend on;
- ``road_preview`` (when ``road_preview_m`` names distances): the road centre line's lateral position
  in the ego frame at each distance ahead (``sensing.road_preview``) / ``lane_width_m``;
- ``occupancy`` (when ``occupancy_grid`` is [rows, cols]): the vehicles' bird's-eye occupancy grid in
  the ego frame (``sensing.occupancy_grid``), row-major, last so that a CNN can take it off the end.

Facts every step, ("next", "info", ...): the common ones (progress, time, speed, track position,
track length, road id), ``collision`` and ``off_road`` (bool), ``lane`` and ``target_lane`` (int),
``lane_offset`` (m), ``reached_end`` (bool), ``gap_ahead`` and ``gap_behind`` (m, bumper gaps in
the ego lane, at most ``gap_range_m``), ``ttc_ahead`` (s, at most ``gap_range_m`` / 1 m/s),
``outcome`` (an ``OUTCOMES`` code).
"""

from __future__ import annotations

import math

import torch
from tensordict import tensorclass

from codriver.envs.config import MultiLaneConfig
from codriver.envs.lanes import lane_centre_offsets, lane_markings, lane_position, make_lane_bank
from codriver.envs.rewards import weighted_sum
from codriver.envs.roads import HELDOUT_SEED_OFFSET, RoadBank
from codriver.envs.scenarios.base import DriveState, Scenario, StepResult
from codriver.envs.scenarios.sensing import (
    KINEMATICS_FEATURES,
    SPEED_SCALE_MPS,
    box_lidar,
    lane_gaps,
    nearest_vehicles_features,
    occupancy_grid,
    road_preview,
)
from codriver.envs.scenarios.tor import OUTCOMES as TOR_OUTCOMES
from codriver.envs.sensors import LIDAR_INDUCTOR_OPTIONS, VEHICLE_STATE_NAMES
from codriver.envs.traffic.collision import ego_collides
from codriver.envs.traffic.lanes import lane_center_d_m
from codriver.envs.traffic.state import TrafficState
from codriver.envs.traffic.step import EgoCar, step_traffic, traffic_world_pose, traffic_world_velocity

OUTCOMES = (*TOR_OUTCOMES, "collision")
"""("next", "info", "outcome") codes of the traffic scenarios: index into this tuple (the take-over
scenario's codes, which the evaluation reports as rates, then "collision")."""
LANE_FEATURES = (
    "lane_index",
    "lane_offset",
    "target_offset",
    "gap_ahead_right",
    "gap_ahead",
    "gap_ahead_left",
    "gap_behind_right",
    "gap_behind",
    "gap_behind_left",
)
LANE_SPEED_FEATURES = tuple(f"speed_{where}{side}" for where in ("ahead", "behind") for side in ("_right", "", "_left"))


def lanes_beside(per_lane: torch.Tensor, lane: torch.Tensor):
    """(values, exists) [B, 3]: a per-lane quantity [B, L] in the lanes right of, at and left of ``lane``
    [B], and whether each of those lanes exists (values there are the nearest lane's)."""
    n_lanes = per_lane.shape[1]
    beside = lane[:, None] + torch.tensor([-1, 0, 1], device=lane.device)
    return per_lane.gather(1, beside.clamp(0, n_lanes - 1)), (beside >= 0) & (beside < n_lanes)


@tensorclass
class LaneTaskState:
    """The traffic scenarios' own state per env slot."""

    traffic: TrafficState  # [B, K]
    target_lane: torch.Tensor  # [B] int64, the lane the episode asks for (lane_change) or the current one
    last_steer: torch.Tensor  # [B] the steering command of the previous step (smoothness terms)
    outcome: torch.Tensor  # [B] int64 index into OUTCOMES


class MultiLaneScenario(Scenario):
    """The shared part of ``OvertakeScenario`` and ``LaneChangeScenario`` (module docstring).

    A subclass implements ``start_lane(stream, episode)``, ``spawn(stream, episode, drive, lane)``
    (the episode's traffic and target lane) and ``reward_terms(drive, new, task, prev_steer, steer,
    facts, events)`` (its unweighted reward terms) and sets ``name``, ``config_class`` and
    ``default_weights``.
    """

    cfg: MultiLaneConfig
    raw_observation_parts = ("occupancy",)
    compile_reset = False
    """The traffic's reset (``spawn_traffic``: cell shuffles, K vehicles per slot) stays eager: Inductor
    did not finish compiling it in 28 minutes; it runs once per episode, the step and observation
    every control step."""

    @classmethod
    def road_bank(cls, cfg: MultiLaneConfig, device) -> RoadBank:
        """Multi-lane roads (``lanes.make_lane_bank``), training or held-out seed."""
        seed = cfg.road_bank_seed + (HELDOUT_SEED_OFFSET if cfg.heldout else 0)
        first_id = cfg.road_bank_size if cfg.heldout else 0
        return make_lane_bank(
            cfg.road_bank_size,
            seed,
            first_id=first_id,
            device=device,
            n_lanes=cfg.n_lanes,
            lane_width_m=cfg.lane_width_m,
            length_m=tuple(cfg.road_length_m),
            shapes=tuple(cfg.road_shapes),
            radius_m=tuple(cfg.road_radius_m),
        )

    def __init__(self, cfg: MultiLaneConfig, bank: RoadBank, params):
        super().__init__(cfg, bank, params)
        self.lane_centres_m = lane_centre_offsets(cfg.n_lanes, cfg.lane_width_m, bank.device)
        self.half_width_m = 0.5 * cfg.n_lanes * cfg.lane_width_m
        self.lane_markings_m = lane_markings(bank, cfg.n_lanes, cfg.lane_width_m)
        self.preview_m = torch.tensor(list(cfg.road_preview_m), dtype=torch.float32, device=bank.device)
        traffic = cfg.traffic
        widest_m = max(traffic.car_width_m[1], traffic.road_work_width_m[1], traffic.cone_size_m)
        self.box_radius_m = 0.5 * math.hypot(traffic.max_vehicle_length_m, widest_m)

    # -- layout ---------------------------------------------------------------------------------
    def observation_parts(self):
        vehicles = [f"vehicle{j}_{f}" for j in range(self.cfg.nearest_vehicles) for f in KINEMATICS_FEATURES]
        preview = [f"road_preview_{ahead:g}m" for ahead in self.cfg.road_preview_m]
        rows, cols = self.cfg.occupancy_grid or (0, 0)
        grid = [f"occupancy_{r}_{c}" for r in range(rows) for c in range(cols)]
        return self._lidar_part() + [
            ("vehicle_state", list(VEHICLE_STATE_NAMES)),
            ("vehicles", vehicles),
            ("lane", list(LANE_FEATURES)),
            *([("lane_speeds", list(LANE_SPEED_FEATURES))] if self.cfg.observe_lane_speeds else []),
            *([("road_preview", preview)] if preview else []),
            *([("occupancy", grid)] if grid else []),
        ]

    def info_shapes(self) -> dict:
        f, i, b = torch.float32, torch.int64, torch.bool
        return {
            **self.common_info_shapes(),
            "collision": ((1,), b),
            "off_road": ((1,), b),
            "lane": ((1,), i),
            "target_lane": ((1,), i),
            "lane_offset": ((1,), f),
            "reached_end": ((1,), b),
            "gap_ahead": ((1,), f),
            "gap_behind": ((1,), f),
            "ttc_ahead": ((1,), f),
            "outcome": ((1,), i),
        }

    # -- pieces ---------------------------------------------------------------------------------
    def start_in_lane(self, road_idx, s0_m, lane, speed_mps) -> DriveState:
        """Cars rolling at ``speed_mps`` along the road at arc length ``s0_m``, centred in ``lane``."""
        return self.start(road_idx, s0_m, speed_mps, d_m=self.lane_centres_m[lane])

    def ego(self, drive: DriveState) -> EgoCar:
        """The ego car as the traffic sees it."""
        car = drive.vehicle
        speed = car.vx_mps * torch.cos(drive.heading_error_rad) - car.vy_mps * torch.sin(drive.heading_error_rad)
        full = torch.full_like(drive.s_m, 1.0)
        return EgoCar(drive.s_m, drive.d_m, speed, full * self.cfg.ego_length_m, full * self.cfg.ego_width_m)

    def lane_facts(self, drive: DriveState, traffic: TrafficState) -> dict:
        """Lane, offset, gaps and time to collision of the ego car (the facts rewards and the
        observation read)."""
        cfg = self.cfg
        lane, offset = lane_position(drive.d_m, cfg.n_lanes, cfg.lane_width_m)
        gaps = lane_gaps(
            traffic,
            self.ego(drive),
            cfg.n_lanes,
            cfg.lane_width_m,
            self.bank.length_m[drive.road_idx],
            self.bank.closed[drive.road_idx],
        )
        cap = cfg.gap_range_m
        ahead, behind = gaps.gap_ahead_m.clamp(max=cap), gaps.gap_behind_m.clamp(max=cap)  # [B, L]
        own = lane[:, None]
        return {
            "lane": lane,
            "lane_offset": offset,
            "gaps_ahead": ahead,
            "gaps_behind": behind,
            "lead_speed": gaps.speed_ahead_mps,
            "follower_speed": gaps.speed_behind_mps,
            "gap_ahead": ahead.gather(1, own).squeeze(1),
            "gap_behind": behind.gather(1, own).squeeze(1),
            "ttc_ahead": gaps.ttc_ahead_s.gather(1, own).squeeze(1).clamp(max=cap),
        }

    def vehicle_boxes(self, drive: DriveState, task: LaneTaskState):
        """(x_m, y_m, yaw_rad, length_m, width_m, kind, active) [B, K] of the traffic (for rendering)."""
        traffic = task.traffic
        x, y, yaw = traffic_world_pose(self.bank, drive.road_idx, traffic)
        return x, y, yaw, traffic.length_m, traffic.width_m, traffic.kind, traffic.active

    def collides(self, drive: DriveState, traffic: TrafficState) -> torch.Tensor:
        """[B] bool: the ego car's box overlaps any active vehicle's box."""
        car, cfg = drive.vehicle, self.cfg
        x, y, yaw = traffic_world_pose(self.bank, drive.road_idx, traffic)
        return ego_collides(
            car.x_m,
            car.y_m,
            car.yaw_rad,
            cfg.ego_length_m,
            cfg.ego_width_m,
            x,
            y,
            yaw,
            traffic.length_m,
            traffic.width_m,
            traffic.active,
        )

    def off_road(self, drive: DriveState) -> torch.Tensor:
        """[B] bool: a corner of the ego car's box is beyond a road edge (by more than
        ``off_road_margin_m``)."""
        cfg = self.cfg
        h = drive.heading_error_rad.abs()
        half_span = 0.5 * (cfg.ego_width_m * torch.cos(h) + cfg.ego_length_m * torch.sin(h))
        return drive.d_m.abs() + half_span > self.half_width_m + cfg.off_road_margin_m

    def reset(self, stream, episode):
        cfg = self.cfg
        road = self.draw_road(stream, episode)
        s0 = torch.full(road.shape, cfg.start_s_m, device=road.device)
        lane = self.start_lane(stream, episode)
        drive = self.start_in_lane(road, s0, lane, cfg.start_speed_mps)
        traffic, target = self.spawn(stream, episode, drive, lane)
        zeros = torch.zeros_like(s0)
        return drive, LaneTaskState(
            traffic=traffic, target_lane=target, last_steer=zeros, outcome=torch.zeros_like(road), batch_size=road.shape
        )

    def observe(self, drive: DriveState, task: LaneTaskState) -> torch.Tensor:
        return self.observe_from_edges(drive, task, self.lidar(drive) if self.cfg.lidar_rays else None)

    def compiled_observe(self, compile_fn):
        """Two graphs: the road-edge lidar with the lidar's Inductor options, then the rest with
        Inductor's defaults (with the lidar's options the box lidar's lowering ran for minutes)."""
        rest = compile_fn(self.observe_from_edges, None)
        if not self.cfg.lidar_rays:
            return lambda drive, task: rest(drive, task, None)
        edges = compile_fn(self.lidar, LIDAR_INDUCTOR_OPTIONS)
        return lambda drive, task: rest(drive, task, edges(drive))

    def observe_from_edges(self, drive: DriveState, task: LaneTaskState, edge_ranges_m) -> torch.Tensor:
        """``observe`` given the lidar's ranges to the road edges [B, R] (m; ``Scenario.lidar``),
        None without a lidar."""
        cfg, car, traffic = self.cfg, drive.vehicle, task.traffic
        x, y, yaw = traffic_world_pose(self.bank, drive.road_idx, traffic)
        pose = (car.x_m, car.y_m, car.yaw_rad)
        boxes = (x, y, yaw, traffic.length_m, traffic.width_m, traffic.active)
        parts = []
        if cfg.lidar_rays:
            hits = box_lidar(*pose, *boxes, self.ray_cos, self.ray_sin, cfg.lidar_range_m)
            parts.append(torch.minimum(edge_ranges_m, hits) / cfg.lidar_scale_m)
        vx, vy = traffic_world_velocity(traffic, yaw)
        near = nearest_vehicles_features(
            car.x_m,
            car.y_m,
            car.yaw_rad,
            car.vx_mps,
            car.vy_mps,
            x,
            y,
            yaw,
            vx,
            vy,
            traffic.active,
            cfg.nearest_vehicles,
        )
        facts = self.lane_facts(drive, traffic)
        parts += [self.vehicle_state(drive), near.flatten(1), self.lane_features(drive, task, facts)]
        if cfg.observe_lane_speeds:
            parts.append(self.lane_speed_features(drive, facts))
        if len(self.preview_m):
            ahead = road_preview(self.bank, drive.road_idx, drive.s_m, car.x_m, car.y_m, car.yaw_rad, self.preview_m)
            parts.append(ahead / cfg.lane_width_m)
        if cfg.occupancy_grid:
            rows, cols = cfg.occupancy_grid
            cell, ahead = cfg.occupancy_cell_m, cfg.occupancy_ahead_m
            grid = occupancy_grid(*pose, *boxes, rows, cols, cell, ahead, self.box_radius_m)
            parts.append(grid.flatten(1))
        return torch.cat(parts, -1)

    def lane_features(self, drive: DriveState, task: LaneTaskState, facts: dict) -> torch.Tensor:
        """[B, 9] the ``lane`` part of the observation (module docstring)."""
        cfg = self.cfg
        lane = facts["lane"]
        target_d = lane_center_d_m(task.target_lane.to(torch.float32), cfg.n_lanes, cfg.lane_width_m)
        columns = [
            lane.float() / max(cfg.n_lanes - 1, 1),
            facts["lane_offset"] / cfg.lane_width_m,
            (target_d - drive.d_m) / cfg.lane_width_m,
        ]
        for gaps in (facts["gaps_ahead"], facts["gaps_behind"]):
            gap, exists = lanes_beside(gaps, lane)
            columns += list(torch.where(exists, gap / cfg.gap_range_m, 0.0).unbind(-1))
        return torch.stack(columns, -1)

    def lane_speed_features(self, drive: DriveState, facts: dict) -> torch.Tensor:
        """[B, 6] the ``lane_speeds`` part (``LANE_SPEED_FEATURES``): (v_vehicle - v_ego) / ``SPEED_SCALE_MPS``
        of the nearest vehicle ahead and behind in the lanes right of, at and left of the ego car, 0 where
        there is none or no such lane."""
        own_speed, lane = self.ego(drive).speed_mps[:, None], facts["lane"]
        columns = []
        for where, whose in (("ahead", "lead_speed"), ("behind", "follower_speed")):
            gap, exists = lanes_beside(facts[f"gaps_{where}"], lane)
            speed, _ = lanes_beside(facts[whose], lane)
            seen = exists & (gap < self.cfg.gap_range_m)
            columns.append(torch.where(seen, (speed - own_speed) / SPEED_SCALE_MPS, 0.0))
        return torch.cat(columns, -1)

    def info(self, drive: DriveState, task: LaneTaskState, facts: dict | None = None) -> dict:
        """The step's facts (module docstring); ``facts``: ``lane_facts(drive, task.traffic)`` if already at hand."""
        facts = self.lane_facts(drive, task.traffic) if facts is None else facts
        outcome = task.outcome
        return {
            **self.common_info(drive),
            "collision": outcome == OUTCOMES.index("collision"),
            "off_road": outcome == OUTCOMES.index("off_road"),
            "lane": facts["lane"],
            "target_lane": task.target_lane,
            "lane_offset": facts["lane_offset"],
            "reached_end": outcome == OUTCOMES.index("reached_end"),
            "gap_ahead": facts["gap_ahead"],
            "gap_behind": facts["gap_behind"],
            "ttc_ahead": facts["ttc_ahead"],
            "outcome": outcome,
        }

    def step(self, drive: DriveState, task: LaneTaskState, raw_action: torch.Tensor):
        cfg = self.cfg
        action = self.clip_action(raw_action)
        road = drive.road_idx
        length, closed = self.bank.length_m[road], self.bank.closed[road]
        traffic = step_traffic(
            task.traffic,
            self.ego(drive),
            cfg.lane_width_m,
            cfg.n_lanes,
            cfg.dt_s,
            length,
            closed,
            cfg.traffic.decision_period_s,
            cfg.traffic.min_decision_speed_mps,
        )
        steer, throttle, brake = self.controls(action)
        new = self.drive(drive, steer, throttle, brake)
        collision = self.collides(new, traffic)
        off_road = self.off_road(new) & ~collision
        reached_end = (new.s_m >= length - cfg.end_margin_m) & ~collision & ~off_road
        time_limit = new.steps >= self.max_steps
        outcome = torch.where(
            collision,
            OUTCOMES.index("collision"),
            torch.where(
                off_road,
                OUTCOMES.index("off_road"),
                torch.where(
                    reached_end,
                    OUTCOMES.index("reached_end"),
                    torch.where(time_limit, OUTCOMES.index("time_limit"), OUTCOMES.index("running")),
                ),
            ),
        )
        prev_steer = task.last_steer
        task = LaneTaskState(
            traffic=traffic, target_lane=task.target_lane, last_steer=steer, outcome=outcome, batch_size=task.batch_size
        )
        facts = self.lane_facts(new, traffic)
        events = {"collision": collision, "off_road": off_road, "reached_end": reached_end}
        terms = self.reward_terms(drive, new, task, prev_steer, steer, facts, events)
        reward = weighted_sum(terms, self.weights)
        new.episode_return = drive.episode_return + reward
        terminated = collision | off_road
        truncated = (reached_end | time_limit) & ~terminated
        return new, task, StepResult(reward, terms, self.info(new, task, facts), terminated, truncated)
