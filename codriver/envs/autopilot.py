"""The take-over thesis' rudimentary autopilot (RAVAI, section 4.5), batched; also a simple expert.

RAVAI steers toward "an object [that follows] the vertex points path", so the car follows the
road smoothly without visiting every vertex: here the object is the centre-line point
``lookahead`` metres ahead of the car's foot point and the steering is pure pursuit toward it.
"The accelerator is controlled by limiting the car's speed within a minimum and maximum range":
engaged below the band, released above it, held in between (hysteresis). To drive a race car at
race speeds as well, the band's top is capped by a curvature speed profile previewed ahead
(corner speed sqrt(a_lat / |kappa|) plus braking distance), and the brake is applied above it.
A race car without ABS and traction control also needs a driver's feel for grip: the pedals are
capped so that no axle is asked for more longitudinal force than its tyres can still give beside
the cornering force (``pedal_limits``); a rear wheel spun up on a full throttle out of a slow corner
takes seconds to recover and leaves the car without rear grip in the next corner.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import torch
from tensordict.nn import TensorDictModuleBase

from codriver.envs.dynamics import GRAVITY_MPS2, axle_loads
from codriver.envs.frenet import point_at_s
from codriver.envs.roads import RoadBank
from codriver.envs.sensors import gather_window, window_vertices
from codriver.envs.vehicle import VehicleParams, VehicleState
from codriver.keys import ACTION, OBSERVATION


@dataclass(frozen=True)
class AutopilotParams:
    """Gains and limits of the autopilot (defaults: the thesis' road car at a constant speed)."""

    lookahead_m: float = 10.0
    """Distance of the followed point ahead of the car's foot point, m ..."""
    lookahead_time_s: float = 0.0
    """... plus this many seconds at the current speed."""
    speed_min_mps: float = 12.0
    speed_max_mps: float = 14.0
    """Speed band: accelerator engaged below the minimum, released above the maximum."""
    throttle_gain_per_mps: float = 1.0
    """Accelerator position per m/s below the top of the band (1 = full 1 m/s below)."""
    lateral_accel_mps2: float = 4.0
    """Corner speed limit sqrt(a_lat / |curvature|) of the previewed road."""
    brake_decel_mps2: float = 4.0
    """Deceleration assumed to reach a previewed corner's speed."""
    brake_gain_per_mps: float = 0.3
    """Brake pedal per m/s above the speed limit."""
    preview_m: float = 80.0
    preview_points: int = 32
    traction_slip: float = 0.0
    """If > 0, accelerator and brake are eased off linearly as a wheel's spin or lock slip ratio
    approaches this (a driver's traction control and threshold braking; 0 = off)."""
    grip_fraction: float = 0.0
    """If > 0, accelerator and brake are capped so that each axle's drive or brake force stays
    within this fraction of the longitudinal grip its tyres have left (``pedal_limits``; 0 = off)."""
    line: str = "centre"
    """The followed line: "centre", or "min_curvature" (the minimum-curvature racing line,
    ``line_margin_m`` from the edges; circuits only)."""
    line_margin_m: float = 1.95
    """Distance of the racing line from the track edges, m (half the car's width and a margin)."""
    reference_grip_fraction: float = 0.0
    """If > 0, the corner speeds ahead are the quasi-steady-state limit speeds of the car's point mass
    on the followed line at this fraction of its friction (``codriver.eval.reference``: friction
    circle with downforce, drag, power and brake limits) instead of sqrt(a_lat / |kappa|); circuits only."""
    reference_lead_s: float = 0.0
    """With ``reference_grip_fraction``: the previewed distances are shortened by this many seconds
    at the current speed (the lag from pedal to speed)."""


RACE_EXPERT = AutopilotParams(
    lookahead_m=8.0,
    lookahead_time_s=0.35,
    speed_min_mps=88.0,
    speed_max_mps=90.0,
    throttle_gain_per_mps=0.5,
    lateral_accel_mps2=8.0,
    brake_decel_mps2=6.0,
    brake_gain_per_mps=0.5,
    preview_m=320.0,
    preview_points=40,
    traction_slip=0.12,
    grip_fraction=0.9,
)
"""The autopilot adapted to race speeds (a simple expert for the race scenario)."""

RACE_LINE_EXPERT = dataclasses.replace(
    RACE_EXPERT,
    speed_min_mps=148.0,
    speed_max_mps=150.0,
    traction_slip=0.2,
    line="min_curvature",
    reference_grip_fraction=0.9,
    reference_lead_s=0.6,
)
"""A limit-aware race expert: the racing line at the speeds of the car's limit lap on it with 10 % of
the friction held back (docs/results.md has its laps of the real circuits)."""

RACE_EXPERTS = {"autopilot": RACE_EXPERT, "racing_line": RACE_LINE_EXPERT}
"""The race scenario's scripted experts by name (``RaceConfig.expert``)."""


class Autopilot:
    """The autopilot on one road bank and car: ``autopilot(road_idx, vertex_idx, s_m, car,
    throttle_on)`` -> (steer_cmd [-1, 1], throttle [0, 1], brake [0, 1], throttle_on), all [B].

    road_idx, vertex_idx: [B] int64 bank row and Frenet segment of each car; s_m: [B] arc length
    of its foot point; throttle_on: [B] bool, the speed band's hysteresis state. Pure given its
    constants (it compiles inside the env step).
    """

    def __init__(self, bank: RoadBank, params: VehicleParams, ap: AutopilotParams = AutopilotParams()):
        self.bank, self.params, self.ap = bank, params, ap
        ds_min = float(bank.ds_m.min())
        self.preview_stride = max(1, int(round(ap.preview_m / ap.preview_points / ds_min)))
        self.line_offset_m = self.reference_speed_mps = None
        if ap.line != "centre" or ap.reference_grip_fraction > 0:
            from codriver.eval.reference import bank_line_references

            offset, speed = bank_line_references(
                bank, params, ap.line, grip_fraction=ap.reference_grip_fraction or 1.0, margin_m=ap.line_margin_m
            )
            as_tensor = functools.partial(torch.as_tensor, dtype=bank.curvature_1pm.dtype, device=bank.device)
            self.line_offset_m = as_tensor(offset) if ap.line != "centre" else None
            self.reference_speed_mps = as_tensor(speed) if ap.reference_grip_fraction > 0 else None

    def speed_limit_ahead(
        self, road_idx: torch.Tensor, vertex_idx: torch.Tensor, speed_mps: torch.Tensor | None = None
    ) -> torch.Tensor:
        """[B] m/s: the highest speed from which every previewed vertex k (D_k ahead) can still be
        reached at its corner speed v_k, min_k sqrt(v_k^2 + 2 a_brake D_k), with v_k^2 = a_lat / |kappa_k|,
        or with ``reference_grip_fraction`` the line's limit speed and D_k shortened by
        ``reference_lead_s`` x ``speed_mps`` [B] (0 where None)."""
        bank, ap, stride = self.bank, self.ap, self.preview_stride
        idx = window_vertices(vertex_idx, ap.preview_points, bank.n_points[road_idx], bank.closed[road_idx], stride)
        steps = stride * torch.arange(ap.preview_points, device=road_idx.device)
        dist = steps[None, :] * bank.ds_m[road_idx][:, None]
        if self.reference_speed_mps is None:
            corner_sq = ap.lateral_accel_mps2 / gather_window(bank.curvature_1pm, road_idx, idx).abs().clamp_min(1e-4)
        else:
            corner_sq = gather_window(self.reference_speed_mps, road_idx, idx).square()
            if speed_mps is not None:
                dist = (dist - ap.reference_lead_s * speed_mps[:, None]).clamp_min(0.0)
        return torch.sqrt(corner_sq + 2.0 * ap.brake_decel_mps2 * dist).amin(-1)

    def line_point(self, road_idx: torch.Tensor, s_m: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(x_m, y_m) [B] of the followed line at centre-line arc length ``s_m`` [B]: the centre-line
        point, moved along its normal by the line's offset (linear between vertices)."""
        x, y, heading, i = point_at_s(self.bank, road_idx, s_m)
        if self.line_offset_m is None:
            return x, y
        bank = self.bank
        n, p = bank.n_points[road_idx], bank.s_m.shape[-1]
        s_wrapped = torch.remainder(s_m, bank.length_m[road_idx])
        t = ((s_wrapped - torch.take(bank.s_m, road_idx * p + i)) / bank.ds_m[road_idx]).clamp(0.0, 1.0)
        a0 = torch.take(self.line_offset_m, road_idx * p + i)
        a1 = torch.take(self.line_offset_m, road_idx * p + torch.remainder(i + 1, n))
        offset = a0 + t * (a1 - a0)
        return x - torch.sin(heading) * offset, y + torch.cos(heading) * offset

    def pedal_limits(self, car: VehicleState) -> tuple[torch.Tensor, torch.Tensor]:
        """[B] highest throttle and brake whose force every axle can transmit.

        An axle with normal load Fz (``axle_loads``: static split, load transfer, downforce) that
        carries its share Fz a_y / g of the cornering force has sqrt((mu Fz)^2 - (Fz a_y / g)^2)
        of longitudinal grip left (the friction circle); the throttle's drive force
        min(F_drive, P / v) and the brake force F_brake are split over the axles by
        ``drive_front_share`` and ``brake_front_share``, and scaled to ``grip_fraction`` of it.
        """
        params, fraction = self.params, self.ap.grip_fraction
        fz_front, fz_rear = axle_loads(car.ax_mps2, car.vx_mps, params)
        lateral_g = car.ay_mps2 / GRAVITY_MPS2
        left = (params.friction_mu * params.friction_mu - lateral_g * lateral_g).clamp_min(0.0).sqrt()
        grip_front, grip_rear = fraction * left * fz_front, fraction * left * fz_rear
        drive_n = torch.minimum(params.max_drive_force_n, params.max_power_w / car.vx_mps.clamp_min(1.0))
        front, rear = params.drive_front_share, 1.0 - params.drive_front_share
        throttle = torch.minimum(
            grip_front / (drive_n * front).clamp_min(1e-6), grip_rear / (drive_n * rear).clamp_min(1e-6)
        )
        front, rear = params.brake_front_share, 1.0 - params.brake_front_share
        brake = torch.minimum(
            grip_front / (params.max_brake_force_n * front).clamp_min(1e-6),
            grip_rear / (params.max_brake_force_n * rear).clamp_min(1e-6),
        )
        return throttle.clamp(0.0, 1.0), brake.clamp(0.0, 1.0)

    def __call__(
        self,
        road_idx: torch.Tensor,
        vertex_idx: torch.Tensor,
        s_m: torch.Tensor,
        car: VehicleState,
        throttle_on: torch.Tensor,
    ):
        ap, params = self.ap, self.params
        speed = torch.sqrt(car.vx_mps * car.vx_mps + car.vy_mps * car.vy_mps)
        lookahead = ap.lookahead_m + ap.lookahead_time_s * speed
        tx, ty = self.line_point(road_idx, s_m + lookahead)
        dx, dy = tx - car.x_m, ty - car.y_m
        c, s = torch.cos(car.yaw_rad), torch.sin(car.yaw_rad)
        ahead, left = c * dx + s * dy, c * dy - s * dx
        dist2 = (ahead * ahead + left * left).clamp_min(1e-6)
        # Pure pursuit: the arc through the target point has curvature 2 * left / dist^2.
        steer_rad = torch.atan(params.wheelbase_m * 2.0 * left / dist2)
        steer_cmd = (steer_rad / params.max_steer_rad).clamp(-1.0, 1.0)
        top = self.speed_limit_ahead(road_idx, vertex_idx, speed).clamp(max=ap.speed_max_mps)
        bottom = top - (ap.speed_max_mps - ap.speed_min_mps)
        throttle_on = torch.where(speed < bottom, True, torch.where(speed > top, False, throttle_on))
        throttle = torch.where(throttle_on, (ap.throttle_gain_per_mps * (top - speed)).clamp(0.0, 1.0), 0.0)
        brake = (ap.brake_gain_per_mps * (speed - top)).clamp(0.0, 1.0)
        if ap.traction_slip > 0:
            r, ground = params.wheel_radius_m, car.vx_mps.clamp_min(3.0)
            spin = (torch.maximum(car.omega_front_radps, car.omega_rear_radps) * r - car.vx_mps) / ground
            lock = (car.vx_mps - torch.minimum(car.omega_front_radps, car.omega_rear_radps) * r) / ground
            throttle = throttle * (1.0 - spin / ap.traction_slip).clamp(0.0, 1.0)
            brake = brake * (1.0 - lock / ap.traction_slip).clamp(0.0, 1.0)
        if ap.grip_fraction > 0:
            throttle_max, brake_max = self.pedal_limits(car)
            throttle, brake = torch.minimum(throttle, throttle_max), torch.minimum(brake, brake_max)
        return steer_cmd, throttle, brake, throttle_on


class AutopilotPolicy(TensorDictModuleBase):
    """The autopilot as a (privileged) policy of a ``DrivingEnv``: ``policy(td)`` writes the
    "action" the autopilot chooses for the env's current cars, in the env's action layout.

    It reads the env's internal state (pose, road index), not the observation: a simple expert
    for demonstrations, demos and tests. The speed band's hysteresis lives in the policy.
    """

    def __init__(self, env, ap: AutopilotParams = RACE_EXPERT):
        super().__init__()
        self.in_keys, self.out_keys = [OBSERVATION], [ACTION]
        scenario = env.scenario
        self.env, self.autopilot = env, Autopilot(scenario.bank, scenario.params, ap)
        self.throttle_on = torch.zeros(env.batch_size, dtype=torch.bool, device=env.device)

    def forward(self, tensordict):
        drive = self.env.drive_state
        steer, throttle, brake, self.throttle_on = self.autopilot(
            drive.road_idx, drive.vertex_idx, drive.s_m, drive.vehicle, self.throttle_on
        )
        tensordict.set(ACTION, self.env.scenario.layout_action(steer, throttle, brake))
        return tensordict
