"""Reference lap time: the quasi-steady-state limit lap of a point mass on a track's centre line or on
its minimum-curvature racing line; ``codriver-eval reference`` prints it.

Speed solver (the quasi-steady-state lap simulation, e.g. Heilmeier et al. 2019, "Minimum curvature
trajectory planning and control for an autonomous race car", section on the velocity profile): the
car is a point mass whose tyres give at most ``mu N`` in any direction (the friction circle), with
the normal force ``N = m g + k_down v^2`` (downforce). At every vertex of the line, of curvature
``kappa``, the lateral force ``m v^2 |kappa|`` takes its share of the circle and the longitudinal
force ``F_x`` what is left:

    F_x,max(v) = sqrt((mu N)^2 - (m v^2 kappa)^2)
    m dv/dt = min(F_drive, P / v, F_x,max) - R(v)          accelerating (forward pass)
    m dv/dt = -(min(F_brake, F_x,max) + R(v))               braking (backward pass)
    R(v) = c_drag v^2 + c_roll N                            drag and rolling resistance

in ``u = v^2`` along the arc length ``s``: ``du/ds = 2 dv/dt``, integrated with the classical
Runge-Kutta scheme from vertex to vertex (curvature linear in between). Each vertex's speed is capped
by the steady-state cornering limit (``max_corner_speed_sq``: the largest speed at which the lateral
force and the force holding the speed against ``R`` both fit in the circle), and by the top speed.
The forward pass runs from the slowest vertex around the closed lap until the speed it returns with
is the one it started from, the backward pass likewise against the driving direction; the profile is
the smaller of the two. The lap is a flying lap, timed from vertex 0 of the line back to it.

A point mass knows no load transfer and no axle: the whole car's friction circle drives and brakes
(a rear-wheel-drive car cannot use the front tyres to accelerate), so the reference is a bound a
real car of these parameters does not quite reach.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import sparse
from scipy.sparse.linalg import spsolve

from codriver.envs.roads import (
    DEFAULT_DS_M,
    Polyline,
    RoadBank,
    polyline_geometry,
    spline_resample,
)
from codriver.envs.tracks import get_builtin_track, list_builtin_tracks, load_track_csv
from codriver.envs.vehicle import GRAVITY_MPS2, PARAM_NAMES, VehicleParams, race_car

LINES = ("centre", "min_curvature")
CAR_WIDTH_M = 1.9
"""Width of the car the racing line keeps inside the track (a GT / touring car); the line keeps half
of it from each edge."""
N_SECTORS = 3
MAX_LAPS = 50
"""Laps a closed-lap pass may run before its start speed must be consistent."""
MIN_CURVATURE_ITERATIONS = 3
"""Linearisations of the racing line's curvature (each around the previous solution)."""


@dataclass(frozen=True)
class PointMass:
    """The VehicleParams fields the point-mass lap uses, as floats (SI units)."""

    mass_kg: float
    friction_mu: float
    drag_coef_kgpm: float
    downforce_coef_kgpm: float
    rolling_resistance_coef: float
    max_power_w: float
    max_drive_force_n: float
    max_brake_force_n: float

    @classmethod
    def of(cls, params: VehicleParams) -> PointMass:
        """The fields of one car (a batch [] ``VehicleParams``, or a batch whose cars are all equal)."""
        values = {}
        for name in cls.__dataclass_fields__:
            tensor = getattr(params, name).detach().cpu().double().reshape(-1)
            if bool((tensor != tensor[0]).any()):
                raise ValueError(
                    f"reference_lap needs one car: vehicle parameter {name} differs across the "
                    f"batch {tuple(params.batch_size)}"
                )
            values[name] = float(tensor[0])
        return cls(**values)

    def normal_force_n(self, u):
        """N = m g + k_down v^2, with u = v^2 (m^2/s^2)."""
        return self.mass_kg * GRAVITY_MPS2 + self.downforce_coef_kgpm * u

    def resistance_n(self, u):
        """R = c_drag v^2 + c_roll N."""
        return self.drag_coef_kgpm * u + self.rolling_resistance_coef * self.normal_force_n(u)

    def long_grip_n(self, u: float, kappa: float) -> float:
        """What the friction circle leaves for the longitudinal force at v^2 = u on curvature kappa."""
        grip, lateral = self.friction_mu * self.normal_force_n(u), self.mass_kg * u * abs(kappa)
        return math.sqrt(max(grip * grip - lateral * lateral, 0.0))

    def accel_mps2(self, u: float, kappa: float) -> float:
        """dv/dt at full throttle (may be negative above the top speed or at the cornering limit)."""
        drive = min(self.max_drive_force_n, self.max_power_w / max(math.sqrt(u), 1e-9), self.long_grip_n(u, kappa))
        return (drive - self.resistance_n(u)) / self.mass_kg

    def decel_mps2(self, u: float, kappa: float) -> float:
        """-dv/dt at full brake (positive)."""
        return (min(self.max_brake_force_n, self.long_grip_n(u, kappa)) + self.resistance_n(u)) / self.mass_kg


def top_speed_mps(car: PointMass) -> float:
    """Speed on a straight where the drive force meets drag and rolling resistance:
    ``P = v (c_drag v^2 + c_roll (m g + k_down v^2))`` (the real root of that cubic), or the drive
    force limit's balance ``F_drive = R(v)`` where that is lower."""
    b = car.drag_coef_kgpm + car.rolling_resistance_coef * car.downforce_coef_kgpm
    c0 = car.rolling_resistance_coef * car.mass_kg * GRAVITY_MPS2
    if b > 0:
        roots = np.roots([b, 0.0, c0, -car.max_power_w])
        v_power = float(max(r.real for r in roots if abs(r.imag) < 1e-9 * abs(r) and r.real > 0))
        v_force = math.sqrt(max(car.max_drive_force_n - c0, 0.0) / b)
    else:
        v_power, v_force = (car.max_power_w / c0, math.inf) if c0 > 0 else (math.inf, math.inf)
    return min(v_power, v_force)


def max_corner_speed_sq(car: PointMass, curvature_1pm: np.ndarray) -> np.ndarray:
    """Largest steady-state v^2 [N] on each curvature: the lateral force and the longitudinal force
    holding the speed against drag and rolling both inside the friction circle,

        (m v^2 kappa)^2 + R(v)^2 <= (mu N(v))^2,

    a quadratic ``a u^2 + b u + c <= 0`` in u = v^2 with c < 0; its smallest positive root (inf where
    downforce lets the grip outgrow the need at every speed). Without drag and rolling this is
    ``v^2 = mu m g / (m |kappa| - mu k_down)``.
    """
    m, mu, k = car.mass_kg, car.friction_mu, car.downforce_coef_kgpm
    mg = m * GRAVITY_MPS2
    slope = car.drag_coef_kgpm + car.rolling_resistance_coef * k
    offset = car.rolling_resistance_coef * mg
    a = (m * curvature_1pm) ** 2 + slope**2 - (mu * k) ** 2
    b = 2.0 * (slope * offset - mu * mu * k * mg)
    c = offset**2 - (mu * mg) ** 2
    if c >= 0:
        raise ValueError(
            f"rolling_resistance_coef {car.rolling_resistance_coef} >= friction_mu {mu}: the car "
            f"cannot overcome its rolling resistance"
        )
    disc = b * b - 4.0 * a * c
    with np.errstate(divide="ignore", invalid="ignore"):
        # the smaller positive root, in the form that stays finite as a -> 0: u = 2c / (-b - sqrt(disc))
        root = 2.0 * c / (-b - np.sqrt(np.maximum(disc, 0.0)))
    no_root = (a < 0) & ((disc < 0) | (b <= 0))  # concave with no positive root: feasible at every speed
    return np.where(no_root | ~(root > 0), np.inf, root)


def _rk4_step(rate, u0: float, kappa0: float, kappa1: float, ds_m: float) -> float:
    """u after ``ds_m`` of du/ds = 2 rate(u, kappa), kappa linear from kappa0 to kappa1."""
    kappa_mid = 0.5 * (kappa0 + kappa1)
    k1 = 2.0 * rate(u0, kappa0)
    k2 = 2.0 * rate(max(u0 + 0.5 * ds_m * k1, 0.0), kappa_mid)
    k3 = 2.0 * rate(max(u0 + 0.5 * ds_m * k2, 0.0), kappa_mid)
    k4 = 2.0 * rate(max(u0 + ds_m * k3, 0.0), kappa1)
    return max(u0 + ds_m / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4), 0.0)


def _closed_pass(rate, u_max: np.ndarray, curvature_1pm: np.ndarray, seg_m: np.ndarray, start: int) -> np.ndarray:
    """v^2 [N] of one pass around the closed lap in the order of the arrays (``seg_m[i]``: vertex i
    to i + 1), from ``start`` at its cap, repeated until the lap returns with its start speed."""
    n = len(u_max)
    u, kappa, seg = u_max.tolist(), curvature_1pm.tolist(), seg_m.tolist()
    order = [(start + j) % n for j in range(n)]
    u_start = u[start]
    for _ in range(MAX_LAPS):
        profile = [0.0] * n
        profile[start] = u_start
        for i in order:
            j = (i + 1) % n
            u_next = min(u[j], _rk4_step(rate, profile[i], kappa[i], kappa[j], seg[i]))
            if j == start:
                break
            profile[j] = u_next
        if u_next >= u_start * (1.0 - 1e-12):
            return np.asarray(profile)
        u_start = u_next
    raise RuntimeError(f"the closed-lap speed did not settle within {MAX_LAPS} laps")


def speed_profile_mps(car: PointMass, curvature_1pm: np.ndarray, seg_m: np.ndarray) -> np.ndarray:
    """Limit speed [N] at each vertex of a closed line (``seg_m[i]``: length of vertex i to i + 1)."""
    u_max = np.minimum(max_corner_speed_sq(car, curvature_1pm), top_speed_mps(car) ** 2)
    if not np.isfinite(u_max).any():
        raise ValueError("the car has no speed limit on this line (no drag, rolling resistance or tight corner)")
    start = int(np.argmin(u_max))
    forward = _closed_pass(car.accel_mps2, u_max, curvature_1pm, seg_m, start)
    reverse = _closed_pass(
        car.decel_mps2, u_max[::-1].copy(), curvature_1pm[::-1].copy(), np.roll(seg_m[::-1], -1), len(u_max) - 1 - start
    )[::-1]
    return np.sqrt(np.minimum(forward, reverse))


@dataclass
class ReferenceLap:
    """A reference lap: the line, its speed profile over distance, lap and sector times."""

    track: str
    line: str  # "centre" or "min_curvature"
    lap_time_s: float
    sector_times_s: np.ndarray  # [N_SECTORS] s, equal-distance sectors from vertex 0
    s_m: np.ndarray  # [N] m, arc length of each vertex of the line
    speed_mps: np.ndarray  # [N] m/s, limit speed at each vertex
    time_s: np.ndarray  # [N] s, time at each vertex since vertex 0
    curvature_1pm: np.ndarray  # [N] 1/m, signed curvature of the line
    x_m: np.ndarray  # [N] m, the line driven
    y_m: np.ndarray  # [N] m
    length_m: float

    @property
    def top_speed_mps(self) -> float:
        return float(self.speed_mps.max())

    @property
    def min_speed_mps(self) -> float:
        return float(self.speed_mps.min())


def track_polyline(track, ds_m: float = DEFAULT_DS_M) -> tuple[str, Polyline]:
    """(name, closed evenly resampled centre line) of a built-in name, a track CSV path, a ``Polyline``
    or a one-road ``RoadBank`` (``bank[r:r + 1]``)."""
    if isinstance(track, RoadBank):
        if tuple(track.batch_size) != (1,):
            raise ValueError(
                f"reference_lap takes one road: got a RoadBank of batch {tuple(track.batch_size)} "
                f"(pass bank[r:r + 1] or bank.polyline(r))"
            )
        track = track.polyline(0)
    if isinstance(track, Polyline):
        if not track.closed:
            raise ValueError("reference_lap needs a closed circuit, got an open road")
        return "polyline", track
    name = str(track)
    if name in list_builtin_tracks():
        return name, get_builtin_track(name, ds_m)
    path = Path(name)
    if not path.is_file():
        raise ValueError(f"track={name!r}: neither a built-in track {list_builtin_tracks()} nor a track CSV file")
    return path.stem, load_track_csv(path, ds_m)


def left_normals(xy: np.ndarray) -> np.ndarray:
    """[N, 2] unit left normals of a closed polyline at its vertex tangents."""
    tangent = polyline_geometry(xy, True)["tangent_rad"]
    return np.stack([-np.sin(tangent), np.cos(tangent)], axis=1)


def min_curvature_offsets(
    centre: Polyline, margin_m: float = CAR_WIDTH_M / 2, iterations: int = MIN_CURVATURE_ITERATIONS
) -> np.ndarray:
    """Lateral offsets alpha [N] (m, positive left, along the centre line's normals) of the
    minimum-curvature line: Heilmeier et al. 2019, the quadratic programme

        min_alpha sum_i kappa_i(alpha)^2   s.t.   -w_right,i + margin <= alpha_i <= w_left,i - margin,

    with the curvature of the closed line ``p_i = r_i + alpha_i n_i`` written as
    ``kappa = (p' x p'') / |p'|^3`` and linearised by holding the first derivative ``p'`` at the
    previous solution (the centre line first), so that ``kappa = c + K alpha`` is linear through
    ``p''``. Derivatives are periodic central differences over the vertex index (the paper uses the
    cubic spline's); each linearisation is the box-constrained QP ``min |c + K alpha|^2``
    (``box_qp``).
    """
    xy = np.asarray(centre.xy, dtype=np.float64)
    n = len(xy)
    low = -np.asarray(centre.width_right_m) + margin_m
    high = np.asarray(centre.width_left_m) - margin_m
    if (narrow := np.flatnonzero(low > high)).size:
        raise ValueError(
            f"the track is narrower than the margin 2 x {margin_m} m at vertex {narrow[0]} "
            f"(width {high[narrow[0]] - low[narrow[0]] + 2 * margin_m:.2f} m)"
        )
    normal = left_normals(xy)
    second = sparse.diags([1.0, -2.0, 1.0], [-1, 0, 1], shape=(n, n), format="lil")
    second[0, n - 1] = second[n - 1, 0] = 1.0
    second = second.tocsr()
    second_xy = second @ xy
    alpha = np.zeros(n)
    for _ in range(iterations):
        p = xy + alpha[:, None] * normal
        first = 0.5 * (np.roll(p, -1, axis=0) - np.roll(p, 1, axis=0))
        scale = 1.0 / np.linalg.norm(first, axis=1) ** 3
        cross_x, cross_y = first[:, 0] * scale, first[:, 1] * scale
        curvature_matrix = sparse.diags(cross_x) @ second @ sparse.diags(normal[:, 1]) - sparse.diags(
            cross_y
        ) @ second @ sparse.diags(normal[:, 0])
        curvature_centre = cross_x * second_xy[:, 1] - cross_y * second_xy[:, 0]
        curvature_matrix = curvature_matrix.tocsr()
        alpha = box_qp(
            (curvature_matrix.T @ curvature_matrix).tocsc(), curvature_matrix.T @ curvature_centre, low, high, alpha
        )
    return alpha


def box_qp(
    hessian,
    gradient0: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    start: np.ndarray,
    max_iter: int = 500,
    rtol: float = 1e-10,
) -> np.ndarray:
    """argmin 0.5 x'Hx + g'x subject to low <= x <= high, H sparse positive definite: Bertsekas' (1982)
    projected Newton method (Newton steps on the variables not held at a bound, those within
    ``eps`` of a bound with the gradient pushing out being held; projected onto the box; Armijo
    backtracking), stopped when a step lowers the objective by less than ``rtol`` of its size. The
    curvature QP's Hessian is a periodic band whose condition number grows with N^4 (second
    differences), where scipy's first-order bounded solvers (L-BFGS-B, ``lsq_linear``) need minutes;
    a sparse direct solve per step takes milliseconds."""
    x = np.clip(start, low, high)

    def objective(v):
        return 0.5 * v @ (hessian @ v) + gradient0 @ v

    value = objective(x)
    for _ in range(max_iter):
        grad = hessian @ x + gradient0
        eps = min(1e-3, float(np.abs(x - np.clip(x - grad, low, high)).max()))
        held = ((x <= low + eps) & (grad > 0)) | ((x >= high - eps) & (grad < 0))
        free = np.flatnonzero(~held)
        step = np.zeros_like(x)
        step[free] = spsolve(hessian[free][:, free].tocsc(), -grad[free])
        t = 1.0
        while True:
            trial = np.clip(x + t * step, low, high)
            new_value = objective(trial)
            if new_value <= value + 1e-4 * grad @ (trial - x) or t < 1e-10:
                break
            t *= 0.5
        converged = value - new_value <= rtol * abs(value)
        x, value = trial, min(value, new_value)
        if converged:
            return x
    raise RuntimeError(f"box_qp did not converge in {max_iter} iterations")


def racing_line(centre: Polyline, margin_m: float = CAR_WIDTH_M / 2, ds_m: float = DEFAULT_DS_M) -> Polyline:
    """The minimum-curvature line (``min_curvature_offsets``) splined and resampled every ``ds_m``,
    with its distances to the track edges as widths."""
    alpha = min_curvature_offsets(centre, margin_m)
    xy = np.asarray(centre.xy) + alpha[:, None] * left_normals(np.asarray(centre.xy))
    line = Polyline(xy, np.asarray(centre.width_right_m) + alpha, np.asarray(centre.width_left_m) - alpha, True)
    return spline_resample(line, ds_m)


def bank_line_references(
    bank: RoadBank,
    params: VehicleParams,
    line: str = "centre",
    *,
    grip_fraction: float = 1.0,
    margin_m: float = CAR_WIDTH_M / 2,
) -> tuple[np.ndarray, np.ndarray]:
    """(offset_m [R, P], speed_mps [R, P]) at every vertex of every road of ``bank`` (closed roads only):
    the lateral offset of the driven ``line`` from the centre line (m, positive left, along the centre
    line's vertex normals; ``min_curvature_offsets`` for "min_curvature", 0 for "centre") and the
    quasi-steady-state limit speed at that point of the line (``speed_profile_mps``) of the point mass
    of ``params`` with its friction coefficient scaled by ``grip_fraction`` (a driver's margin below
    the limit). Unlike ``reference_lap`` the line is not resampled: vertex i of the line is the
    centre line's vertex i moved along its normal, so a car's Frenet vertex indexes both tables.
    Padding vertices past a road's ``n_points`` hold its last valid vertex's values."""
    if line not in LINES:
        raise ValueError(f"line={line!r}: choose one of {list(LINES)}")
    if not 0.0 < grip_fraction <= 1.0:
        raise ValueError(f"grip_fraction must be in (0, 1], got {grip_fraction}")
    if not bool(bank.closed.all()):
        raise ValueError("bank_line_references needs closed roads (circuits): the limit lap is a closed lap")
    car = PointMass.of(params)
    car = dataclasses.replace(car, friction_mu=car.friction_mu * grip_fraction)
    rows, width = bank.curvature_1pm.shape
    offset, speed = np.zeros((rows, width)), np.zeros((rows, width))
    for r in range(rows):
        road_bytes, n = _road_bytes(bank, r)
        alpha, limit = _road_line_reference(road_bytes, n, car, line, margin_m)
        offset[r, :n], offset[r, n:] = alpha, alpha[-1]
        speed[r, :n], speed[r, n:] = limit, limit[-1]
    return offset, speed


@functools.lru_cache(maxsize=1024)
def _road_line_reference(
    road_bytes: bytes, n: int, car: PointMass, line: str, margin_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """(offset_m [n], speed_mps [n]) of one road (``bank_line_references``), computed once per road,
    car, line and margin (an env's recording and DAgger experts share a bank)."""
    x, y, right, left = np.frombuffer(road_bytes, np.float64).reshape(4, n)
    xy = np.stack([x, y], 1)
    centre = Polyline(xy, right, left, True)
    alpha = min_curvature_offsets(centre, margin_m) if line == "min_curvature" else np.zeros(n)
    geo = polyline_geometry(xy + alpha[:, None] * left_normals(xy), True)
    seg_m = np.diff(np.append(geo["s_m"], geo["length_m"]))
    return alpha, speed_profile_mps(car, geo["curvature_1pm"], seg_m)


def reference_lap(
    track,
    params: VehicleParams | PointMass | None = None,
    line: str = "centre",
    *,
    margin_m: float = CAR_WIDTH_M / 2,
    ds_m: float = DEFAULT_DS_M,
) -> ReferenceLap:
    """The quasi-steady-state limit lap of ``params`` (default ``race_car()``) on ``track`` (a
    built-in name, a track CSV path, a closed ``Polyline`` or a one-road ``RoadBank``), driving its
    centre line or, with ``line="min_curvature"``, its minimum-curvature racing line kept
    ``margin_m`` inside the edges (see the module docstring)."""
    if line not in LINES:
        raise ValueError(f"line={line!r}: choose one of {list(LINES)}")
    car = params if isinstance(params, PointMass) else PointMass.of(race_car() if params is None else params)
    name, centre = track_polyline(track, ds_m)
    driven = centre if line == "centre" else racing_line(centre, margin_m, ds_m)
    xy = np.asarray(driven.xy, dtype=np.float64)
    geo = polyline_geometry(xy, True)
    seg_m = np.diff(np.append(geo["s_m"], geo["length_m"]))
    speed = speed_profile_mps(car, geo["curvature_1pm"], seg_m)
    seg_time_s = 2.0 * seg_m / (speed + np.roll(speed, -1))  # exact under constant acceleration
    t_m = np.concatenate([[0.0], np.cumsum(seg_time_s)])
    length = float(geo["length_m"])
    bounds = np.interp(np.linspace(0.0, length, N_SECTORS + 1), np.append(geo["s_m"], length), t_m)
    return ReferenceLap(
        track=name,
        line=line,
        lap_time_s=float(t_m[-1]),
        sector_times_s=np.diff(bounds),
        s_m=geo["s_m"],
        speed_mps=speed,
        time_s=t_m[:-1],
        curvature_1pm=geo["curvature_1pm"],
        x_m=xy[:, 0],
        y_m=xy[:, 1],
        length_m=length,
    )


def format_reference(ref: ReferenceLap, solve_s: float | None = None) -> str:
    """A short table: lap and sector times, top and minimum speed, line length."""
    rows = [("track", ref.track), ("line", ref.line), ("lap time", f"{ref.lap_time_s:.3f} s")]
    rows += [(f"sector {k + 1}", f"{t:.3f} s") for k, t in enumerate(ref.sector_times_s)]
    rows += [
        ("top speed", f"{ref.top_speed_mps:.1f} m/s ({ref.top_speed_mps * 3.6:.0f} km/h)"),
        ("min speed", f"{ref.min_speed_mps:.1f} m/s ({ref.min_speed_mps * 3.6:.0f} km/h)"),
        ("length", f"{ref.length_m:.0f} m"),
    ]
    if solve_s is not None:
        rows.append(("solved in", f"{solve_s:.2f} s"))
    width = max(len(key) for key, _ in rows)
    return "\n".join(f"{key.ljust(width)}  {value}" for key, value in rows) + "\n"


USAGE = (
    "usage: codriver-eval reference track=<track CSV or built-in name> [line=centre|min_curvature] "
    "[vehicle=race_car|road_car] [<vehicle field>=<value> ...] [margin_m=<m>] [ds_m=<m>]"
)


def main(argv: list[str] | None = None) -> int:
    """``codriver-eval reference track=... [line=...] [vehicle=...]``: print the reference lap."""
    from codriver.envs.factory import VEHICLE_PRESETS

    args = sys.argv[1:] if argv is None else argv
    if any(arg in ("-h", "--help") for arg in args):
        print(USAGE)
        return 0
    options = {"line": "centre", "vehicle": "race_car"}
    overrides, solver = {}, {}
    for arg in args:
        key, sep, value = arg.partition("=")
        if not sep:
            raise SystemExit(f"{arg!r}: expected key=value\n{USAGE}")
        if key in ("track", "line", "vehicle"):
            options[key] = value
        elif key in ("margin_m", "ds_m"):
            solver[key] = float(value)
        elif key in PARAM_NAMES:
            overrides[key] = float(value)
        else:
            raise SystemExit(f"unknown option {key!r}\n{USAGE}")
    if "track" not in options:
        raise SystemExit(f"track=... is required\n{USAGE}")
    if options["vehicle"] not in VEHICLE_PRESETS:
        raise SystemExit(f"vehicle={options['vehicle']!r}: choose one of {sorted(VEHICLE_PRESETS)}")
    params = VEHICLE_PRESETS[options["vehicle"]](**overrides)
    t0 = time.perf_counter()
    ref = reference_lap(options["track"], params, options["line"], **solver)
    print(format_reference(ref, time.perf_counter() - t0), end="")
    return 0


@functools.lru_cache(maxsize=64)
def _centre_lap_time_s(track: str, car: PointMass) -> float:
    return reference_lap(track, car).lap_time_s


@functools.lru_cache(maxsize=1024)
def _road_lap_time_s(road_bytes: bytes, n: int, car: PointMass) -> float:
    x, y, right, left = np.frombuffer(road_bytes, np.float64).reshape(4, n)
    return reference_lap(Polyline(np.stack([x, y], 1), right, left, True), car).lap_time_s


def road_reference_lap_times_s(bank: RoadBank, car: PointMass, road_idx) -> np.ndarray | None:
    """Centre-line reference lap time of each road ``road_idx`` [B] of ``bank`` (rows; computed once
    per road and car), or None where the bank holds an open road."""
    if not bool(bank.closed.all()):
        return None
    return np.asarray([_road_lap_time_s(*_road_bytes(bank, int(r)), car) for r in np.asarray(road_idx).reshape(-1)])


def _road_bytes(bank: RoadBank, r: int) -> tuple[bytes, int]:
    """(bytes of road ``r``'s x, y, right and left widths as float64 [4, n], n): a hashable key."""
    line = bank.polyline(r)
    columns = [np.asarray(line.xy)[:, 0], np.asarray(line.xy)[:, 1], line.width_right_m, line.width_left_m]
    return np.stack(columns).astype(np.float64).tobytes(), len(line.xy)


def env_reference_lap_time_s(env) -> float | None:
    """The centre-line reference lap time of the env's track and car (computed once per track and
    car), or None where the env does not drive one fixed track (``cfg.track`` unset or absent)."""
    scenario = getattr(getattr(env, "base_env", env), "scenario", None)
    track = getattr(getattr(scenario, "cfg", None), "track", None)
    if track is None:
        return None
    return _centre_lap_time_s(str(track), PointMass.of(scenario.params))
