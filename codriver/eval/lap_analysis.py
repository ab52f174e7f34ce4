"""Lap analysis: a driven race episode against the car's reference lap (``codriver.eval.reference``).

Everything is a function of the distance along the centre line from the start line (the env's
``progress``), the axis the reference lap is solved on:

- ``time_delta_s``: time driven minus the reference's time to the same distance (positive: behind),
  ``t(s) - t_ref(s)``; its slope ``d delta / ds = 1/v - 1/v_ref`` shows where time goes, its
  jumps the corners;
- the reference speed at the driven distance, and the racing line's where one is given;
- ``path_accelerations_mps2``: longitudinal and lateral acceleration of the driven path, as a
  data logger's GPS channel gives them (the tangential and normal components of the path's second
  derivative), against the friction circle ``mu (m g + k_down v^2) / m`` of the reference's
  point mass (``grip_used``: the fraction of it the car used);
- sector times (equal-distance sectors from the start line, as the env's ``sector_times``) and
  phase times: the lap cut at every reference-speed peak and valley, so each phase is a braking
  zone into a corner or the exit out of it.

The reference is a flying lap; an evaluation episode starts standing at the line, so the delta
starts with the launch (the first sector's loss includes it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import find_peaks

from codriver.envs.vehicle import GRAVITY_MPS2
from codriver.eval.reference import PointMass, ReferenceLap

PHASE_PROMINENCE_MPS = 3.0
"""A reference-speed peak or valley bounds a phase when it stands out by at least this much."""


@dataclass(frozen=True)
class LapTrace:
    """One driven episode, each field [T] per control step (the state after each action)."""

    distance_m: np.ndarray  # m along the centre line since the start line (the env's progress)
    time_s: np.ndarray  # s since the start
    x_m: np.ndarray  # m, world position of the car
    y_m: np.ndarray
    speed_mps: np.ndarray  # m/s
    steer: np.ndarray  # steering command in [-1, 1], positive left
    throttle: np.ndarray  # [0, 1]
    brake: np.ndarray  # [0, 1]
    dt_s: float

    def __post_init__(self):
        n = len(self.distance_m)
        for name in ("time_s", "x_m", "y_m", "speed_mps", "steer", "throttle", "brake"):
            if np.shape(getattr(self, name)) != (n,):
                raise ValueError(f"LapTrace: {name} has shape {np.shape(getattr(self, name))}, distance_m ({n},)")


@dataclass(frozen=True)
class PhaseLoss:
    """Time lost in one phase of the lap (from ``start_m`` to ``end_m`` along the centre line)."""

    kind: str  # "braking" (into a reference-speed valley) or "exit" (out of one)
    start_m: float
    end_m: float
    corner_m: float  # the valley (corner) this phase belongs to
    time_s: float  # driven (NaN where the car did not get through it)
    reference_s: float
    min_speed_mps: float  # driven, NaN where not reached
    reference_min_speed_mps: float

    @property
    def loss_s(self) -> float:
        return self.time_s - self.reference_s


@dataclass
class LapAnalysis:
    """``analyse_lap``'s result; per-step arrays [T] are aligned with ``trace``."""

    name: str
    trace: LapTrace
    reference: ReferenceLap
    racing_line: ReferenceLap | None
    time_delta_s: np.ndarray
    reference_speed_mps: np.ndarray
    racing_line_speed_mps: np.ndarray | None
    long_accel_mps2: np.ndarray
    lat_accel_mps2: np.ndarray
    grip_limit_mps2: np.ndarray  # the friction circle's radius at each step's speed
    sector_times_s: np.ndarray  # [S], NaN for sectors not completed
    reference_sector_times_s: np.ndarray  # [S]
    phases: list[PhaseLoss]
    lap_time_s: float  # NaN where the lap was not completed

    @property
    def grip_used(self) -> np.ndarray:
        """[T]: |a| / the friction circle's radius at the step's speed (1: at the limit)."""
        return np.hypot(self.long_accel_mps2, self.lat_accel_mps2) / self.grip_limit_mps2

    @property
    def mean_grip_used(self) -> float:
        """Mean of ``grip_used`` over the steps where it is defined (NaN if none)."""
        used = self.grip_used
        used = used[np.isfinite(used)]
        return float(used.mean()) if used.size else math.nan

    def worst_phases(self, n: int = 5) -> list[PhaseLoss]:
        """The ``n`` phases that lost the most time (completed phases only)."""
        done = [p for p in self.phases if math.isfinite(p.loss_s)]
        return sorted(done, key=lambda p: p.loss_s, reverse=True)[:n]

    def summary(self) -> dict:
        """JSON-ready figures: lap and sector times, ratios, grip used, the worst phases."""

        def num(x):
            return float(x) if math.isfinite(float(x)) else None

        return {
            "name": self.name,
            "lap_time_s": num(self.lap_time_s),
            "reference_lap_time_s": self.reference.lap_time_s,
            "racing_line_lap_time_s": None if self.racing_line is None else self.racing_line.lap_time_s,
            "lap_time_ratio": num(self.lap_time_s / self.reference.lap_time_s),
            "distance_m": float(self.trace.distance_m.max(initial=0.0)),
            "length_m": self.reference.length_m,
            "mean_grip_used": num(self.mean_grip_used),
            "sectors": [
                {"sector": k + 1, "time_s": num(t), "reference_s": float(r), "loss_s": num(t - r)}
                for k, (t, r) in enumerate(zip(self.sector_times_s, self.reference_sector_times_s))
            ],
            "phases": [
                {
                    "kind": p.kind,
                    "start_m": p.start_m,
                    "end_m": p.end_m,
                    "corner_m": p.corner_m,
                    "time_s": num(p.time_s),
                    "reference_s": p.reference_s,
                    "loss_s": num(p.loss_s),
                    "min_speed_mps": num(p.min_speed_mps),
                    "reference_min_speed_mps": p.reference_min_speed_mps,
                }
                for p in self.phases
            ],
        }


def path_accelerations_mps2(x_m: np.ndarray, y_m: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Longitudinal and lateral (positive left) acceleration [T] of a path sampled every ``dt_s``:
    with velocity ``v = dp/dt`` and acceleration ``a = d^2p/dt^2`` (second-order central
    differences, one-sided at the ends), ``a_long = a . v / |v|`` and ``a_lat = (v x a) / |v|``.
    On a circle of radius r at constant speed ``a_lat = v^2 / r``."""
    x_m, y_m = np.asarray(x_m, np.float64), np.asarray(y_m, np.float64)
    if len(x_m) < 3:
        return np.full(len(x_m), np.nan), np.full(len(x_m), np.nan)
    vx, vy = np.gradient(x_m, dt_s, edge_order=2), np.gradient(y_m, dt_s, edge_order=2)
    ax, ay = np.gradient(vx, dt_s, edge_order=2), np.gradient(vy, dt_s, edge_order=2)
    speed = np.hypot(vx, vy)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (ax * vx + ay * vy) / speed, (vx * ay - vy * ax) / speed


def friction_limit_mps2(car: PointMass, speed_mps) -> np.ndarray:
    """Radius of the point mass's friction circle: ``mu (m g + k_down v^2) / m``."""
    return car.friction_mu * car.normal_force_n(np.square(np.asarray(speed_mps, np.float64))) / car.mass_kg


def reference_time_at_s(ref: ReferenceLap, distance_m) -> np.ndarray:
    """Reference time to cover ``distance_m`` from the start line (whole laps at the lap time)."""
    distance_m = np.asarray(distance_m, np.float64)
    laps, within = np.divmod(distance_m, ref.length_m)
    s = np.append(ref.s_m, ref.length_m)
    t = np.append(ref.time_s, ref.lap_time_s)
    return laps * ref.lap_time_s + np.interp(within, s, t)


def reference_speed_at_s(ref: ReferenceLap, distance_m) -> np.ndarray:
    """Reference speed at ``distance_m`` (periodic over the lap)."""
    s = np.append(ref.s_m, ref.length_m)
    return np.interp(
        np.mod(np.asarray(distance_m, np.float64), ref.length_m), s, np.append(ref.speed_mps, ref.speed_mps[0])
    )


def time_at_distance_s(trace: LapTrace, query_m) -> np.ndarray:
    """When the car first reached each distance of ``query_m`` (linear between steps, from the start
    at distance 0, time 0); NaN beyond the farthest distance it reached."""
    query_m = np.asarray(query_m, np.float64)
    distance = np.concatenate([[0.0], trace.distance_m])
    time = np.concatenate([[0.0], trace.time_s])
    farthest = np.maximum.accumulate(distance)
    # the step that first reaches q, and the straight line to it from the step before
    j = np.clip(np.searchsorted(farthest, query_m, side="left"), 1, len(distance) - 1)
    d0, d1, t0, t1 = distance[j - 1], distance[j], time[j - 1], time[j]
    with np.errstate(invalid="ignore", divide="ignore"):
        fraction = np.clip((query_m - d0) / (d1 - d0), 0.0, 1.0)
    reached = np.where(query_m <= 0.0, 0.0, t0 + fraction * (t1 - t0))
    return np.where(query_m <= farthest[-1], reached, np.nan)


def centre_distance_m(centre: ReferenceLap, x_m, y_m) -> np.ndarray:
    """Distance along the centre line of ``centre`` of each point (x_m, y_m) of another line of the
    same circuit (its nearest centre-line vertex), e.g. to draw the racing line over the centre
    line's distance."""
    from scipy.spatial import cKDTree

    _, nearest = cKDTree(np.stack([centre.x_m, centre.y_m], -1)).query(np.stack([x_m, y_m], -1))
    return centre.s_m[nearest]


def _periodic_extrema(speed_mps: np.ndarray, prominence_mps: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertex indices of the peaks and valleys of a closed lap's speed profile."""
    n = len(speed_mps)
    tripled = np.concatenate([speed_mps, speed_mps, speed_mps])

    def middle(found):
        return np.sort(found[(found >= n) & (found < 2 * n)] - n)

    peaks = middle(find_peaks(tripled, prominence=prominence_mps)[0])
    valleys = middle(find_peaks(-tripled, prominence=prominence_mps)[0])
    return peaks, valleys


def lap_phases(
    ref: ReferenceLap, prominence_mps: float = PHASE_PROMINENCE_MPS
) -> list[tuple[str, float, float, float]]:
    """``(kind, start_m, end_m, corner_m)`` of every phase: the lap cut at the reference speed's
    peaks and valleys (``PHASE_PROMINENCE_MPS``) and at the start line. A phase whose next extremum
    is a valley is "braking" into that corner (``corner_m``), one whose next extremum is a peak the
    "exit" out of the valley before it."""
    peaks, valleys = _periodic_extrema(ref.speed_mps, prominence_mps)
    if not valleys.size or not peaks.size:
        return []
    length = ref.length_m
    cuts = np.unique(np.concatenate([[0.0, length], ref.s_m[peaks], ref.s_m[valleys]]))
    extrema_s = np.concatenate([ref.s_m[peaks], ref.s_m[valleys]])
    is_valley = np.concatenate([np.zeros(peaks.size, bool), np.ones(valleys.size, bool)])
    order = np.argsort(extrema_s)
    extrema_s, is_valley = extrema_s[order], is_valley[order]
    valley_s = extrema_s[is_valley]
    phases = []
    for start, end in zip(cuts[:-1], cuts[1:]):
        k = np.searchsorted(extrema_s, start, side="right") % len(extrema_s)  # the next extremum
        if is_valley[k]:
            phases.append(("braking", float(start), float(end), float(extrema_s[k])))
        else:
            before = valley_s[valley_s <= start]
            phases.append(("exit", float(start), float(end), float(before[-1] if before.size else valley_s[-1])))
    return phases


def analyse_lap(
    name: str,
    trace: LapTrace,
    reference: ReferenceLap,
    car: PointMass,
    *,
    racing_line: ReferenceLap | None = None,
    lap_time_s: float = math.nan,
    sectors: int = 3,
) -> LapAnalysis:
    """The lap analysis of ``trace`` against the centre-line ``reference`` of ``car`` (see the
    module docstring); ``racing_line`` (a min-curvature reference) is drawn beside it."""
    if reference.line != "centre":
        raise ValueError(f"analyse_lap: the reference must be the centre-line lap (got line={reference.line!r})")
    long_a, lat_a = path_accelerations_mps2(trace.x_m, trace.y_m, trace.dt_s)
    bounds = np.linspace(0.0, reference.length_m, sectors + 1)
    racing_speed = None
    if racing_line is not None:
        racing_s = centre_distance_m(reference, racing_line.x_m, racing_line.y_m)
        racing_speed = np.interp(
            np.mod(trace.distance_m, reference.length_m), racing_s, racing_line.speed_mps, period=reference.length_m
        )
    phases = []
    for kind, start, end, corner in lap_phases(reference):
        t_start, t_end = time_at_distance_s(trace, [start, end])
        inside = (trace.distance_m >= start) & (trace.distance_m <= end) & math.isfinite(t_end)
        in_ref = (reference.s_m >= start) & (reference.s_m <= end)
        phases.append(
            PhaseLoss(
                kind=kind,
                start_m=start,
                end_m=end,
                corner_m=corner,
                time_s=float(t_end - t_start),
                reference_s=float(np.diff(reference_time_at_s(reference, [start, end]))[0]),
                min_speed_mps=float(trace.speed_mps[inside].min())
                if inside.any() and math.isfinite(t_end)
                else math.nan,
                reference_min_speed_mps=float(reference.speed_mps[in_ref].min()) if in_ref.any() else math.nan,
            )
        )
    return LapAnalysis(
        name=name,
        trace=trace,
        reference=reference,
        racing_line=racing_line,
        time_delta_s=trace.time_s - reference_time_at_s(reference, trace.distance_m),
        reference_speed_mps=reference_speed_at_s(reference, trace.distance_m),
        racing_line_speed_mps=racing_speed,
        long_accel_mps2=long_a,
        lat_accel_mps2=lat_a,
        grip_limit_mps2=friction_limit_mps2(car, trace.speed_mps),
        sector_times_s=np.diff(time_at_distance_s(trace, bounds)),
        reference_sector_times_s=np.diff(reference_time_at_s(reference, bounds)),
        phases=phases,
        lap_time_s=float(lap_time_s),
    )


def markdown_report(analysis: LapAnalysis, worst: int = 5) -> str:
    """The sector table and the phases that lost the most time, as Markdown."""
    s = analysis.summary()

    def fmt(x, unit="s", missing=""):
        return missing if x is None else f"{x:.2f} {unit}".rstrip()

    lines = [
        f"### {analysis.name}",
        "",
        f"lap {fmt(s['lap_time_s'], missing='not completed')} (reference {fmt(s['reference_lap_time_s'])}"
        + ("" if s["racing_line_lap_time_s"] is None else f", racing line {fmt(s['racing_line_lap_time_s'])}")
        + ")"
        + ("" if s["lap_time_ratio"] is None else f", ratio {s['lap_time_ratio']:.3f}")
        + "; "
        f"{s['distance_m']:.0f} of {s['length_m']:.0f} m driven; mean grip used "
        f"{'' if s['mean_grip_used'] is None else format(s['mean_grip_used'], '.2f')} (the reference is a "
        "flying lap: the first phase and sector include the standing start)",
        "",
        "| sector | time | reference | loss |",
        "|---|---|---|---|",
    ]
    lines += [
        f"| {row['sector']} | {fmt(row['time_s'])} | {fmt(row['reference_s'])} | {fmt(row['loss_s'])} |"
        for row in s["sectors"]
    ]
    lines += [
        "",
        "| phase | from | to | time | reference | loss | min speed | reference min |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for p in analysis.worst_phases(worst):
        lines.append(
            f"| {p.kind}, corner at {p.corner_m:.0f} m | {p.start_m:.0f} m | {p.end_m:.0f} m | {p.time_s:.2f} s | "
            f"{p.reference_s:.2f} s | {p.loss_s:.2f} s | {p.min_speed_mps * 3.6:.0f} km/h | "
            f"{p.reference_min_speed_mps * 3.6:.0f} km/h |"
        )
    return "\n".join(lines) + "\n"


def gravity_units(accel_mps2) -> np.ndarray:
    """Accelerations in g."""
    return np.asarray(accel_mps2, np.float64) / GRAVITY_MPS2
