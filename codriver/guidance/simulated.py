"""Simulated gestures: a scripted passenger who watches the road and hints to the ``GuidedController``,
with human timing noise (a reaction delay drawn per event) and pointing error (Gaussian, in metres on
the ground, each pointed point).

Rules, per env slot, each a trigger that must hold for its drawn reaction time before the gesture fires
(then it rests ``cooldown_s``):
- overtake: a vehicle ahead in the held lane within ``notice_m`` slower than the goal speed by
  ``slower_by_mps``, and a neighbouring lane free ahead and behind -> point at the vehicle (AvoidObstacle)
  and ask for that lane, by a LaneChange hand sweep or, with probability ``sketch_probability``, by
  sketching the lane change (Trajectory: six points from the car to the lane ``sketch_length_m`` ahead);
- return: driving left of the rightmost lane with the lane to the right free -> point at a destination
  ``destination_ahead_m`` ahead in that lane (keep right);
- slow down: time to collision ahead in the held lane under ``slow_ttc_s`` and no lane free -> SlowDown;
- stop: the held lane blocked within ``stop_gap_m`` and no lane free -> Stop;
- speed up: the goal speed under the desired speed and the held lane free for ``free_gap_m`` -> SpeedUp.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from codriver.envs.frenet import point_at_s
from codriver.envs.traffic.lanes import lane_center_d_m
from codriver.guidance import gestures

_EPS_S = 1e-6
"""Timers count down by dt in float32: this much left counts as run out."""
RULES = ("overtake", "return", "slow_down", "stop", "speed_up")


@dataclass(frozen=True)
class GesturerConfig:
    """Thresholds, timing and pointing noise of the simulated passenger."""

    reaction_s: tuple = (0.8, 0.3)
    """(mean, std) of the reaction delay, s, drawn per trigger (at least 0.2 s)."""
    pointing_error_m: float = 1.0
    cooldown_s: float = 3.0
    notice_m: float = 60.0
    slower_by_mps: float = 2.0
    free_ahead_m: float = 40.0
    free_behind_m: float = 15.0
    sketch_probability: float = 0.3
    sketch_length_m: float = 45.0
    destination_ahead_m: float = 40.0
    slow_ttc_s: float = 4.0
    stop_gap_m: float = 15.0
    free_gap_m: float = 80.0


class SimulatedGesturer:
    """Per env step, ``gesturer()`` reads the env's state and gives the controller the gestures that fire
    (module docstring); ``counts`` tallies them per rule."""

    def __init__(self, env, controller, cfg: GesturerConfig = GesturerConfig(), seed: int = 0) -> None:
        base = getattr(env, "base_env", env)
        self.env, self.ctl, self.cfg = base, controller, cfg
        n, device = base.batch_size[0], base.device
        self.gen = torch.Generator(device=device).manual_seed(seed)
        self.timer = {r: torch.full((n,), float("nan"), device=device) for r in RULES}
        self.rest = {r: torch.zeros(n, device=device) for r in RULES}
        self.counts = {r: 0 for r in RULES}

    def _draw(self, n: int, device) -> torch.Tensor:
        mean, std = self.cfg.reaction_s
        return (mean + std * torch.randn(n, generator=self.gen, device=device)).clamp(min=0.2)

    def _fire(self, rule: str, condition: torch.Tensor) -> torch.Tensor:
        """[B] bool: the slots where ``rule``'s condition has held for its reaction delay."""
        dt = self.env.scenario.cfg.dt_s
        timer, rest = self.timer[rule], (self.rest[rule] - dt).clamp(min=0.0)
        condition = condition & (rest <= _EPS_S)
        armed = ~torch.isnan(timer)
        timer = torch.where(condition & ~armed, self._draw(timer.shape[0], timer.device), timer)
        timer = torch.where(condition, timer - dt, float("nan"))
        fire = condition & (timer <= _EPS_S)
        self.timer[rule] = torch.where(fire, float("nan"), timer)
        self.rest[rule] = torch.where(fire, self.cfg.cooldown_s, rest)
        self.counts[rule] += int(fire.sum())
        return fire

    def _world(self, s_m: torch.Tensor, d_m: torch.Tensor) -> torch.Tensor:
        """World points [B, 2] at Frenet (s, d) [B] with the pointing error."""
        drive, bank = self.env.drive_state, self.env.scenario.bank
        x, y, heading, _ = point_at_s(bank, drive.road_idx, s_m)
        xy = torch.stack([x - torch.sin(heading) * d_m, y + torch.cos(heading) * d_m], -1)
        return xy + self.cfg.pointing_error_m * torch.randn(xy.shape, generator=self.gen, device=xy.device)

    def __call__(self) -> None:
        env, cfg, ctl = self.env, self.cfg, self.ctl
        sc, drive = env.scenario, env.drive_state
        n_lanes, width = sc.cfg.n_lanes, sc.cfg.lane_width_m
        facts = sc.lane_facts(drive, env.task_state.traffic)
        lane = ctl.hints.lane
        speed = drive.vehicle.vx_mps

        def at(x, lane_idx):
            return x.gather(1, lane_idx.clamp(0, n_lanes - 1)[:, None]).squeeze(1)

        def free(lane_idx):
            exists = (lane_idx >= 0) & (lane_idx < n_lanes)
            ahead, behind = at(facts["gaps_ahead"], lane_idx), at(facts["gaps_behind"], lane_idx)
            return exists & (ahead > cfg.free_ahead_m) & (behind > cfg.free_behind_m)

        gap, lead_v = at(facts["gaps_ahead"], lane), at(facts["lead_speed"], lane)
        goal = ctl.hints.speed_goal_mps
        blocked = (gap < cfg.notice_m) & (lead_v < goal - cfg.slower_by_mps)
        left_free, right_free = free(lane + 1), free(lane - 1)
        side = torch.where(left_free, 1, -1)
        any_free = left_free | right_free
        settled = (drive.d_m - lane_center_d_m(lane.float(), n_lanes, width)).abs() < 0.5

        overtake = self._fire("overtake", blocked & any_free)
        if overtake.any():
            half_lengths = 0.5 * (sc.cfg.ego_length_m + 4.5)
            target_d = lane_center_d_m(lane.float(), n_lanes, width)
            ctl.give_batch(gestures.AvoidObstacle, overtake, self._world(drive.s_m + gap + half_lengths, target_d))
            draw = torch.rand(lane.shape, generator=self.gen, device=lane.device)
            sketch = overtake & (draw < cfg.sketch_probability)
            sweep = overtake & ~sketch
            ctl.give_batch(gestures.LaneChange, sweep, side.float())
            if sketch.any():
                to_d = lane_center_d_m((lane + side).float(), n_lanes, width)
                frac = torch.linspace(0.0, 1.0, gestures.SKETCH_POINTS, device=lane.device)
                s_pts = drive.s_m[:, None] + cfg.sketch_length_m * frac
                q = frac * frac * frac * (10 - 15 * frac + 6 * frac * frac)
                d_pts = drive.d_m[:, None] + (to_d - drive.d_m)[:, None] * q
                pts = torch.stack([self._world(s_pts[:, j], d_pts[:, j]) for j in range(gestures.SKETCH_POINTS)], 1)
                ctl.give_batch(gestures.Trajectory, sketch, pts)

        back = self._fire("return", (lane > 0) & right_free & settled & ~blocked)
        if back.any():
            dest_d = lane_center_d_m((lane - 1).float(), n_lanes, width)
            ctl.give_batch(gestures.Destination, back, self._world(drive.s_m + cfg.destination_ahead_m, dest_d))

        ttc = gap / (speed - lead_v).clamp(min=1e-3)
        ctl.give_batch(gestures.SlowDown, self._fire("slow_down", (ttc < cfg.slow_ttc_s) & ~any_free))
        ctl.give_batch(gestures.Stop, self._fire("stop", (gap < cfg.stop_gap_m) & (lead_v < 0.5) & ~any_free))
        faster = (goal < sc.cfg.desired_speed_mps - 0.5) & (gap > cfg.free_gap_m)
        ctl.give_batch(gestures.SpeedUp, self._fire("speed_up", faster))
