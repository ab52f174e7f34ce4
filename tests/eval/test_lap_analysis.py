"""Lap analysis (codriver/eval/lap_analysis.py) against hand-computed laps: a lap uniformly k %
slower than the reference has a time delta k t_ref(s) (linear in s on a circle), the g-g points of
a constant-speed circle lie at v^2 / r, the first-crossing time of a car that backs up, and the
phases of a stadium split the lap without gap."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_reference import NO_RESISTANCE, circle, stadium

from codriver.envs.vehicle import GRAVITY_MPS2, race_car
from codriver.eval.lap_analysis import (
    LapTrace,
    analyse_lap,
    friction_limit_mps2,
    lap_phases,
    markdown_report,
    path_accelerations_mps2,
    reference_time_at_s,
    time_at_distance_s,
)
from codriver.eval.reference import PointMass, reference_lap

DT_S = 0.05
FLAT_CAR = PointMass.of(race_car(downforce_coef_kgpm=0.0, **NO_RESISTANCE))


def trace_of(distance_m: np.ndarray, time_s: np.ndarray, x_m=None, y_m=None, speed_mps=None) -> LapTrace:
    n = len(distance_m)
    zeros = np.zeros(n)
    return LapTrace(
        distance_m=distance_m,
        time_s=time_s,
        x_m=zeros if x_m is None else x_m,
        y_m=zeros if y_m is None else y_m,
        speed_mps=np.ones(n) if speed_mps is None else speed_mps,
        steer=zeros,
        throttle=zeros,
        brake=zeros,
        dt_s=DT_S,
    )


def slower_lap(ref, k: float) -> LapTrace:
    """The reference lap driven k times slower everywhere, t(s) = (1 + k) t_ref(s), sampled every DT_S
    until the first step past the line (as an env episode ends)."""
    s = np.concatenate([ref.s_m, ref.s_m + ref.length_m])
    t = (1.0 + k) * np.concatenate([ref.time_s, ref.time_s + ref.lap_time_s])
    time_s = np.arange(1, math.ceil((1.0 + k) * ref.lap_time_s / DT_S) + 1) * DT_S
    return trace_of(np.interp(time_s, t, s), time_s)


@pytest.mark.parametrize("k", [0.05, 0.25])
def test_a_lap_uniformly_k_slower_on_a_circle_loses_time_linearly_in_distance(k):
    ref = reference_lap(circle(80.0), FLAT_CAR)
    v_ref = math.sqrt(FLAT_CAR.friction_mu * GRAVITY_MPS2 * 80.0)
    trace = slower_lap(ref, k)
    analysis = analyse_lap("circle", trace, ref, FLAT_CAR, lap_time_s=(1 + k) * ref.lap_time_s)
    np.testing.assert_allclose(analysis.time_delta_s, k * trace.distance_m / v_ref, rtol=2e-3, atol=1e-6)
    np.testing.assert_allclose(analysis.sector_times_s, (1 + k) * analysis.reference_sector_times_s, rtol=1e-6)
    assert analysis.summary()["lap_time_ratio"] == pytest.approx(1 + k)


def test_a_lap_uniformly_k_slower_on_a_stadium_loses_k_times_the_reference_time():
    ref = reference_lap(stadium(400.0, 40.0), race_car())
    k = 0.1
    trace = slower_lap(ref, k)
    analysis = analyse_lap("stadium", trace, ref, PointMass.of(race_car()))
    np.testing.assert_allclose(analysis.time_delta_s, k * reference_time_at_s(ref, trace.distance_m), atol=1e-6)
    phases = analysis.phases
    assert {p.kind for p in phases} == {"braking", "exit"}
    assert sum(p.end_m - p.start_m for p in phases) == pytest.approx(ref.length_m)
    assert sum(p.reference_s for p in phases) == pytest.approx(ref.lap_time_s)
    # the trace is the lap sampled at 20 Hz, its crossing times linear between samples
    assert sum(p.loss_s for p in phases) == pytest.approx(k * ref.lap_time_s, rel=1e-3)
    worst = analysis.worst_phases(1)[0]
    assert worst.loss_s == pytest.approx(k * worst.reference_s, rel=1e-2) and worst.loss_s == max(
        p.loss_s for p in phases
    )
    assert "| 1 |" in markdown_report(analysis) and "braking, corner at" in markdown_report(analysis)


def test_stadium_phases_brake_into_each_bend_and_exit_out_of_it():
    ref = reference_lap(stadium(400.0, 40.0), race_car())
    phases = lap_phases(ref)
    braking = [p for p in phases if p[0] == "braking"]
    # the two bends: their reference-speed valleys, each preceded by a braking phase from the straight
    corners = sorted({round(p[3]) for p in braking})
    assert len(corners) == 2
    slow = ref.speed_mps.min()
    for corner in corners:
        assert ref.speed_mps[np.argmin(abs(ref.s_m - corner))] == pytest.approx(slow, rel=0.02)
    for kind, start, end, corner in phases:
        speed = ref.speed_mps[(ref.s_m >= start) & (ref.s_m <= end)]
        if kind == "braking" and end == pytest.approx(corner):
            assert speed[-1] <= speed[0]


@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_g_g_points_of_a_constant_speed_circle_lie_at_v_squared_over_r(direction):
    radius_m, speed_mps = 50.0, 25.0
    t = np.arange(400) * DT_S
    angle = direction * speed_mps * t / radius_m
    x, y = radius_m * np.cos(angle), radius_m * np.sin(angle)
    long_a, lat_a = path_accelerations_mps2(x, y, DT_S)
    inner = slice(2, -2)  # the two steps at each end are one-sided differences: within 2 %
    np.testing.assert_allclose(lat_a[inner], direction * speed_mps**2 / radius_m, rtol=1e-3)
    np.testing.assert_allclose(long_a[inner], 0.0, atol=1e-3 * speed_mps**2 / radius_m)
    np.testing.assert_allclose(np.hypot(long_a, lat_a), speed_mps**2 / radius_m, rtol=2e-2)
    assert friction_limit_mps2(FLAT_CAR, speed_mps) == pytest.approx(FLAT_CAR.friction_mu * GRAVITY_MPS2)


def test_g_g_of_a_straight_at_constant_acceleration_is_that_acceleration():
    accel = 6.0
    t = np.arange(100) * DT_S
    long_a, lat_a = path_accelerations_mps2(3.0 + 10.0 * t + 0.5 * accel * t * t, np.zeros_like(t), DT_S)
    np.testing.assert_allclose(long_a, accel, rtol=1e-9)
    np.testing.assert_allclose(lat_a, 0.0, atol=1e-9)


def test_the_time_at_a_distance_is_its_first_crossing_and_nan_beyond_the_farthest():
    # forward to 20 m, back to 10 m, forward to 30 m, at one step per second
    distance = np.array([10.0, 20.0, 15.0, 10.0, 20.0, 30.0])
    trace = trace_of(distance, np.arange(1.0, 7.0))
    np.testing.assert_allclose(time_at_distance_s(trace, [0.0, 5.0, 15.0, 25.0, 30.0]), [0.0, 0.5, 1.5, 5.5, 6.0])
    assert math.isnan(time_at_distance_s(trace, [30.5])[0])


def test_a_racing_line_reference_is_refused_as_the_delta_axis():
    ref = reference_lap(circle(80.0), FLAT_CAR, line="min_curvature")
    with pytest.raises(ValueError, match="centre-line"):
        analyse_lap("circle", slower_lap(ref, 0.1), ref, FLAT_CAR)


def test_episodes_on_procedural_circuits_are_analysed_once_per_circuit_against_their_own_reference():
    import torch

    from codriver.envs.factory import make_env
    from codriver.eval.lap_report import analyse_episodes
    from codriver.eval.metrics import evaluate

    env = make_env("race", batch_size=3, track=None, road_bank_size=2, seed=3, random_start=False, start_speed_mps=0.0)

    def full_throttle(td):
        return td.set("action", torch.tensor([[0.0, 1.0]]).expand(3, 2))

    rollout, poses = evaluate(full_throttle, env, max_steps=40)
    analysed = analyse_episodes(env, rollout, poses, track=None)
    roads = poses["road_idx"].tolist()
    assert [episode for episode, _ in analysed] == sorted({roads.index(r) for r in roads})
    for episode, analysis in analysed:
        r = roads[episode]
        assert analysis.name == f"road {int(env.scenario.bank.road_id[r])}"
        assert analysis.reference.lap_time_s == pytest.approx(reference_lap(env.scenario.bank[r : r + 1]).lap_time_s)
        assert len(analysis.trace.time_s) == 40 and (analysis.trace.throttle == 1.0).all()
        assert np.all(np.diff(analysis.trace.distance_m) > 0)  # full throttle from a standing start
    with pytest.raises(ValueError, match="start at the start line"):
        analyse_episodes(make_env("race", batch_size=3, track=None, road_bank_size=2), rollout, poses, track=None)
