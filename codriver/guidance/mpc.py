"""The guided controller: eq. 8 of the gesture-guidance paper over a horizon H_p on a kinematic model,
solved batched by MPPI (model predictive path integral: sample input sequences around the last plan,
roll them out, average them weighted by exp(-cost / lambda)), warm-started between steps.

Model (Frenet kinematic bicycle, inputs u = (a, delta)): s' = v cos(psi) / (1 - kappa d),
d' = v sin(psi), psi' = v tan(delta) / L - kappa s', v' = a, with psi the heading relative to the road and
kappa(s) the road's curvature; input bounds clamp the samples, the speed bounds clamp v.

Stage cost (eq. 8), summed over k = 1..H_p:
  q_accel a^2 + q_steer delta^2                                  ||u||_Qu
  + q_lateral (d - y*_ref)^2 + q_destination U_des               ||y - y*_ref||_Qalpha1, the pull to a goal
  + q_risk R                                                     Qr R: Rc of the predicted traffic + Rb
  + q_intention (U_Neg + U_Traj)                                 Qalpha2 (U_Neg + U_Traj), the gestures
  + q_speed (v - v_goal)^2 + q_heading psi^2                      ||v - v_goal||_Qv, ||phi - phi_road||_Qphi
plus q_jerk (da/dt)^2 + q_steer_rate (d delta/dt)^2, a comfort term that eq. 8 leaves to the weights' tuning,
and q_collision for every step from the first at which the car's box (grown by ``collision_margin_m``) overlaps
a predicted object's box to the horizon's end: the crash the env ends the episode with. Eq. 8's risk alone
prices a collision at a few steps of the object's Gaussian, less than a lane change's tracking error, and
cheaper the faster the car drives through it, so without this term MPPI would drive through a stopped car
that no hint steers it around.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from codriver.envs.frenet import frenet_project
from codriver.envs.lanes import lane_position
from codriver.envs.traffic.lanes import lane_center_d_m
from codriver.guidance import gestures
from codriver.guidance.hints import HintState, expire, where
from codriver.guidance.potentials import (
    PotentialConfig,
    destination_potential,
    obstacle_potential,
    trajectory_potential,
)
from codriver.guidance.prediction import constant_velocity_prediction
from codriver.guidance.risk import (
    RiskConfig,
    bird_eye_grid,
    boundary_risk,
    frenet_of_world_points,
    object_risk,
    traffic_risk,
)


@dataclass(frozen=True)
class MpcConfig:
    """Horizon, sampling and weights of the controller (module docstring)."""

    horizon: int = 25
    """H_p, model steps."""
    dt_s: float = 0.1
    samples: int = 128
    temperature: float = 0.1
    """lambda, as a fraction of the spread of the sampled costs (median - min) each step."""
    noise_accel_mps2: float = 1.0
    noise_steer_rad: float = 0.01
    noise_correlation: float = 0.8
    """AR(1) correlation of the sampled noise between steps (smooth candidate inputs)."""
    accel_bounds_mps2: tuple = (-6.0, 2.5)
    steer_bounds_rad: tuple = (-0.3, 0.3)
    speed_bounds_mps: tuple = (0.0, 33.0)
    q_accel: float = 0.02
    q_steer: float = 2.0
    q_lateral: float = 1.0
    q_destination: float = 3.0
    q_risk: float = 1.0
    q_intention: float = 5.0
    q_speed: float = 0.2
    q_heading: float = 5.0
    q_jerk: float = 0.01
    q_steer_rate: float = 2.0
    q_collision: float = 1000.0
    collision_margin_m: tuple = (0.5, 0.2)
    """(longitudinal, lateral) m added to the half-sums of the car's and an object's length and width."""
    speed_step_mps: float = 3.0
    """A SpeedUp / SlowDown gesture moves v_goal by this."""
    accel_per_throttle_mps2: float = 3.0
    decel_per_brake_mps2: float = 8.0
    risk: RiskConfig = field(default_factory=RiskConfig)
    potentials: PotentialConfig = field(default_factory=PotentialConfig)
    trajectory_samples: int = 32


def curvature_at(bank, road_idx: torch.Tensor, s_m: torch.Tensor) -> torch.Tensor:
    """kappa [B, ...] (1/m) of each slot's road at arc lengths ``s_m`` [B, ...], linear between vertices
    (clamped to the ends on open roads, wrapped on circuits)."""
    length, ds = bank.length_m[road_idx], bank.ds_m[road_idx]
    shape = (-1,) + (1,) * (s_m.dim() - 1)
    closed = bank.closed[road_idx].view(shape)
    s = torch.where(closed, torch.remainder(s_m, length.view(shape)), s_m.clamp(min=0.0))
    pos = s / ds.view(shape)
    i = pos.floor().long()
    n = bank.n_points[road_idx].view(shape)
    i0 = torch.where(closed, torch.remainder(i, n), i.clamp(max=n - 1))
    i1 = torch.where(closed, torch.remainder(i + 1, n), (i + 1).clamp(max=n - 1))
    row = road_idx.view(shape) * bank.curvature_1pm.shape[-1]
    k0, k1 = torch.take(bank.curvature_1pm, row + i0), torch.take(bank.curvature_1pm, row + i1)
    t = (pos - i).clamp(0.0, 1.0)
    return k0 + t * (k1 - k0)


def rollout(s0, d0, psi0, v0, inputs, curvature_fn, wheelbase_m: float, cfg: MpcConfig):
    """(s, d, psi, v) [B, M, H] after each of the H steps of the inputs [B, M, H, 2] (a, delta) from the
    start state [B] (module docstring's model, explicit Euler at ``cfg.dt_s``)."""
    m = inputs.shape[1]
    s, d, psi, v = (x[:, None].expand(-1, m) for x in (s0, d0, psi0, v0))
    lo_v, hi_v = cfg.speed_bounds_mps
    out = []
    for k in range(inputs.shape[2]):
        a, delta = inputs[:, :, k, 0], inputs[:, :, k, 1]
        kappa = curvature_fn(s)
        s_rate = v * torch.cos(psi) / (1.0 - kappa * d).clamp(min=0.5)
        s, d = s + cfg.dt_s * s_rate, d + cfg.dt_s * v * torch.sin(psi)
        psi = psi + cfg.dt_s * (v * torch.tan(delta) / wheelbase_m - kappa * s_rate)
        v = (v + cfg.dt_s * a).clamp(lo_v, hi_v)
        out.append((s, d, psi, v))
    return tuple(torch.stack(x, -1) for x in zip(*out))


def plan_cost(states, inputs, last_input, context: dict, cfg: MpcConfig) -> torch.Tensor:
    """Eq. 8's cost [B, M] of rollouts ``states`` (s, d, psi, v) [B, M, H] under ``inputs`` [B, M, H, 2]
    (module docstring). ``last_input`` [B, 2] is the control applied last step; ``context`` holds
    ``lateral_ref_m``, ``speed_goal_mps``, ``half_width_m`` [B], the car's ``ego_length_m`` and
    ``ego_width_m``, the predicted ``objects`` (s, d, heading [B, K, H]; length, width, speed, active [B, K])
    and the ``hints`` (``HintState``)."""
    s, d, psi, v = states
    b, m, h = s.shape
    a, delta = inputs[..., 0], inputs[..., 1]
    cost = cfg.q_accel * a**2 + cfg.q_steer * delta**2
    cost = cost + cfg.q_lateral * (d - context["lateral_ref_m"][:, None, None]) ** 2
    cost = cost + cfg.q_speed * (v - context["speed_goal_mps"][:, None, None]) ** 2 + cfg.q_heading * psi**2
    previous = torch.cat([last_input[:, None, None, :].expand(b, m, 1, 2), inputs[:, :, :-1]], 2)
    rate = (inputs - previous) / cfg.dt_s
    cost = cost + cfg.q_jerk * rate[..., 0] ** 2 + cfg.q_steer_rate * rate[..., 1] ** 2

    obj = context["objects"]
    k = obj["s"].shape[1]
    per_step = (b * h, m)
    pts_s, pts_d = s.permute(0, 2, 1).reshape(per_step), d.permute(0, 2, 1).reshape(per_step)

    def per_time(x):  # [B, K, H] -> [B * H, K]
        return x.permute(0, 2, 1).reshape(b * h, k)

    def per_time_const(x):  # [B, K] -> [B * H, K]
        return x[:, None, :].expand(b, h, k).reshape(b * h, k)

    rc = object_risk(
        pts_s,
        pts_d,
        per_time(obj["s"]),
        per_time(obj["d"]),
        per_time(obj["heading"]),
        per_time_const(obj["length"]),
        per_time_const(obj["width"]),
        per_time_const(obj["speed"]),
        per_time_const(obj["active"].float()),
        cfg.risk,
    )
    rc = rc.view(b, h, m).permute(0, 2, 1)
    rb = boundary_risk(d, context["half_width_m"][:, None, None], cfg.risk)
    cost = cost + cfg.q_risk * (rc + rb)
    margin_s, margin_d = cfg.collision_margin_m
    reach_s = 0.5 * (context["ego_length_m"] + per_time_const(obj["length"])) + margin_s  # [B * H, K]
    reach_d = 0.5 * (context["ego_width_m"] + per_time_const(obj["width"])) + margin_d
    overlap = ((pts_s[:, :, None] - per_time(obj["s"])[:, None, :]).abs() < reach_s[:, None, :]) & (
        (pts_d[:, :, None] - per_time(obj["d"])[:, None, :]).abs() < reach_d[:, None, :]
    )
    hit = (overlap & per_time_const(obj["active"])[:, None, :]).any(-1).view(b, h, m).permute(0, 2, 1)
    crashed = hit.to(torch.int8).cummax(-1).values  # [B, M, H]: 1 from the first contact on
    cost = cost + cfg.q_collision * crashed

    hints: HintState = context["hints"]
    points = torch.stack([s, d], -1).reshape(b, m * h, 2)
    pc = cfg.potentials
    # Hints are rare: a potential is evaluated only while some slot has it on.
    if bool(hints.obstacle_on.any()):
        u_neg = obstacle_potential(points, hints.obstacle_sd, hints.obstacle_on, pc)
        cost = cost + cfg.q_intention * u_neg.view(b, m, h)
    if bool(hints.trajectory_on.any()):
        u_traj = trajectory_potential(points, hints.trajectory_sd, hints.trajectory_on, pc)
        cost = cost + cfg.q_intention * u_traj.view(b, m, h)
    if bool(hints.destination_on.any()):
        u_des = destination_potential(points, hints.destination_sd, hints.destination_on, pc)
        cost = cost + cfg.q_destination * u_des.view(b, m, h)
    return cost.sum(-1)


def correlated_noise(shape, sigma: torch.Tensor, correlation: float, generator=None, device=None) -> torch.Tensor:
    """[B, M, H, 2] AR(1) Gaussian noise e_k = rho e_(k-1) + sqrt(1 - rho^2) n_k, stationary std ``sigma`` [2]."""
    white = torch.randn(shape, generator=generator, device=device)
    h = shape[2]
    k = torch.arange(h, device=device)
    lag = (k[:, None] - k[None, :]).clamp(min=0).float()
    filt = torch.where(k[:, None] >= k[None, :], correlation**lag, 0.0) * (1.0 - correlation**2) ** 0.5
    filt[:, 0] = correlation ** k.float()
    return torch.einsum("hj,bmjc->bmhc", filt, white) * sigma


def mppi_update(nominal, cost_fn, cfg: MpcConfig, generator=None):
    """One MPPI iteration: (new plan [B, H, 2], costs [B, M]) from the plan ``nominal`` [B, H, 2].
    Sample 0 is the nominal plan itself and sample 1 full braking straight on, so the average never does
    worse than the best of them by much and a safe stop is always a candidate."""
    b, h, _ = nominal.shape
    device = nominal.device
    sigma = torch.tensor([cfg.noise_accel_mps2, cfg.noise_steer_rad], device=device)
    noise = correlated_noise((b, cfg.samples, h, 2), sigma, cfg.noise_correlation, generator, device)
    noise[:, 0] = 0.0
    lo = torch.tensor([cfg.accel_bounds_mps2[0], cfg.steer_bounds_rad[0]], device=device)
    hi = torch.tensor([cfg.accel_bounds_mps2[1], cfg.steer_bounds_rad[1]], device=device)
    inputs = torch.minimum(torch.maximum(nominal[:, None] + noise, lo), hi)
    inputs[:, 1, :, 0] = lo[0]
    inputs[:, 1, :, 1] = nominal[:, :, 1]
    cost = cost_fn(inputs)
    best = cost.min(1, keepdim=True).values
    spread = (cost.median(1, keepdim=True).values - best).clamp(min=1e-6)
    weights = torch.softmax(-(cost - best) / (cfg.temperature * spread), 1)
    return torch.einsum("bm,bmhc->bhc", weights, inputs), cost


def shift_plan(plan: torch.Tensor, steps: float) -> torch.Tensor:
    """The plan [B, H, 2] advanced by ``steps`` model steps (fractional: linear interpolation; the last
    input repeats): the warm start of the next control step."""
    h = plan.shape[1]
    t = torch.arange(h, device=plan.device, dtype=plan.dtype) + steps
    i0 = t.floor().long().clamp(max=h - 1)
    i1 = (i0 + 1).clamp(max=h - 1)
    w = (t - t.floor())[None, :, None]
    return plan[:, i0] * (1 - w) + plan[:, i1] * w


class GuidedController(TensorDictModuleBase):
    """A policy module for any traffic scenario's env (``overtake``, ``lane_change``): the MPPI solution of
    eq. 8 under the driver's hints, as the env's action. Like ``LaneExpert`` it reads the env's state, so
    call it on the td of that env's current step. Hints arrive by ``give`` (one hint object of
    ``gestures``) or ``give_batch`` (per-slot masks, the simulated gestures); ``predictor`` forecasts the
    traffic over the horizon (constant velocity unless given, e.g. ``prediction.ManeuverPredictor``)."""

    in_keys = ["observation"]
    out_keys = ["action"]

    def __init__(self, env, cfg: MpcConfig = MpcConfig(), predictor=None, seed: int = 0) -> None:
        super().__init__()
        base = getattr(env, "base_env", env)
        self.env, self.cfg = base, cfg
        self.predictor = predictor or constant_velocity_prediction
        n, device = base.batch_size[0], base.device
        self.generator = torch.Generator(device=device).manual_seed(seed)
        self.plan = torch.zeros(n, cfg.horizon, 2, device=device)
        self.last_input = torch.zeros(n, 2, device=device)
        self.last_steps = torch.full((n,), torch.iinfo(torch.int64).max, device=device)
        """Control steps of each slot's episode at the last solve: fewer now means a new episode."""
        sc = base.scenario
        self.hints = HintState.empty(n, cfg.trajectory_samples, sc.cfg.desired_speed_mps, device)
        self.wheelbase_m = float(sc.params.wheelbase_m)
        self.max_steer_rad = float(sc.params.max_steer_rad)
        self.model_t_s = (torch.arange(cfg.horizon, device=device) + 1) * cfg.dt_s

    # -- hints ----------------------------------------------------------------------------------
    def _slots(self, slot) -> torch.Tensor:
        mask = torch.zeros(self.plan.shape[0], dtype=torch.bool, device=self.plan.device)
        mask[slice(None) if slot is None else slot] = True
        return mask

    def to_frenet(self, xy_world: torch.Tensor) -> torch.Tensor:
        """(s, d) [B, N, 2] of world points [B, N, 2] on each slot's road (searched over the whole road)."""
        drive, bank = self.env.drive_state, self.env.scenario.bank
        b, n, _ = xy_world.shape
        road = drive.road_idx[:, None].expand(b, n).reshape(-1)
        s, d, _, _ = frenet_project(
            bank,
            road,
            xy_world[..., 0].reshape(-1),
            xy_world[..., 1].reshape(-1),
            torch.zeros(b * n, device=xy_world.device),
            torch.full_like(road, bank.x_m.shape[-1] // 2),
            bank.x_m.shape[-1] + 1,
        )
        return torch.stack([s, d], -1).view(b, n, 2)

    def give_batch(self, kind, mask: torch.Tensor, xy_world: torch.Tensor | None = None) -> None:
        """Apply a hint of class ``kind`` (a ``gestures`` hint class) in the slots of ``mask`` [B]:
        ``xy_world`` [B, 2] for AvoidObstacle / Destination, [B, 6, 2] sketch control points for
        Trajectory, the direction [B] (+-1) for LaneChange, unused otherwise."""
        h, cfg, sc = self.hints, self.cfg, self.env.scenario
        on = mask.float()
        if kind in (gestures.AvoidObstacle, gestures.Destination):
            sd = self.to_frenet(xy_world[:, None, :])[:, 0]
            if kind is gestures.AvoidObstacle:
                h.obstacle_sd = torch.where(mask[:, None], sd, h.obstacle_sd)
                h.obstacle_on = torch.maximum(h.obstacle_on, on)
            else:
                h.destination_sd = torch.where(mask[:, None], sd, h.destination_sd)
                h.destination_on = torch.maximum(h.destination_on, on)
                lane, _ = lane_position(sd[:, 1], sc.cfg.n_lanes, sc.cfg.lane_width_m)
                h.lane = torch.where(mask, lane, h.lane)
        elif kind is gestures.Trajectory:
            curve = gestures.sketch_trajectory(xy_world, cfg.trajectory_samples)
            sd = self.to_frenet(curve)
            h.trajectory_sd = torch.where(mask[:, None, None], sd, h.trajectory_sd)
            h.trajectory_on = torch.maximum(h.trajectory_on, on)
            lane, _ = lane_position(sd[:, -1, 1], sc.cfg.n_lanes, sc.cfg.lane_width_m)
            h.lane = torch.where(mask, lane, h.lane)
        elif kind is gestures.LaneChange:
            lane = (h.lane + xy_world.long()).clamp(0, sc.cfg.n_lanes - 1)
            h.lane = torch.where(mask, lane, h.lane)
        elif kind in (gestures.SpeedUp, gestures.SlowDown):
            step = cfg.speed_step_mps if kind is gestures.SpeedUp else -cfg.speed_step_mps
            goal = (h.speed_goal_mps + step).clamp(*cfg.speed_bounds_mps)
            h.speed_goal_mps = torch.where(mask, goal, h.speed_goal_mps)
        elif kind is gestures.Stop:
            h.speed_goal_mps = torch.where(mask, 0.0, h.speed_goal_mps)
        else:
            raise ValueError(f"unknown hint kind {kind!r}; expected one of {[k.__name__ for k in gestures.HINTS]}")

    def give(self, hint) -> None:
        """Apply one hint object of ``gestures`` (its ``slot``, or every slot when None)."""
        mask = self._slots(hint.slot)
        n, device = mask.shape[0], mask.device
        if isinstance(hint, (gestures.AvoidObstacle, gestures.Destination)):
            xy = torch.tensor([hint.x_m, hint.y_m], device=device).expand(n, 2)
        elif isinstance(hint, gestures.Trajectory):
            xy = torch.as_tensor(hint.points_xy, dtype=torch.float32, device=device)
            if xy.shape != (gestures.SKETCH_POINTS, 2):
                raise ValueError(f"Trajectory.points_xy must be {gestures.SKETCH_POINTS} (x, y) pairs, got {xy.shape}")
            xy = xy.expand(n, -1, -1)
        elif isinstance(hint, gestures.LaneChange):
            xy = torch.full((n,), hint.direction, device=device)
        else:
            xy = None
        self.give_batch(type(hint), mask, xy)

    def risk_map(self, rows: int = 64, cols: int = 32, cell_m: float = 1.0, ahead_m=None) -> torch.Tensor:
        """[B, rows, cols] the field the controller sees now on a car-aligned grid (``risk.bird_eye_grid``:
        row 0 the farthest ahead, ``ahead_m`` of it ahead of the car, column 0 the leftmost): eq. 7's
        R = Rc + Rb of the traffic as it stands plus Rnc = q_intention (U_Neg + U_Traj) of the hints, for display."""
        env, cfg = self.env, self.cfg
        drive, sc = env.drive_state, env.scenario
        car = drive.vehicle
        gx, gy = bird_eye_grid(car.x_m, car.y_m, car.yaw_rad, rows, cols, cell_m, ahead_m)
        s, d = frenet_of_world_points(sc.bank, drive.road_idx, drive.vertex_idx, gx, gy, int(rows * cell_m) + 8)
        field = traffic_risk(s, d, env.task_state.traffic, sc.half_width_m, cfg.risk)
        points, h = torch.stack([s, d], -1), self.hints
        rnc = obstacle_potential(points, h.obstacle_sd, h.obstacle_on, cfg.potentials)
        rnc = rnc + trajectory_potential(points, h.trajectory_sd, h.trajectory_on, cfg.potentials)
        return (field + cfg.q_intention * rnc).view(-1, rows, cols)

    # -- control --------------------------------------------------------------------------------
    def context(self) -> dict:
        """What the cost reads at the env's current state: references, predicted objects, hints."""
        env = self.env
        sc, drive, traffic = env.scenario, env.drive_state, env.task_state.traffic
        s, d, heading = self.predictor(traffic, self.model_t_s)
        lateral_ref = lane_center_d_m(self.hints.lane.float(), sc.cfg.n_lanes, sc.cfg.lane_width_m)
        return {
            "lateral_ref_m": lateral_ref,
            "speed_goal_mps": self.hints.speed_goal_mps,
            "half_width_m": torch.full_like(drive.s_m, sc.half_width_m),
            "ego_length_m": float(sc.cfg.ego_length_m),
            "ego_width_m": float(sc.cfg.ego_width_m),
            "objects": {
                "s": s,
                "d": d,
                "heading": heading,
                "length": traffic.length_m,
                "width": traffic.width_m,
                "speed": traffic.speed_mps,
                "active": traffic.active,
            },
            "hints": self.hints,
        }

    def restart_fresh_slots(self) -> None:
        """Blank hints, plan and last input in the slots whose episode began since the last call."""
        env = self.env
        drive, sc = env.drive_state, env.scenario
        fresh = drive.steps < self.last_steps
        self.last_steps = drive.steps.clone()
        if not fresh.any():
            return
        lane, _ = lane_position(drive.d_m, sc.cfg.n_lanes, sc.cfg.lane_width_m)
        blank = HintState.empty(fresh.shape[0], self.cfg.trajectory_samples, sc.cfg.desired_speed_mps, fresh.device)
        blank.lane = lane
        self.hints = where(fresh, blank, self.hints)
        self.plan = torch.where(fresh[:, None, None], 0.0, self.plan)
        self.last_input = torch.where(fresh[:, None], 0.0, self.last_input)

    def solve(self):
        """(accel_mps2, steer_rad) [B]: the first input of the MPPI plan at the env's current state."""
        env, cfg = self.env, self.cfg
        drive, bank = env.drive_state, env.scenario.bank
        self.restart_fresh_slots()
        self.hints = expire(self.hints, drive.s_m, drive.d_m)
        context = self.context()
        car = drive.vehicle

        def curvature(s):
            return curvature_at(bank, drive.road_idx, s)

        def cost_fn(inputs):
            states = rollout(
                drive.s_m, drive.d_m, drive.heading_error_rad, car.vx_mps, inputs, curvature, self.wheelbase_m, cfg
            )
            return plan_cost(states, inputs, self.last_input, context, cfg)

        plan, _ = mppi_update(shift_plan(self.plan, env.scenario.cfg.dt_s / cfg.dt_s), cost_fn, cfg, self.generator)
        self.plan, self.last_input = plan, plan[:, 0]
        return plan[:, 0, 0], plan[:, 0, 1]

    def controls(self):
        """(steer_cmd, throttle, brake) [B] for the env's current state."""
        accel, steer = self.solve()
        cfg = self.cfg
        throttle = (accel / cfg.accel_per_throttle_mps2).clamp(0.0, 1.0)
        brake = (-accel / cfg.decel_per_brake_mps2).clamp(0.0, 1.0)
        return (steer / self.max_steer_rad).clamp(-1.0, 1.0), throttle, brake

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        steer, throttle, brake = self.controls()
        return td.set("action", self.env.scenario.layout_action(steer, throttle, brake))
