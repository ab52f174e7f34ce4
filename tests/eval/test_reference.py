"""Reference lap (codriver/eval/reference.py) against closed forms: the circle at the friction limit
(with and without downforce and drag), a straight's power-drag top speed, braking distances; the
minimum-curvature line stays on the track and bends less than the centre line; the real circuits."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch
from scipy.spatial import cKDTree

from codriver.envs.factory import make_env
from codriver.envs.roads import Polyline, RoadBank, polyline_geometry, resample_polyline
from codriver.envs.tracks import track_bank
from codriver.envs.vehicle import GRAVITY_MPS2, race_car, road_car
from codriver.eval.metrics import add_lap_time_ratio
from codriver.eval.reference import (
    CAR_WIDTH_M,
    bank_line_references,
    env_reference_lap_time_s,
    main,
    reference_lap,
    track_polyline,
)

SHARED_TRACKS = Path(__file__).parents[2].parent / "shared" / "tracks"
REAL_TRACKS = ("BrandsHatch", "Hockenheim", "Monza", "Silverstone", "Spa", "Spielberg", "Suzuka", "Zandvoort")
NO_RESISTANCE = {"drag_coef_kgpm": 0.0, "rolling_resistance_coef": 0.0}
G = GRAVITY_MPS2


def circle(radius_m: float, half_width_m: float = 6.0, ds_m: float = 2.0) -> Polyline:
    n = round(2 * math.pi * radius_m / ds_m)
    angle = 2 * math.pi * np.arange(n) / n
    xy = radius_m * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    return Polyline(xy, np.full(n, half_width_m), np.full(n, half_width_m), True)


def stadium(straight_m: float, radius_m: float, ds_m: float = 2.0) -> Polyline:
    """Two straights along x joined by semicircles, counter-clockwise from (0, -r)."""
    along = np.arange(0.0, straight_m, ds_m)
    n_arc = round(math.pi * radius_m / ds_m)
    arc = -math.pi / 2 + math.pi * np.arange(n_arc) / n_arc
    xy = np.concatenate(
        [
            np.stack([along, np.full_like(along, -radius_m)], 1),
            np.stack([straight_m + radius_m * np.cos(arc), radius_m * np.sin(arc)], 1),
            np.stack([straight_m - along, np.full_like(along, radius_m)], 1),
            np.stack([-radius_m * np.cos(arc), -radius_m * np.sin(arc)], 1),
        ]
    )
    return Polyline(xy, np.full(len(xy), 6.0), np.full(len(xy), 6.0), True)


@pytest.mark.parametrize("radius_m", [30.0, 120.0])
def test_a_circle_without_downforce_laps_at_sqrt_mu_g_r(radius_m):
    params = race_car(downforce_coef_kgpm=0.0, **NO_RESISTANCE)
    ref = reference_lap(circle(radius_m), params)
    v = math.sqrt(1.7 * G * radius_m)
    np.testing.assert_allclose(ref.speed_mps, v, rtol=1e-4)
    assert ref.lap_time_s == pytest.approx(2 * math.pi * radius_m / v, rel=1e-4)
    np.testing.assert_allclose(ref.sector_times_s, ref.lap_time_s / 3, rtol=1e-3)


@pytest.mark.parametrize("radius_m", [30.0, 200.0])
def test_a_circle_with_downforce_laps_at_the_closed_form(radius_m):
    """m v^2 / r = mu (m g + k v^2)  =>  v = sqrt(mu m g r / (m - mu k r))."""
    m, mu, k = 1150.0, 1.7, 1.2
    ref = reference_lap(circle(radius_m), race_car(**NO_RESISTANCE))
    v = math.sqrt(mu * m * G * radius_m / (m - mu * k * radius_m))
    assert v > math.sqrt(mu * G * radius_m) * 1.02  # the downforce matters at these radii
    np.testing.assert_allclose(ref.speed_mps, v, rtol=1e-4)
    assert ref.lap_time_s == pytest.approx(2 * math.pi * radius_m / v, rel=1e-4)


def test_a_circle_with_drag_keeps_the_friction_it_needs_to_hold_its_speed():
    """Steady state: (m u / r)^2 + (c_d u + c_r (m g + k u))^2 = (mu (m g + k u))^2, u = v^2."""
    r, m, mu, k, cd, cr = 60.0, 1150.0, 1.7, 1.2, 0.75, 0.012
    mg = m * G
    lateral = np.array([(m / r) ** 2, 0.0, 0.0])
    resistance = np.polymul([cd + cr * k, cr * mg], [cd + cr * k, cr * mg])
    grip = np.polymul([mu * k, mu * mg], [mu * k, mu * mg])
    roots = np.roots(lateral + resistance - grip)
    u = min(x.real for x in roots if abs(x.imag) < 1e-9 and x.real > 0)
    ref = reference_lap(circle(r), race_car())
    np.testing.assert_allclose(ref.speed_mps, math.sqrt(u), rtol=1e-4)
    no_drag = math.sqrt(mu * m * G * r / (m - mu * k * r))
    assert math.sqrt(u) < no_drag * 0.9995


def test_a_long_straight_reaches_the_speed_where_power_meets_drag_and_rolling():
    """P = v (c_d v^2 + c_r (m g + k v^2)) for race_car: about 84 m/s."""
    m, k, cd, cr, power = 1150.0, 1.2, 0.75, 0.012, 450e3
    roots = np.roots([cd + cr * k, 0.0, cr * m * G, -power])
    v_top = max(x.real for x in roots if abs(x.imag) < 1e-9)
    ref = reference_lap(stadium(4000.0, 40.0), race_car())
    assert 80.0 < v_top < 90.0
    assert ref.top_speed_mps <= v_top * (1 + 1e-9)
    assert ref.top_speed_mps == pytest.approx(v_top, rel=2e-3)
    half_power = reference_lap(stadium(4000.0, 40.0), race_car(max_power_w=power / 2))
    assert half_power.top_speed_mps < 0.85 * v_top  # (1/2)^(1/3) = 0.79 of it, drag dominating


@pytest.mark.parametrize(
    "resistance", [dict(downforce_coef_kgpm=0.0, **NO_RESISTANCE), {}], ids=["brake only", "with drag and rolling"]
)
def test_braking_into_a_hairpin_follows_the_closed_form_distance(resistance):
    """Brake-force limited (15 kN, below the tyres' grip on a straight): m du/ds = -2 (A + B u) with
    A = F_brake + c_r m g, B = c_d + c_r k, so s = m / (2B) ln((A + B u_a) / (A + B u_b)) from v_a to
    v_b (s = m (u_a - u_b) / (2 F_brake) without drag and rolling)."""
    params = race_car(max_brake_force_n=15e3, **resistance)
    m, k = 1150.0, float(params.downforce_coef_kgpm)
    cd, cr = float(params.drag_coef_kgpm), float(params.rolling_resistance_coef)
    line = stadium(1500.0, 25.0)
    ref = reference_lap(line, params)
    straight = np.flatnonzero(np.abs(polyline_geometry(line.xy, True)["curvature_1pm"]) < 1e-9)
    first = straight[straight < len(np.arange(0.0, 1500.0, 2.0))]  # the straight along +x
    fastest = first[np.argmax(ref.speed_mps[first])]
    a, b = fastest + 3, first[-1] - 3
    assert ref.speed_mps[a] > 2 * ref.speed_mps[b]
    u_a, u_b = ref.speed_mps[a] ** 2, ref.speed_mps[b] ** 2
    big_a, big_b = 15e3 + cr * m * G, cd + cr * k
    expected = (
        m * (u_a - u_b) / (2 * big_a)
        if big_b == 0
        else m / (2 * big_b) * math.log((big_a + big_b * u_a) / (big_a + big_b * u_b))
    )
    assert ref.s_m[b] - ref.s_m[a] == pytest.approx(expected, rel=1e-6)


def _offsets_from_centre(centre: Polyline, xy: np.ndarray):
    """Signed lateral offset (left +) of points from a densely resampled centre line, and the
    centre's widths there."""
    dense = resample_polyline(centre, 0.05)
    tangent = polyline_geometry(dense.xy, True)["tangent_rad"]
    _, i = cKDTree(dense.xy).query(xy)
    rel = xy - dense.xy[i]
    offset = np.cos(tangent[i]) * rel[:, 1] - np.sin(tangent[i]) * rel[:, 0]
    return offset, dense.width_right_m[i], dense.width_left_m[i]


def _squared_curvature(ref) -> float:
    seg = np.diff(np.append(ref.s_m, ref.length_m))
    return float((ref.curvature_1pm**2 * seg).sum())


@pytest.mark.parametrize("track", ["twisty", "grand_prix", "BrandsHatch"])
def test_the_min_curvature_line_stays_on_the_track_and_bends_less(track):
    if track == "BrandsHatch":
        if not SHARED_TRACKS.is_dir():
            pytest.skip("../shared/tracks not present")
        track = SHARED_TRACKS / "BrandsHatch.csv"
    _, centre = track_polyline(track)
    centre_ref = reference_lap(track)
    racing = reference_lap(track, line="min_curvature")
    offset, w_right, w_left = _offsets_from_centre(centre, np.stack([racing.x_m, racing.y_m], 1))
    margin = CAR_WIDTH_M / 2
    assert (offset >= -w_right + margin - 0.02).all() and (offset <= w_left - margin + 0.02).all()
    assert np.abs(offset).max() > 2.0  # it does use the width
    assert _squared_curvature(racing) < 0.8 * _squared_curvature(centre_ref)
    assert racing.lap_time_s < centre_ref.lap_time_s
    wide = reference_lap(track, line="min_curvature", margin_m=0.2)
    assert _squared_curvature(wide) < _squared_curvature(racing)


@pytest.mark.skipif(not SHARED_TRACKS.is_dir(), reason="../shared/tracks not present")
@pytest.mark.parametrize("name", REAL_TRACKS)
def test_real_circuits_have_a_feasible_limit_lap(name):
    """On every real circuit: a lap between length / top speed and length / min speed, each vertex at
    or below its cornering limit, and between vertices no more speed gained than full throttle can
    give nor more lost than full brake can take."""
    ref = reference_lap(SHARED_TRACKS / f"{name}.csv")
    assert ref.length_m / ref.top_speed_mps < ref.lap_time_s < ref.length_m / ref.min_speed_mps
    assert ref.sector_times_s.sum() == pytest.approx(ref.lap_time_s, rel=1e-9)
    m, mu, k, cd, cr = 1150.0, 1.7, 1.2, 0.75, 0.012
    u = ref.speed_mps**2
    normal = m * G + k * u
    assert (m * u * np.abs(ref.curvature_1pm) <= mu * normal * (1 + 1e-6)).all()
    seg = np.diff(np.append(ref.s_m, ref.length_m))
    du_ds = (np.roll(u, -1) - u) / seg
    resistance = cd * u + cr * normal
    assert (m * du_ds / 2 <= np.minimum(14e3, 450e3 / ref.speed_mps) - resistance + 50.0).all()
    assert (m * du_ds / 2 >= -(np.minimum(30e3, mu * normal) + resistance) - 50.0).all()


def test_a_bank_road_and_its_csv_give_the_same_lap(tmp_path):
    bank = track_bank("sprint", "club")
    by_name = reference_lap("club")
    assert reference_lap(bank[1:2]).lap_time_s == pytest.approx(by_name.lap_time_s, rel=1e-5)
    assert reference_lap(bank.polyline(1)).lap_time_s == pytest.approx(by_name.lap_time_s, rel=1e-5)
    assert reference_lap("club", road_car()).lap_time_s > 1.2 * by_name.lap_time_s


def test_bank_line_references_on_rings_drive_each_line_at_the_reduced_grip_speed():
    """Counter-clockwise rings of radius r: by symmetry the minimum-curvature offset alpha is the same
    at every vertex and within the margins, and the line (a circle of radius r - alpha: positive
    offsets point left, inward) is driven at sqrt(f mu g (r - alpha)) by the point mass with friction
    f mu (no downforce, drag or rolling); the centre line keeps offset 0 and sqrt(f mu g r)."""
    radii, half_width, margin, fraction = (50.0, 100.0), 6.0, 1.5, 0.8
    bank = RoadBank.from_polylines([circle(r, half_width) for r in radii])
    params = race_car(downforce_coef_kgpm=0.0, **NO_RESISTANCE)
    offset, speed = bank_line_references(bank, params, "min_curvature", grip_fraction=fraction, margin_m=margin)
    centre_offset, centre_speed = bank_line_references(bank, params, "centre", grip_fraction=fraction)
    for r, ring in enumerate(radii):
        n = int(bank.n_points[r])
        alpha = offset[r, :n]
        np.testing.assert_allclose(alpha, alpha[0], atol=1e-4)
        assert abs(alpha[0]) <= half_width - margin + 1e-6
        np.testing.assert_allclose(speed[r, :n], np.sqrt(fraction * 1.7 * G * (ring - alpha)), rtol=2e-3)
        assert (speed[r, n:] == speed[r, n - 1]).all() and (offset[r, n:] == offset[r, n - 1]).all()
        assert (centre_offset[r] == 0).all()
        np.testing.assert_allclose(centre_speed[r, :n], math.sqrt(fraction * 1.7 * G * ring), rtol=2e-3)


def test_bank_line_references_lap_as_the_reference_lap_of_the_same_line():
    """The limit speeds on the bank's own vertices give the lap time ``reference_lap`` gives on the
    splined, resampled line (within the resampling's difference)."""
    bank = track_bank("grand_prix")
    offset, speed = bank_line_references(bank, race_car(), "min_curvature")
    n = int(bank.n_points[0])
    xy = np.asarray(bank.polyline(0).xy)
    tangent = polyline_geometry(xy, True)["tangent_rad"]
    line = xy + offset[0, :n, None] * np.stack([-np.sin(tangent), np.cos(tangent)], 1)
    seg = np.linalg.norm(np.roll(line, -1, 0) - line, axis=1)
    lap_s = float((2 * seg / (speed[0, :n] + np.roll(speed[0, :n], -1))).sum())
    assert lap_s == pytest.approx(reference_lap("grand_prix", line="min_curvature").lap_time_s, rel=0.01)
    assert lap_s < 0.97 * reference_lap("grand_prix").lap_time_s


def test_bank_line_references_reject_open_roads_and_bad_fractions():
    ring = RoadBank.from_polylines([circle(50.0)])
    with pytest.raises(ValueError, match="grip_fraction must be in"):
        bank_line_references(ring, race_car(), grip_fraction=1.5)
    with pytest.raises(ValueError, match="line='fast'"):
        bank_line_references(ring, race_car(), "fast")
    xy = np.stack([np.arange(50) * 2.0, np.zeros(50)], 1)
    straight = RoadBank.from_polylines([(xy, np.full(50, 4.0), np.full(50, 4.0), False)])
    with pytest.raises(ValueError, match="needs closed roads"):
        bank_line_references(straight, race_car())


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="line='fast'"):
        reference_lap("sprint", line="fast")
    with pytest.raises(ValueError, match="neither a built-in track"):
        reference_lap("no_such_track")
    with pytest.raises(ValueError, match="one road"):
        reference_lap(track_bank("sprint", "club"))
    with pytest.raises(ValueError, match="narrower than the margin"):
        reference_lap(circle(50.0, half_width_m=0.5), line="min_curvature")
    with pytest.raises(ValueError, match="mass_kg differs"):
        reference_lap("sprint", race_car(mass_kg=torch.tensor([1000.0, 1200.0])))
    open_road = circle(50.0)._replace(closed=False)
    with pytest.raises(ValueError, match="closed circuit"):
        reference_lap(open_road)


def test_cli_prints_lap_sectors_and_speeds(capsys):
    assert main(["track=sprint", "line=min_curvature", "vehicle=road_car", "mass_kg=1600"]) == 0
    out = capsys.readouterr().out
    expected = reference_lap("sprint", road_car(mass_kg=1600.0), "min_curvature")
    assert f"{expected.lap_time_s:.3f} s" in out and "sector 3" in out and "top speed" in out
    with pytest.raises(SystemExit, match="unknown option 'speed'"):
        main(["track=sprint", "speed=3"])


def test_lap_time_ratio_of_an_env_on_a_fixed_track():
    env = make_env("race", batch_size=2, track="sprint")
    reference_s = env_reference_lap_time_s(env)
    assert reference_s == pytest.approx(reference_lap("sprint").lap_time_s)
    metrics = {"lap_time_s": torch.tensor([2 * reference_s, math.nan])}
    ratio = add_lap_time_ratio(metrics, reference_s)["lap_time_ratio"]
    assert ratio[0] == pytest.approx(2.0) and math.isnan(ratio[1])
    assert env_reference_lap_time_s(make_env("race", batch_size=1, track=None)) is None
    assert env_reference_lap_time_s(make_env("tor", batch_size=1)) is None


def test_every_episode_of_a_circuit_bank_gets_its_roads_reference_and_ratio():
    from codriver.eval.metrics import evaluate, race_metrics

    env = make_env("race", batch_size=3, track=None, road_bank_size=2, seed=5)

    def coast(td):
        return td.set("action", torch.zeros(3, 2))

    rollout, poses = evaluate(coast, env, max_steps=5)
    metrics = race_metrics(env, rollout, poses["road_idx"])
    bank = env.scenario.bank
    expected = [reference_lap(bank[r : r + 1]).lap_time_s for r in poses["road_idx"].tolist()]
    np.testing.assert_allclose(metrics["reference_lap_time_s"].numpy(), expected, rtol=1e-6)
    assert torch.isnan(metrics["lap_time_ratio"]).all()  # no lap in 5 steps
    ratio = add_lap_time_ratio({"lap_time_s": 1.5 * metrics["reference_lap_time_s"]}, metrics["reference_lap_time_s"])
    np.testing.assert_allclose(ratio["lap_time_ratio"].numpy(), 1.5, rtol=1e-6)
