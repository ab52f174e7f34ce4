"""The guided controller: eq. 8's cost on hand-made rollouts, the Frenet model, MPPI on a quadratic, and
the policy module on a traffic env (hints change its plan the way they should)."""

from __future__ import annotations

import math

import pytest
import torch

from codriver.envs import make_env
from codriver.envs.lanes import make_lane_bank
from codriver.guidance import gestures
from codriver.guidance.hints import HintState
from codriver.guidance.mpc import GuidedController, MpcConfig, curvature_at, mppi_update, plan_cost, rollout, shift_plan
from codriver.guidance.risk import boundary_risk

CFG = MpcConfig(horizon=3, samples=2)


def _context(n_objects=1, active=False, obj_s=0.0, obj_d=0.0):
    b, k, h = 1, n_objects, CFG.horizon
    full = torch.full((b, k, h), 0.0)
    return {
        "lateral_ref_m": torch.tensor([-1.75]),
        "speed_goal_mps": torch.tensor([10.0]),
        "half_width_m": torch.tensor([3.5]),
        "ego_length_m": 4.0,
        "ego_width_m": 2.0,
        "objects": {
            "s": full + obj_s,
            "d": full + obj_d,
            "heading": full,
            "length": torch.full((b, k), 4.0),
            "width": torch.full((b, k), 2.0),
            "speed": torch.zeros(b, k),
            "active": torch.full((b, k), active),
        },
        "hints": HintState.empty(1, 4, 10.0),
    }


def test_plan_cost_on_a_hand_made_case():
    h, dt = CFG.horizon, CFG.dt_s
    s = torch.tensor([[[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]]])
    d = torch.full((1, 2, h), -1.75)
    psi = torch.zeros(1, 2, h)
    v = torch.tensor([[[10.0] * h, [12.0] * h]])
    inputs = torch.zeros(1, 2, h, 2)
    inputs[0, 1, :, 0] = 1.0  # sample 1 accelerates at 1 m/s^2 throughout
    cost = plan_cost((s, d, psi, v), inputs, torch.zeros(1, 2), _context(), CFG)
    rb = float(boundary_risk(torch.tensor(-1.75), 3.5, CFG.risk))
    lane_keeping = h * CFG.q_risk * rb
    extra = h * CFG.q_speed * 4.0 + h * CFG.q_accel * 1.0 + CFG.q_jerk * (1.0 / dt) ** 2
    torch.testing.assert_close(cost, torch.tensor([[lane_keeping, lane_keeping + extra]]))
    on_object = plan_cost((s, d, psi, v), inputs, torch.zeros(1, 2), _context(active=True, obj_s=2.0, obj_d=-1.75), CFG)
    sx = 2.0 + CFG.risk.longitudinal_margin_m
    rc = CFG.risk.object_peak * sum(math.exp(-0.5 * (ds / sx) ** 2) for ds in (-1.0, 0.0, 1.0))
    crash = h * CFG.q_collision  # |ds| <= 1 < (4 + 4) / 2 + 0.5 at every step: the box overlaps throughout
    torch.testing.assert_close(on_object - cost, torch.full((1, 2), CFG.q_risk * rc + crash))


def test_collision_cost_holds_from_the_first_contact_to_the_horizon():
    """An object predicted at s = 10, 2, 10 touches the rollout (s = 1, 2, 3) only at step 2: the crash
    costs q_collision at steps 2 and 3 (the episode would have ended), nothing at step 1."""
    s = torch.tensor([[[1.0, 2.0, 3.0]]])
    d, psi, v = torch.full((1, 1, 3), -1.75), torch.zeros(1, 1, 3), torch.full((1, 1, 3), 10.0)
    context = _context(active=True, obj_d=-1.75)
    context["objects"]["s"] = torch.tensor([[[10.0, 2.0, 10.0]]])
    states, inputs = (s, d, psi, v), torch.zeros(1, 1, 3, 2)
    free = MpcConfig(horizon=3, samples=1, q_collision=0.0)
    crash = plan_cost(states, inputs, torch.zeros(1, 2), context, CFG) - plan_cost(
        states, inputs, torch.zeros(1, 2), context, free
    )
    torch.testing.assert_close(crash, torch.tensor([[2 * CFG.q_collision]]))
    context["objects"]["d"] = torch.full((1, 1, 3), -1.75 + 2.0 + 0.2 + 0.01)  # beside it, just beyond the margin
    crash = plan_cost(states, inputs, torch.zeros(1, 2), context, CFG) - plan_cost(
        states, inputs, torch.zeros(1, 2), context, free
    )
    torch.testing.assert_close(crash, torch.zeros(1, 1))


def test_frenet_model_straight_and_speed_bounds():
    cfg = MpcConfig(horizon=4, dt_s=0.5, speed_bounds_mps=(0.0, 11.0))
    inputs = torch.zeros(1, 1, 4, 2)
    inputs[..., 0] = 1.0
    s, d, psi, v = rollout(
        torch.zeros(1), torch.ones(1), torch.zeros(1), torch.full((1,), 10.0), inputs, torch.zeros_like, 2.6, cfg
    )
    torch.testing.assert_close(v[0, 0], torch.tensor([10.5, 11.0, 11.0, 11.0]))
    torch.testing.assert_close(s[0, 0], torch.tensor([5.0, 10.25, 15.75, 21.25]))
    torch.testing.assert_close(d[0, 0], torch.ones(4))
    assert psi.abs().max() == 0


def test_steering_on_the_curvature_holds_the_heading():
    """On a bend of curvature kappa, delta = atan(L kappa) keeps psi = 0 (the car follows the road)."""
    kappa, wheelbase = 1 / 200.0, 2.6
    inputs = torch.zeros(1, 1, 10, 2)
    inputs[..., 1] = math.atan(wheelbase * kappa)
    _, d, psi, _ = rollout(
        torch.zeros(1),
        torch.zeros(1),
        torch.zeros(1),
        torch.full((1,), 15.0),
        inputs,
        lambda s: torch.full_like(s, kappa),
        wheelbase,
        MpcConfig(horizon=10),
    )
    assert psi.abs().max() < 1e-6 and d.abs().max() < 1e-6


def test_curvature_at_matches_the_bank_at_vertices():
    bank = make_lane_bank(1, seed=3, shapes=("curve",))
    road = torch.zeros(1, dtype=torch.int64)
    s = bank.s_m[:, 50:60]
    torch.testing.assert_close(curvature_at(bank, road, s), bank.curvature_1pm[:, 50:60], atol=1e-6, rtol=1e-4)


def test_shift_plan_interpolates_and_repeats_the_last_input():
    plan = torch.arange(4.0)[None, :, None].expand(1, 4, 2)
    torch.testing.assert_close(shift_plan(plan, 0.5)[0, :, 0], torch.tensor([0.5, 1.5, 2.5, 3.0]))


def test_mppi_converges_on_a_quadratic():
    cfg = MpcConfig(horizon=5, samples=256, accel_bounds_mps2=(-3.0, 3.0), steer_bounds_rad=(-0.3, 0.3))
    target = torch.tensor([1.5, -0.1])
    plan = torch.zeros(2, 5, 2)
    gen = torch.Generator().manual_seed(0)
    for _ in range(30):
        plan, _ = mppi_update(plan, lambda u: ((u - target) ** 2 / torch.tensor([1.0, 0.01])).sum((-1, -2)), cfg, gen)
    torch.testing.assert_close(plan, target.expand(2, 5, 2), atol=0.15, rtol=0.0)


@pytest.fixture(scope="module")
def env():
    return make_env("overtake", batch_size=2, seed=3, road_bank_size=2, layout="test1")


def test_policy_module_hints_steer_its_plan(env):
    td = env.reset()
    cfg = MpcConfig(samples=64)
    plain = GuidedController(env, cfg, seed=1)
    action = plain(td.clone())["action"]
    assert action.shape == (2, 2) and env.action_spec.is_in(action)
    assert plain.hints.lane.tolist() == [0, 0]

    guided = GuidedController(env, cfg, seed=1)
    guided.restart_fresh_slots()
    guided.give(gestures.Stop(slot=0))
    guided.give(gestures.LaneChange(+1, slot=1))
    assert guided.hints.speed_goal_mps[0] == 0 and guided.hints.lane.tolist() == [0, 1]
    for _ in range(3):
        accel, _ = guided.solve()
    assert accel[0] < -0.5
    assert guided.plan[1, :, 1].mean() > 0.005  # steering left, toward lane 1
    car = env.drive_state.vehicle
    ahead = gestures.car_to_world(torch.tensor([[30.0, 0.0]]), car.x_m[:1], car.y_m[:1], car.yaw_rad[:1])[0]
    guided.give(gestures.AvoidObstacle(float(ahead[0]), float(ahead[1]), slot=0))
    assert guided.hints.obstacle_on.tolist() == [1.0, 0.0]
    torch.testing.assert_close(guided.hints.obstacle_sd[0, 0], env.drive_state.s_m[0] + 30.0, atol=0.5, rtol=0)
    field = guided.risk_map(rows=16, cols=8, cell_m=2.0, ahead_m=32.0)
    assert field.shape == (2, 16, 8)
    assert field[0, 0:2, 3:5].mean() > field[1, 0:2, 3:5].mean()  # the pointed obstacle 30 m ahead of slot 0
    with pytest.raises(ValueError, match="6"):
        guided.give(gestures.Trajectory(((0.0, 0.0),) * 5))


def test_simulated_gesture_waits_its_reaction_time_then_rests(env):
    from codriver.guidance.simulated import GesturerConfig, SimulatedGesturer

    env.reset()
    ctl = GuidedController(env, MpcConfig(samples=8))
    gesturer = SimulatedGesturer(env, ctl, GesturerConfig(reaction_s=(0.3, 0.0), cooldown_s=0.5))
    held = torch.tensor([True, False])
    fired = [gesturer._fire("stop", held).tolist() for _ in range(25)]
    first = [i for i, f in enumerate(fired) if f[0]]
    assert first == [5, 20]  # after 0.3 s at 20 Hz (6 steps), then 0.5 s of rest (10) and 0.3 s again
    assert not any(f[1] for f in fired) and gesturer.counts["stop"] == 2
