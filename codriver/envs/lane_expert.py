"""A scripted driver for the traffic scenarios (``overtake``, ``lane_change``): the simulated human
and a demonstration source.

Per step, on the env's own state (privileged, like ``AutopilotExpert``):
- longitudinal: IDM (Treiber) toward the scenario's ``desired_speed_mps`` behind the nearest
  vehicle ahead in the chosen lane and behind the nearest one ahead whose body overlaps the
  lateral span of the car's front bumper (only ``creep_gap_m`` to it while the car steers out of
  its way, and to anything beyond the finish line), and, while a wanted lane change waits for its
  gaps, behind the wanted lane's leader (at most ``comfort_decel_mps2`` for it), so the car drops
  in behind a slower car rather than stopping beside it; the acceleration turned into pedals by
  ``accel_per_throttle_mps2`` / ``decel_per_brake_mps2``;
- lane decisions, MOBIL-like (Kesting et al. 2007, politeness 0) on a lookahead incentive: a lane
  is worth the speed it sustains over ``horizon_s``, u = min(v0, v_lead + (gap - s0) / horizon_s)
  (v0 where the lane is free), so a stopped car far ahead already makes its lane worse than one
  behind a slow car; a neighbouring lane is taken when its u beats the current lane's by
  ``threshold_mps``, with ``target_bias_mps`` for every lane closer to the episode's target lane,
  and when both of its gaps are acceptable (``acceptable_gaps``);
- commitment: a lane change runs until the car is near the new lane's centre (or crawls), and is
  called off only while the car's centre is still in its lane and the new lane's gaps fail the
  acceptance test at ``abort_fraction`` of its margins;
- lateral: the lateral reference moves toward the chosen lane's centre at ``lateral_speed_mps``,
  no farther than ``max_reference_lead_m`` from the car, and pure pursuit steers toward the reference
  ``lookahead_m`` + ``lookahead_time_s`` x speed ahead.

The chosen lane and the reference restart from where the car is at an episode's start and wherever
the car is more than one lane from the chosen lane: the expert's own lane changes never get there,
but a driver it labels (DAgger) can, and the labels then steer toward the car's own lane instead of
one two lanes away.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase

from codriver.envs.frenet import point_at_s
from codriver.envs.lanes import lane_of_d
from codriver.envs.traffic.idm import idm_acceleration
from codriver.envs.traffic.lanes import lane_center_d_m
from codriver.envs.traffic.neighbors import Neighbor, Others, leader_and_follower
from codriver.envs.traffic.state import IdmParams
from codriver.envs.traffic.step import body_lateral_half_span_m, occupancy_band


@dataclass(frozen=True)
class LaneExpertParams:
    """Gains and thresholds of ``LaneExpert``."""

    time_headway_s: float = 1.2
    min_gap_m: float = 10.0
    """IDM parameters of the car's own speed control: it stops 10 m behind an obstacle, room to steer
    around it from a standstill, ..."""
    creep_gap_m: float = 1.0
    """... and keeps only this gap to what overlaps its body while it steers out of its lane, and to
    what stands beyond the finish line."""
    max_accel_mps2: float = 2.0
    comfort_decel_mps2: float = 3.0
    accel_per_throttle_mps2: float = 3.0
    decel_per_brake_mps2: float = 8.0
    horizon_s: float = 10.0
    threshold_mps: float = 0.5
    target_bias_mps: float = 1.0
    safe_decel_mps2: float = 3.0
    """Largest deceleration a lane change may ask of the car (to the new leader) or of the new follower."""
    min_gap_ahead_m: float = 8.0
    min_gap_behind_m: float = 6.0
    behind_headway_s: float = 1.0
    abort_fraction: float = 0.5
    settled_m: float = 0.5
    crawl_mps: float = 1.0
    """A lane change is over within ``settled_m`` of the new centre, or at once below ``crawl_mps``;
    a vehicle slower than ``crawl_mps`` occupies only its body (``neighbours``)."""
    lane_margin_m: float = 0.1
    """Lateral margin on each side of the car's body centred in a lane, when searching that lane."""
    lateral_speed_mps: float = 1.2
    max_reference_lead_m: float | None = None
    """The lateral reference stays within this of the car (m; None: unbounded). A car that does not
    follow the reference (one standing, or a driver the expert labels) is then steered at the gain of
    a lane change in progress, not toward a lane centre metres away at full lock."""
    lookahead_m: float = 6.0
    lookahead_time_s: float = 0.6


LANE_EXPERT_PARAMS = {"lane_change": LaneExpertParams(target_bias_mps=5.0, max_reference_lead_m=1.5)}
"""Scenario-specific parameters (others: ``LaneExpertParams()``): the lane-change task asks for its
target lane, so reaching it outweighs the speed of a faster lane; overtaking's target lane is the
right lane it starts in, a keep-right rule. The lane-change expert labels a PPO actor's DAgger
rounds: its reference stays within 1.5 m of the car, about the 99th percentile of its lead when it
drives itself."""

FOLLOWER = IdmParams(*(torch.tensor(v) for v in (30.0, 1.5, 2.0, 1.0, 1.5)))
"""IDM parameters the expert assumes for a follower in a neighbouring lane (Treiber's typical values)."""


def lane_speed_mps(gap_m, lead_speed_mps, free, desired_speed_mps, min_gap_m: float, horizon_s: float):
    """Speed a lane sustains over the horizon T: min(v0, v_lead + (gap - s0) / T), v0 where ``free``."""
    reachable = lead_speed_mps + (gap_m - min_gap_m).clamp(min=0.0) / horizon_s
    return torch.where(free, desired_speed_mps, torch.minimum(reachable, desired_speed_mps))


def acceptable_gaps(speed_mps, ahead_m, lead_speed_mps, behind_m, follower_speed_mps, p: LaneExpertParams, scale):
    """[B, L] bool: the car may enter a lane with these bumper gaps (``scale`` x the margins):
    ahead >= s_a + ((v - v_lead)^+)^2 / (2 b_safe) (the gap braking to the leader's speed at b_safe
    consumes), behind >= s_b + T_b (v_f - v)^+, and the
    follower's IDM acceleration behind the car (MOBIL's safety criterion) >= -b_safe / scale."""
    v = speed_mps[:, None]
    brake_m = (v - lead_speed_mps).clamp(min=0.0).square() / (2.0 * p.safe_decel_mps2)
    closing = (follower_speed_mps - v).clamp(min=0.0)
    follower_accel = idm_acceleration(follower_speed_mps, v.expand_as(follower_speed_mps), behind_m, FOLLOWER)
    return (
        (ahead_m >= scale * (p.min_gap_ahead_m + brake_m))
        & (behind_m >= scale * (p.min_gap_behind_m + p.behind_headway_s * closing))
        & (follower_accel >= -p.safe_decel_mps2 / scale)
    )


class LaneExpert:
    """``expert(td) -> action [B, A]`` in the env's action layout for a traffic scenario's env (module
    docstring). It reads the env's drive and task state, so it must be called on the td of that env's
    current step, as a policy is in ``env.rollout`` and in a TorchRL ``Collector``. Its own state (the
    chosen lane and the lateral reference) restarts in every slot whose episode has just begun and where
    the car is more than one lane from the chosen lane (module docstring).
    ``params`` defaults to the scenario's (``LANE_EXPERT_PARAMS``)."""

    def __init__(self, env, params: LaneExpertParams | None = None) -> None:
        base = getattr(env, "base_env", env)
        if params is None:
            params = LANE_EXPERT_PARAMS.get(base.scenario.name, LaneExpertParams())
        self.env, self.p = base, params
        n, device = base.batch_size[0], base.device
        self.lane_cmd = torch.zeros(n, dtype=torch.int64, device=device)
        self.ref_d_m = torch.zeros(n, device=device)

    def __call__(self, td: TensorDictBase) -> torch.Tensor:
        steer, throttle, brake = self.controls()
        return self.env.scenario.layout_action(steer, throttle, brake)

    def _idm(self, speed, lead_speed, gap, v0, min_gap_m):
        p = self.p
        own = IdmParams(
            v0,
            torch.tensor(p.time_headway_s),
            torch.as_tensor(min_gap_m),
            torch.tensor(p.max_accel_mps2),
            torch.tensor(p.comfort_decel_mps2),
        )
        return idm_acceleration(speed, lead_speed, gap, own)

    def neighbours(self, drive, traffic):
        """The nearest vehicles ahead and behind (``Neighbor`` [B, L + 1]) of the car centred in each
        lane (its body ``lane_margin_m`` wider) and, last, where it is (the lateral span of its front
        bumper, which leads past what is ahead while the car turns out of its lane). A moving vehicle
        occupies its ``occupancy_band`` (body and, while changing lanes, its target lane), one
        slower than ``crawl_mps`` only its body: a car stuck half-way through a lane change is
        passed, not waited for."""
        p, sc = self.p, self.env.scenario
        cfg = sc.cfg
        ego = sc.ego(drive)
        span = body_lateral_half_span_m(traffic.length_m, traffic.width_m, traffic.heading_rad)
        band_lo, band_hi = occupancy_band(traffic, cfg.lane_width_m, cfg.n_lanes)
        moving = traffic.speed_mps >= p.crawl_mps
        others = Others(
            traffic.s_m,
            0.5 * traffic.length_m,
            torch.where(moving, band_lo, traffic.d_m - span),
            torch.where(moving, band_hi, traffic.d_m + span),
            traffic.speed_mps,
            traffic.active,
        )
        lanes = torch.arange(cfg.n_lanes, device=ego.s_m.device, dtype=torch.float32)
        lane_centres = lane_center_d_m(lanes, cfg.n_lanes, cfg.lane_width_m).expand(len(ego.d_m), -1)
        heading = drive.heading_error_rad
        front_d = ego.d_m + 0.5 * cfg.ego_length_m * torch.sin(heading)
        centre = torch.cat([lane_centres, front_d[:, None]], 1)
        half = torch.cat(
            [
                torch.full_like(lane_centres, 0.5 * cfg.ego_width_m + p.lane_margin_m),
                0.5 * cfg.ego_width_m * torch.cos(heading)[:, None],
            ],
            1,
        )
        road = drive.road_idx
        return leader_and_follower(
            ego.s_m[:, None].expand_as(centre),
            0.5 * ego.length_m[:, None].expand_as(centre),
            centre - half,
            centre + half,
            torch.full((centre.shape[1],), -1, dtype=torch.int64, device=centre.device),
            others,
            sc.bank.length_m[road],
            sc.bank.closed[road],
        )

    def decide(self, lane, ahead, behind, speed, target_lane, fresh) -> torch.Tensor:
        """Update ``lane_cmd``: keep a lane change going, call it off, or start one (module docstring).
        Returns the lane [B] a settled car wants but may not take yet (its own lane when none)."""
        p, cfg, drive = self.p, self.env.scenario.cfg, self.env.drive_state
        n_lanes = cfg.n_lanes
        self.lane_cmd = torch.where(fresh, lane, self.lane_cmd)
        lanes = torch.arange(n_lanes, device=lane.device)[None, :]
        v0 = torch.full_like(ahead.gap_m, cfg.desired_speed_mps)
        free = torch.isinf(ahead.gap_m)
        worth = lane_speed_mps(ahead.gap_m, ahead.speed_mps, free, v0, p.min_gap_m, p.horizon_s)
        worth = worth - p.target_bias_mps * (lanes - target_lane[:, None]).abs()

        def gaps_ok(scale):
            return acceptable_gaps(speed, ahead.gap_m, ahead.speed_mps, behind.gap_m, behind.speed_mps, p, scale)

        at = self.lane_cmd[:, None]
        centre = lane_center_d_m(self.lane_cmd.to(torch.float32), n_lanes, cfg.lane_width_m)
        near_centre = ((self.ref_d_m - centre).abs() < 1e-3) & ((drive.d_m - centre).abs() < p.settled_m)
        settled = (self.lane_cmd == lane) & (near_centre | (speed < p.crawl_mps))
        abort = (self.lane_cmd != lane) & ~gaps_ok(p.abort_fraction).gather(1, at).squeeze(1)
        here = worth.gather(1, lane[:, None])
        gain = torch.where((lanes - lane[:, None]).abs() == 1, worth - here - p.threshold_mps, -torch.inf)
        wanted_gain, wanted = gain.max(1)
        best_gain, best_lane = torch.where(gaps_ok(1.0), gain, -torch.inf).max(1)
        start = settled & (best_gain > 0)
        self.lane_cmd = torch.where(abort, lane, torch.where(start, best_lane, self.lane_cmd))
        return torch.where(settled & ~start & (wanted_gain > 0), wanted, lane)

    def controls(self):
        """(steer_cmd, throttle, brake) [B] for the env's current state."""
        env, p = self.env, self.p
        sc, drive, task = env.scenario, env.drive_state, env.task_state
        cfg, car = sc.cfg, drive.vehicle
        lane = lane_of_d(drive.d_m, cfg.n_lanes, cfg.lane_width_m)
        ahead, behind = self.neighbours(drive, task.traffic)
        in_lane = (Neighbor(*(t[:, :-1] for t in found)) for found in (ahead, behind))
        fresh = (drive.steps == 0) | ((self.lane_cmd - lane).abs() > 1)
        self.ref_d_m = torch.where(fresh, drive.d_m, self.ref_d_m)
        speed = car.vx_mps
        wanted = self.decide(lane, *in_lane, speed, task.target_lane, fresh)
        centre = lane_center_d_m(self.lane_cmd.to(torch.float32), cfg.n_lanes, cfg.lane_width_m)
        step = p.lateral_speed_mps * cfg.dt_s
        self.ref_d_m = self.ref_d_m + (centre - self.ref_d_m).clamp(-step, step)
        if p.max_reference_lead_m is not None:
            lead = p.max_reference_lead_m
            self.ref_d_m = drive.d_m + (self.ref_d_m - drive.d_m).clamp(-lead, lead)

        v0 = torch.full_like(speed, cfg.desired_speed_mps)
        to_finish_m = sc.bank.length_m[drive.road_idx] - cfg.end_margin_m - drive.s_m

        def follow(gap_m, lead_speed_mps, min_gap_m):
            beyond_finish = gap_m - p.creep_gap_m >= to_finish_m
            return self._idm(speed, lead_speed_mps, gap_m, v0, torch.where(beyond_finish, p.creep_gap_m, min_gap_m))

        def lead_in(column):
            at = column[:, None]
            return ahead.gap_m.gather(1, at).squeeze(1), ahead.speed_mps.gather(1, at).squeeze(1)

        leaving = self.lane_cmd != lane
        body = torch.full_like(lane, cfg.n_lanes)
        accel = torch.minimum(
            follow(*lead_in(self.lane_cmd), p.min_gap_m),
            follow(*lead_in(body), torch.where(leaving, p.creep_gap_m, p.min_gap_m)),
        )
        wanted_gap, wanted_speed = lead_in(wanted)
        merge = (wanted != lane) & (wanted_gap > 0)
        behind_wanted = follow(wanted_gap, wanted_speed, p.min_gap_m).clamp(min=-p.comfort_decel_mps2)
        accel = torch.where(merge, torch.minimum(accel, behind_wanted), accel)
        throttle = (accel / p.accel_per_throttle_mps2).clamp(0.0, 1.0)
        brake = (-accel / p.decel_per_brake_mps2).clamp(0.0, 1.0)

        lookahead = p.lookahead_m + p.lookahead_time_s * speed.clamp(min=0.0)
        x, y, heading, _ = point_at_s(sc.bank, drive.road_idx, drive.s_m + lookahead)
        tx, ty = x - torch.sin(heading) * self.ref_d_m, y + torch.cos(heading) * self.ref_d_m
        dx, dy = tx - car.x_m, ty - car.y_m
        c, s = torch.cos(car.yaw_rad), torch.sin(car.yaw_rad)
        ahead, left = c * dx + s * dy, c * dy - s * dx
        curvature = 2.0 * left / (ahead * ahead + left * left).clamp_min(1e-6)
        steer = (torch.atan(sc.params.wheelbase_m * curvature) / sc.params.max_steer_rad).clamp(-1.0, 1.0)
        return steer, throttle, brake

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {"lane_cmd": self.lane_cmd.clone(), "ref_d_m": self.ref_d_m.clone()}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        self.lane_cmd, self.ref_d_m = state["lane_cmd"].clone(), state["ref_d_m"].clone()
