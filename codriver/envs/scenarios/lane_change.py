"""Lane change in traffic (lane-change paper): a multi-lane road with IDM/MOBIL traffic
(``traffic.spawn_traffic``) and a target lane drawn per episode, other than the start lane; the
episode ends at the road's end (success when no collision came first), on a collision or on
leaving the road.

Reward terms (eqs. 6-8, ``rewards.LANE_CHANGE_WEIGHTS``, weights from ``reward_weights``):
comfort ``jerk_long`` and ``jerk_lat`` (squared longitudinal and lateral jerk of the ego car,
(m/s^3)^2); efficiency ``time`` (the control period, s), ``lane`` (|d - d*|, m, to the target
lane's centre) and ``speed`` (|v - v_desired|, m/s, v along the road), and codriver's ``progress``
(m along the road this step); safety ``near_collision``
(1 while D < ``near_collision_m``, D the nearer bumper gap ahead or behind in the ego lane) and
``collision`` and ``off_road`` (1 on the step it happens, weight -200 each: leaving the road is a
collision with its edge); ``finish`` (1 on reaching the end).
"""

from __future__ import annotations

import torch

from codriver.envs import rewards
from codriver.envs.config import LaneChangeConfig
from codriver.envs.rng import slot_uniform
from codriver.envs.scenarios.base import DRAW_START
from codriver.envs.scenarios.multi_lane import MultiLaneScenario
from codriver.envs.traffic.lanes import lane_center_d_m
from codriver.envs.traffic.spawn import spawn_traffic

DRAW_TARGET = 5
"""``slot_uniform`` draw of the target lane (the start lane is ``DRAW_START``)."""


class LaneChangeScenario(MultiLaneScenario):
    """The lane-change paper's task (module docstring). The start lane is uniform over the lanes,
    the target lane uniform over the others."""

    name = "lane_change"
    config_class = LaneChangeConfig
    default_weights = rewards.LANE_CHANGE_WEIGHTS
    cfg: LaneChangeConfig

    def start_lane(self, stream, episode) -> torch.Tensor:
        n = self.cfg.n_lanes
        return (slot_uniform(stream, episode, DRAW_START) * n).long().clamp(max=n - 1)

    def spawn(self, stream, episode, drive, lane):
        cfg = self.cfg
        n = cfg.n_lanes
        other = (slot_uniform(stream, episode, DRAW_TARGET) * (n - 1)).long().clamp(max=n - 2)
        target = other + (other >= lane).long()
        road = drive.road_idx
        traffic = spawn_traffic(
            stream,
            episode,
            cfg.traffic,
            self.bank.length_m[road],
            self.bank.closed[road],
            n,
            cfg.lane_width_m,
            drive.s_m,
            lane,
            ego_speed_mps=cfg.start_speed_mps,
            ego_length_m=cfg.ego_length_m,
        )
        return traffic, target

    def reward_terms(self, drive, new, task, prev_steer, steer, facts, events) -> dict:
        cfg = self.cfg
        target_d = lane_center_d_m(task.target_lane.to(torch.float32), cfg.n_lanes, cfg.lane_width_m)
        car = new.vehicle
        v_long = car.vx_mps * torch.cos(new.heading_error_rad) - car.vy_mps * torch.sin(new.heading_error_rad)
        distance = torch.minimum(facts["gap_ahead"], facts["gap_behind"])
        return {
            "jerk_long": rewards.squared_jerk(car.ax_mps2, drive.vehicle.ax_mps2, cfg.dt_s),
            "jerk_lat": rewards.squared_jerk(car.ay_mps2, drive.vehicle.ay_mps2, cfg.dt_s),
            "time": torch.full_like(steer, cfg.dt_s),
            "lane": (new.d_m - target_d).abs(),
            "speed": (v_long - cfg.desired_speed_mps).abs(),
            "progress": new.progress_m - drive.progress_m,
            "near_collision": rewards.near_collision(distance, cfg.near_collision_m),
            "collision": events["collision"].float(),
            "off_road": events["off_road"].float(),
            "finish": events["reached_end"].float(),
        }
