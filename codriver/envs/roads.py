"""Roads: procedural Bezier roads and circuits, arc-length resampling, and the road bank.

A road is a centre-line polyline evenly resampled along its arc length (spacing close to ``ds_m``)
with per-vertex distances to the right and left edge. Generation follows the thesis' spline road
generator (seed 002, sections 3.3.2 and 4.3): a Bezier path stitched from cubic Bezier curves whose
control points are in "Aligned" mode (each anchor's incoming and outgoing control points lie on one
straight line through the anchor, with independent lengths), so consecutive curves share the
tangent direction at the joint; the path is then turned into an evenly spaced vertex path.

Generation runs once, in NumPy (float64), from a ``numpy.random.Generator``; road ``k`` of
``make_road_bank(kind, n, seed)`` is drawn from ``numpy.random.default_rng([seed, k])``, so a road
does not depend on how many others are drawn. Everything per step (see ``frenet.py``) works on the
``RoadBank`` tensors.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import torch
from scipy.interpolate import CubicSpline
from scipy.spatial import cKDTree
from tensordict import tensorclass

DEFAULT_DS_M = 2.0
"""Default vertex spacing of a resampled road, metres."""
HELDOUT_SEED_OFFSET = 1_000_003
"""``train_and_heldout_banks`` draws held-out roads from seed ``seed + HELDOUT_SEED_OFFSET``."""
_DENSE_PER_DS = 16
"""Dense samples per ``ds_m`` before arc-length resampling."""


class Polyline(NamedTuple):
    """A road centre line with edge distances (NumPy, float64)."""

    xy: np.ndarray  # [N, 2] m, centre-line vertices
    width_right_m: np.ndarray  # [N] m, centre line to the right edge (seen in driving direction)
    width_left_m: np.ndarray  # [N] m, centre line to the left edge
    closed: bool  # True: vertex N-1 joins vertex 0 (a circuit; the first vertex is not repeated)


def wrap_angle(angle_rad):
    """Wrap angles to [-pi, pi) (NumPy arrays or torch tensors)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


# --------------------------------------------------------------------------------------------
# Bezier path (thesis 4.3.1, Aligned control mode)


def cubic_bezier(p0, c0, c1, p1, t):
    """Points of cubic Bezier curves B(t) = u^3 p0 + 3 u^2 t c0 + 3 u t^2 c1 + t^3 p1, u = 1 - t.

    p0, c0, c1, p1: [K, 2] anchors and control points of K curves; t: [T]. Returns [K, T, 2].
    """
    t = np.asarray(t, dtype=np.float64)[None, :, None]
    u = 1.0 - t
    return (u**3 * p0[:, None] + 3.0 * u**2 * t * c0[:, None] + 3.0 * u * t**2 * c1[:, None]
            + t**3 * p1[:, None])


def aligned_control_points(anchors, tangent_rad, handle_in_m, handle_out_m, closed):
    """Control points of the curves between consecutive anchors, in the thesis' Aligned mode.

    Curve k runs from anchor k to anchor k+1 (and the last back to anchor 0 when closed); its
    control points are ``anchor_k + handle_out_k * u_k`` and ``anchor_{k+1} - handle_in_{k+1} *
    u_{k+1}`` with ``u = (cos, sin)(tangent)``, so both control points next to an anchor lie on the
    anchor's tangent line and the path's tangent direction is continuous at every anchor.
    Returns (p0, c0, c1, p1), each [K, 2] (K - 1 curves for an open path).
    """
    unit = np.stack([np.cos(tangent_rad), np.sin(tangent_rad)], axis=-1)
    nxt = np.roll(np.arange(len(anchors)), -1) if closed else np.arange(1, len(anchors))
    cur = np.arange(len(anchors)) if closed else np.arange(len(anchors) - 1)
    p0, p1 = anchors[cur], anchors[nxt]
    c0 = p0 + handle_out_m[cur, None] * unit[cur]
    c1 = p1 - handle_in_m[nxt, None] * unit[nxt]
    return p0, c0, c1, p1


def sample_bezier_path(p0, c0, c1, p1, closed, spacing_m):
    """Sample a chain of cubic Bezier curves at about ``spacing_m`` (in t, not arc length).

    Returns [N, 2]: every curve's samples without its end point, plus the final end point for an
    open path (a closed path ends where it starts).
    """
    polygon_m = (np.linalg.norm(c0 - p0, axis=1) + np.linalg.norm(c1 - c0, axis=1)
                 + np.linalg.norm(p1 - c1, axis=1))
    n_t = max(8, int(math.ceil(polygon_m.max() / spacing_m)))
    pts = cubic_bezier(p0, c0, c1, p1, np.arange(n_t) / n_t).reshape(-1, 2)
    return pts if closed else np.concatenate([pts, p1[-1:]], axis=0)


# --------------------------------------------------------------------------------------------
# Arc-length resampling (the thesis' vertex path, 4.3.2, with even spacing)


def _cumulative_length(xy, closed):
    seg = np.linalg.norm(np.diff(np.concatenate([xy, xy[:1]]) if closed else xy, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


def resample_polyline(line: Polyline, ds_m: float = DEFAULT_DS_M) -> Polyline:
    """Resample a (densely sampled) polyline evenly along its arc length by linear interpolation.

    An open line of length L gets ``round(L / ds_m) + 1`` vertices from its start to its end; a
    closed one gets ``round(L / ds_m)`` vertices, the spacing ``L / round(L / ds_m)`` running on
    across the seam. Widths are interpolated the same way.
    """
    if ds_m <= 0:
        raise ValueError(f"ds_m must be positive, got {ds_m}")
    xy, closed = np.asarray(line.xy, dtype=np.float64), bool(line.closed)
    widths = np.stack([line.width_right_m, line.width_left_m], axis=1).astype(np.float64)
    if closed:
        xy, widths = np.concatenate([xy, xy[:1]]), np.concatenate([widths, widths[:1]])
    s = _cumulative_length(xy, closed=False)
    n_seg = max(int(round(s[-1] / ds_m)), 3 if closed else 1)
    stations = np.arange(n_seg + (0 if closed else 1)) * (s[-1] / n_seg)
    out = [np.interp(stations, s, col) for col in (xy[:, 0], xy[:, 1], widths[:, 0], widths[:, 1])]
    return Polyline(np.stack(out[:2], axis=1), out[2], out[3], closed)


def spline_resample(line: Polyline, ds_m: float = DEFAULT_DS_M) -> Polyline:
    """Fit a cubic spline through sparse vertices (periodic when closed), then resample evenly.

    Used for track files (points about 5 m apart): a piecewise-linear resampling would keep their
    corners; the spline (chord-length parameterised, scipy ``CubicSpline``) gives a smooth
    curvature. Widths are splined linearly.
    """
    xy, closed = np.asarray(line.xy, dtype=np.float64), bool(line.closed)
    widths = np.stack([line.width_right_m, line.width_left_m], axis=1).astype(np.float64)
    if closed:
        xy, widths = np.concatenate([xy, xy[:1]]), np.concatenate([widths, widths[:1]])
    u = _cumulative_length(xy, closed=False)
    spline = CubicSpline(u, xy, bc_type="periodic" if closed else "not-a-knot")
    n_dense = int(math.ceil(u[-1] / ds_m * _DENSE_PER_DS)) + 1
    u_dense = np.linspace(0.0, u[-1], n_dense)
    dense_w = np.stack([np.interp(u_dense, u, widths[:, k]) for k in range(2)], axis=1)
    dense = Polyline(spline(u_dense), dense_w[:, 0], dense_w[:, 1], False)
    out = resample_polyline(dense, ds_m)
    if closed:
        out = Polyline(out.xy[:-1], out.width_right_m[:-1], out.width_left_m[:-1], True)
    return out


# --------------------------------------------------------------------------------------------
# Geometry of a resampled polyline


def polyline_geometry(xy: np.ndarray, closed: bool) -> dict[str, np.ndarray]:
    """Per-vertex geometry of a polyline [N, 2] (float64).

    - ``heading_rad``: direction of segment i -> i+1 (the closing segment N-1 -> 0 when closed; the
      last segment's direction at the last vertex of an open line),
    - ``tangent_rad``: vertex tangent, the bisector of the headings of the segments before and after
      (the segment heading at the ends of an open line),
    - ``curvature_1pm``: signed curvature (positive turning left), the turning angle at the vertex
      divided by the mean length of its two segments (the neighbour's value at open ends),
    - ``s_m``: arc length (sum of segment lengths) at each vertex, and ``length_m`` the total
      (including the closing segment when closed).
    """
    n = len(xy)
    nxt = np.concatenate([xy[1:], xy[:1]]) if closed else np.concatenate([xy[1:], xy[-1:]])
    d = nxt - xy
    if not closed:
        d[-1] = d[-2]
    seg_m = np.linalg.norm(d, axis=1)
    heading = np.arctan2(d[:, 1], d[:, 0])
    prev_heading = np.roll(heading, 1)
    prev_seg = np.roll(seg_m, 1)
    turn = wrap_angle(heading - prev_heading)
    tangent = wrap_angle(prev_heading + 0.5 * turn)
    curvature = turn / (0.5 * (seg_m + prev_seg))
    if not closed:
        tangent[0], tangent[-1] = heading[0], heading[-1]
        curvature[0] = curvature[1] if n > 2 else 0.0
        curvature[-1] = curvature[-2] if n > 2 else 0.0
    s_all = np.concatenate([[0.0], np.cumsum(seg_m)])
    length = s_all[n] if closed else s_all[n - 1]
    return {"heading_rad": heading, "tangent_rad": tangent, "curvature_1pm": curvature,
            "s_m": s_all[:n], "length_m": np.float64(length)}


def _clearance_violated(xy: np.ndarray, closed: bool, clearance_m: float, min_radius_m: float,
                        ds_m: float) -> bool:
    """True if two non-adjacent parts of the centre line come closer than ``clearance_m``.

    "Non-adjacent" means further apart along the line than ``gap``: on a line whose curvature radius
    is at least ``min_radius_m``, a chord of arc length s is at least 2 R sin(s / 2R) for s <= pi R
    (Schur's comparison theorem), so points closer along the line than the arc whose chord equals
    the clearance are near each other by geometry, not because the road folds back onto itself.
    """
    ratio = clearance_m / (2.0 * min_radius_m)
    gap_m = 2.0 * min_radius_m * math.asin(ratio) if ratio < 1.0 else math.pi * min_radius_m
    gap_m = 1.1 * gap_m + 2.0 * ds_m
    s = _cumulative_length(xy, closed)
    length = s[-1]
    s = s[: len(xy)]
    pairs = cKDTree(xy).query_pairs(r=clearance_m, output_type="ndarray")
    if len(pairs) == 0:
        return False
    along = np.abs(s[pairs[:, 0]] - s[pairs[:, 1]])
    if closed:
        along = np.minimum(along, length - along)
    return bool((along > gap_m).any())


def check_road(line: Polyline, min_radius_m: float, margin_m: float, ds_m: float) -> str | None:
    """Why a resampled road is invalid (None if valid): too tight a curve, or edges of
    non-adjacent parts closer than ``margin_m`` (centre lines closer than the sum of both widths
    plus the margin)."""
    geo = polyline_geometry(line.xy, line.closed)
    max_curv = float(np.abs(geo["curvature_1pm"]).max())
    if max_curv > 1.0 / min_radius_m:
        return f"curve radius {1.0 / max_curv:.1f} m below min_radius_m={min_radius_m}"
    clearance = float(line.width_left_m.max() + line.width_right_m.max()) + margin_m
    if _clearance_violated(line.xy, line.closed, clearance, min_radius_m, ds_m):
        return f"non-adjacent parts closer than {clearance:.1f} m (self-intersection)"
    return None


# --------------------------------------------------------------------------------------------
# Generators


def _uniform(rng: np.random.Generator, bounds, name: str) -> float:
    lo, hi = (bounds, bounds) if np.isscalar(bounds) else bounds
    if not 0 < lo <= hi:
        raise ValueError(f"{name} must be a positive number or a (low, high) range, got {bounds}")
    return float(rng.uniform(lo, hi))


def add_hairpins(rng: np.random.Generator, anchors: np.ndarray, probability: float, depth,
                 gap) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Replace each anchor of a loop, with ``probability``, by a finger: the track turns off along
    the loop's normal (outward or inward at random), runs ``depth`` out, turns 180 degrees in a half
    circle of diameter ``gap`` and comes back parallel. ``depth`` and ``gap`` are (min, max) in the
    loop's units (anchor radii are at most 1). A star-shaped loop alone has almost no corner over
    120 degrees, where real circuits have one in two (``RaceConfig.circuit_hairpin_probability``).

    A finger is four anchors: the two leg bases and the two ends of the half circle, whose one
    cubic has handles 4/3 of its radius. Returns the anchors [K', 2], each anchor's tangent, rad,
    and handle length (both sides), NaN where ``bezier_circuit`` draws them.
    """
    out, tangent, handle = [], [], []
    for i, anchor in enumerate(anchors):
        if rng.random() >= probability:
            out.append(anchor)
            tangent.append(np.nan)
            handle.append(np.nan)
            continue
        travel = anchors[(i + 1) % len(anchors)] - anchors[i - 1]
        travel = travel / np.linalg.norm(travel)
        leg = np.array([travel[1], -travel[0]]) * (1.0 if rng.random() < 0.5 else -1.0)
        radius, length = 0.5 * rng.uniform(*gap), rng.uniform(*depth)
        base_in, base_out = anchor - radius * travel, anchor + radius * travel
        tip = (length - radius) * leg
        out += [base_in, base_in + tip, base_out + tip, base_out]
        leg_rad = math.atan2(leg[1], leg[0])
        tangent += [leg_rad, leg_rad, leg_rad + math.pi, leg_rad + math.pi]
        handle += [np.nan, 4.0 / 3.0 * radius, 4.0 / 3.0 * radius, np.nan]
    return np.stack(out), np.array(tangent), np.array(handle)


def bezier_circuit(rng: np.random.Generator, *, length_m=(1500.0, 4000.0), width_m=(10.0, 15.0),
                   min_radius_m: float = 15.0, n_anchors=(8, 14), handle_fraction=(0.15, 0.45),
                   hairpin_probability: float = 0.0, hairpin_depth=(0.05, 0.2), hairpin_gap=(0.03, 0.08),
                   margin_m: float = 3.0, ds_m: float = DEFAULT_DS_M, max_tries: int = 100) -> Polyline:
    """A closed circuit: a loop of cubic Bezier curves with aligned control points (thesis 3.3.2).

    Anchors are placed at jittered angles around a centre with random radii (a star-shaped loop of
    ``n_anchors`` corners), each anchor's tangent follows its neighbours' chord with a random twist,
    and each handle is a random fraction (drawn from ``handle_fraction``) of the adjacent chord:
    short handles make sharp corners joined by long straights. The loop is scaled to a length drawn
    from ``length_m`` and resampled every ``ds_m``. A draw is rejected if a curve is tighter than
    ``min_radius_m`` or non-adjacent parts of the track come closer than its width plus
    ``margin_m``; after ``max_tries`` rejections a RuntimeError is raised. The total track width is
    drawn from ``width_m`` (split equally left and right); the direction (clockwise or not) is
    random. The circuit is centred on its vertex mean. With ``hairpin_probability`` > 0 anchors
    become hairpin fingers (``add_hairpins``, ``hairpin_depth`` and ``hairpin_gap`` in loop units).
    """
    target_m = _uniform(rng, length_m, "length_m")
    half_w = 0.5 * _uniform(rng, width_m, "width_m")
    lo_k, hi_k = (n_anchors, n_anchors) if np.isscalar(n_anchors) else n_anchors
    if lo_k < 3 or hi_k < lo_k:
        raise ValueError(f"n_anchors must be >= 3 (or a range of such), got {n_anchors}")
    lo_h, hi_h = handle_fraction
    if not 0.0 < lo_h <= hi_h < 1.0:
        raise ValueError(f"handle_fraction must be (min, max) with 0 < min <= max < 1, got {handle_fraction}")
    reason = "no try"
    for _ in range(max_tries):
        k = int(rng.integers(lo_k, hi_k + 1))
        angle = (np.arange(k) + rng.uniform(-0.35, 0.35, k)) * (2.0 * math.pi / k)
        radius = rng.uniform(0.45, 1.0, k)
        anchors = radius[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
        fixed_tangent = fixed_handle = np.full(k, np.nan)
        if hairpin_probability > 0.0:
            anchors, fixed_tangent, fixed_handle = add_hairpins(rng, anchors, hairpin_probability,
                                                                hairpin_depth, hairpin_gap)
            k = len(anchors)
        if rng.random() < 0.5:
            anchors = anchors[::-1].copy()
            fixed_tangent, fixed_handle = fixed_tangent[::-1] + math.pi, fixed_handle[::-1]
        chord = np.roll(anchors, -1, axis=0) - np.roll(anchors, 1, axis=0)
        tangent = np.arctan2(chord[:, 1], chord[:, 0]) + rng.normal(0.0, 0.3, k)
        tangent = np.where(np.isnan(fixed_tangent), tangent, fixed_tangent)
        seg = np.linalg.norm(np.roll(anchors, -1, axis=0) - anchors, axis=1)
        handle_out = rng.uniform(lo_h, hi_h, k) * seg
        handle_in = rng.uniform(lo_h, hi_h, k) * np.roll(seg, 1)
        handle_out = np.where(np.isnan(fixed_handle), handle_out, fixed_handle)
        handle_in = np.where(np.isnan(fixed_handle), handle_in, fixed_handle)
        curves = aligned_control_points(anchors, tangent, handle_in, handle_out, closed=True)
        coarse = sample_bezier_path(*curves, closed=True, spacing_m=1e-2)
        scale = target_m / _cumulative_length(coarse, closed=True)[-1]
        dense = sample_bezier_path(*(c * scale for c in curves), closed=True,
                                   spacing_m=ds_m / _DENSE_PER_DS)
        dense = dense - dense.mean(axis=0)
        widths = np.full(len(dense), half_w)
        line = resample_polyline(Polyline(dense, widths, widths, True), ds_m)
        line = Polyline(line.xy - line.xy.mean(axis=0), *line[1:])
        reason = check_road(line, min_radius_m, margin_m, ds_m)
        if reason is None:
            return line
    raise RuntimeError(f"bezier_circuit: no valid circuit in max_tries={max_tries} draws "
                       f"(last: {reason}); relax min_radius_m or width_m")


def bezier_open_road(rng: np.random.Generator, *, length_m=(300.0, 1000.0), width_m=(7.0, 8.0),
                     min_radius_m: float = 60.0, anchor_spacing_m=(60.0, 160.0),
                     max_turn_rad: float = 0.9, margin_m: float = 3.0,
                     ds_m: float = DEFAULT_DS_M, max_tries: int = 100) -> Polyline:
    """An open road segment (for take-over episodes): a chain of aligned cubic Bezier curves.

    Starts at the origin heading along +x; each next anchor lies ``anchor_spacing_m`` further on,
    its tangent turned by up to ``max_turn_rad`` from the previous one; handles are random fractions
    of the chord. The path is cut at a length drawn from ``length_m`` and resampled every ``ds_m``;
    draws with curves tighter than ``min_radius_m`` or parts that come back closer than the road
    width plus ``margin_m`` are rejected (RuntimeError after ``max_tries``). The total width is
    drawn from ``width_m`` (two lanes, split equally left and right of the centre line).
    """
    target_m = _uniform(rng, length_m, "length_m")
    half_w = 0.5 * _uniform(rng, width_m, "width_m")
    lo_a, hi_a = anchor_spacing_m
    if not 0 < lo_a <= hi_a:
        raise ValueError(f"anchor_spacing_m must be a (low, high) range of positive lengths, "
                         f"got {anchor_spacing_m}")
    reason = "no try"
    for _ in range(max_tries):
        anchors, tangent, total = [np.zeros(2)], [0.0], 0.0
        while total < target_m + hi_a:
            step = rng.uniform(lo_a, hi_a)
            new_t = tangent[-1] + rng.uniform(-max_turn_rad, max_turn_rad)
            mid = 0.5 * (tangent[-1] + new_t)
            anchors.append(anchors[-1] + step * np.array([math.cos(mid), math.sin(mid)]))
            tangent.append(new_t)
            total += step
        anchors, tangent = np.array(anchors), np.array(tangent)
        seg = np.linalg.norm(np.diff(anchors, axis=0), axis=1)
        n = len(anchors)
        handle_out = np.append(rng.uniform(0.2, 0.45, n - 1) * seg, 0.0)
        handle_in = np.insert(rng.uniform(0.2, 0.45, n - 1) * seg, 0, 0.0)
        curves = aligned_control_points(anchors, tangent, handle_in, handle_out, closed=False)
        dense = sample_bezier_path(*curves, closed=False, spacing_m=ds_m / _DENSE_PER_DS)
        s = _cumulative_length(dense, closed=False)
        if s[-1] < target_m:
            reason = "path shorter than the target length"
            continue
        cut = int(np.searchsorted(s, target_m))
        frac = (target_m - s[cut - 1]) / (s[cut] - s[cut - 1])
        end = dense[cut - 1] + frac * (dense[cut] - dense[cut - 1])
        dense = np.concatenate([dense[:cut], end[None]])
        widths = np.full(len(dense), half_w)
        line = resample_polyline(Polyline(dense, widths, widths, False), ds_m)
        reason = check_road(line, min_radius_m, margin_m, ds_m)
        if reason is None:
            return line
    raise RuntimeError(f"bezier_open_road: no valid road in max_tries={max_tries} draws "
                       f"(last: {reason}); relax min_radius_m or max_turn_rad")


# --------------------------------------------------------------------------------------------
# The road bank


@tensorclass
class RoadBank:
    """R roads as padded tensors [R, P] (P = the most vertices of any road; each row is padded by
    repeating its last valid vertex; ``n_points`` says how many are valid). Each env slot indexes
    one road by its row. Build with ``from_polylines`` or ``make_road_bank``; ``.to(device)``."""

    x_m: torch.Tensor  # [R, P] m, centre-line vertices
    y_m: torch.Tensor  # [R, P] m
    heading_rad: torch.Tensor  # [R, P] direction of segment i -> i+1 (closing segment wraps)
    tangent_rad: torch.Tensor  # [R, P] vertex tangent (bisector of the adjacent segment headings)
    curvature_1pm: torch.Tensor  # [R, P] 1/m, signed, positive turning left
    width_left_m: torch.Tensor  # [R, P] m, centre line to the left edge
    width_right_m: torch.Tensor  # [R, P] m, centre line to the right edge
    s_m: torch.Tensor  # [R, P] m, arc length at each vertex (0 at vertex 0)
    left_x_m: torch.Tensor  # [R, P] m, left edge polyline (centre + width_left * left normal)
    left_y_m: torch.Tensor  # [R, P] m
    right_x_m: torch.Tensor  # [R, P] m, right edge polyline
    right_y_m: torch.Tensor  # [R, P] m
    n_points: torch.Tensor  # [R] int64, valid vertices
    length_m: torch.Tensor  # [R] m, total length (with the closing segment for circuits)
    ds_m: torch.Tensor  # [R] m, mean vertex spacing length_m / number of segments
    closed: torch.Tensor  # [R] bool, circuit
    road_id: torch.Tensor  # [R] int64, design id (the TOR record's road design id)

    @classmethod
    def from_polylines(cls, lines, road_ids=None, dtype: torch.dtype = torch.float32,
                       device="cpu") -> RoadBank:
        """A bank from evenly resampled polylines: ``Polyline`` or ``(xy [N, 2], width_right [N],
        width_left [N], closed)`` tuples. ``road_ids`` default to 0..R-1."""
        lines = [Polyline(*line) for line in lines]
        if not lines:
            raise ValueError("from_polylines needs at least one polyline")
        for k, line in enumerate(lines):
            xy = np.asarray(line.xy)
            if xy.ndim != 2 or xy.shape[1] != 2 or len(xy) < (3 if line.closed else 2):
                raise ValueError(f"polyline {k}: xy must be [N, 2] with N >= 3 (closed) or 2 "
                                 f"(open), got shape {xy.shape}")
            for name in ("width_right_m", "width_left_m"):
                w = np.asarray(getattr(line, name))
                if w.shape != (len(xy),) or not (w > 0).all():
                    raise ValueError(f"polyline {k}: {name} must be [N] = [{len(xy)}] and "
                                     f"positive, got shape {w.shape}")
        n_max = max(len(line.xy) for line in lines)
        fields = {name: np.zeros((len(lines), n_max)) for name in (
            "x_m", "y_m", "heading_rad", "tangent_rad", "curvature_1pm", "width_left_m",
            "width_right_m", "s_m", "left_x_m", "left_y_m", "right_x_m", "right_y_m")}
        length, ds = np.zeros(len(lines)), np.zeros(len(lines))
        for k, line in enumerate(lines):
            xy = np.asarray(line.xy, dtype=np.float64)
            n = len(xy)
            geo = polyline_geometry(xy, bool(line.closed))
            left_nx, left_ny = -np.sin(geo["tangent_rad"]), np.cos(geo["tangent_rad"])
            w_l = np.asarray(line.width_left_m, dtype=np.float64)
            w_r = np.asarray(line.width_right_m, dtype=np.float64)
            row = {"x_m": xy[:, 0], "y_m": xy[:, 1], "heading_rad": geo["heading_rad"],
                   "tangent_rad": geo["tangent_rad"], "curvature_1pm": geo["curvature_1pm"],
                   "width_left_m": w_l, "width_right_m": w_r, "s_m": geo["s_m"],
                   "left_x_m": xy[:, 0] + w_l * left_nx, "left_y_m": xy[:, 1] + w_l * left_ny,
                   "right_x_m": xy[:, 0] - w_r * left_nx, "right_y_m": xy[:, 1] - w_r * left_ny}
            for name, values in row.items():
                fields[name][k, :n] = values
                fields[name][k, n:] = values[-1]
            length[k] = geo["length_m"]
            ds[k] = geo["length_m"] / (n if line.closed else n - 1)
        ids = np.arange(len(lines)) if road_ids is None else np.asarray(road_ids)
        if ids.shape != (len(lines),):
            raise ValueError(f"road_ids must have one id per polyline ({len(lines)}), "
                             f"got shape {ids.shape}")

        def tensor(a, dt=dtype):
            return torch.as_tensor(np.asarray(a), dtype=dt, device=device)

        return cls(**{name: tensor(a) for name, a in fields.items()},
                   n_points=tensor([len(line.xy) for line in lines], torch.int64),
                   length_m=tensor(length), ds_m=tensor(ds),
                   closed=tensor([bool(line.closed) for line in lines], torch.bool),
                   road_id=tensor(ids, torch.int64), batch_size=[len(lines)], device=device)

    def polyline(self, r: int) -> Polyline:
        """Road ``r`` back as a NumPy ``Polyline`` (its valid vertices only)."""
        n = int(self.n_points[r])
        return Polyline(
            np.stack([self.x_m[r, :n].cpu().double().numpy(),
                      self.y_m[r, :n].cpu().double().numpy()], axis=1),
            self.width_right_m[r, :n].cpu().double().numpy(),
            self.width_left_m[r, :n].cpu().double().numpy(), bool(self.closed[r]))


ROAD_KINDS = {"circuit": bezier_circuit, "open": bezier_open_road}


def make_road_bank(kind: str, n_roads: int, seed: int, *, first_id: int = 0,
                   ds_m: float = DEFAULT_DS_M, dtype: torch.dtype = torch.float32, device="cpu",
                   **generator_kwargs) -> RoadBank:
    """A bank of ``n_roads`` procedural roads of ``kind`` "circuit" (``bezier_circuit``) or "open"
    (``bezier_open_road``); ``generator_kwargs`` go to the generator. Road k is drawn from
    ``numpy.random.default_rng([seed, first_id + k])`` and gets ``road_id = first_id + k``."""
    if kind not in ROAD_KINDS:
        raise ValueError(f"kind must be one of {sorted(ROAD_KINDS)}, got {kind!r}")
    if n_roads < 1:
        raise ValueError(f"n_roads must be >= 1, got {n_roads}")
    if seed < 0:
        raise ValueError(f"seed must be non-negative, got {seed}")
    ids = range(first_id, first_id + n_roads)
    lines = [ROAD_KINDS[kind](np.random.default_rng([seed, i]), ds_m=ds_m, **generator_kwargs)
             for i in ids]
    return RoadBank.from_polylines(lines, road_ids=list(ids), dtype=dtype, device=device)


def train_and_heldout_banks(kind: str, n_train: int, n_heldout: int, seed: int,
                            **kwargs) -> tuple[RoadBank, RoadBank]:
    """Training and held-out banks from separate seeds: ``seed`` and ``seed +
    HELDOUT_SEED_OFFSET``. Held-out road ids continue after the training ids (n_train, ...), so a
    road design id names one road across both."""
    train = make_road_bank(kind, n_train, seed, **kwargs)
    heldout = make_road_bank(kind, n_heldout, seed + HELDOUT_SEED_OFFSET, first_id=n_train,
                             **kwargs)
    return train, heldout
