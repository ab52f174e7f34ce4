"""Reward terms: named, unweighted, one [B] tensor each; the reward is their weighted sum.

Race (race paper): progress (eq. 8), termination rewards (Table A.2), action penalty (eq. 9),
combined as eq. (10) ``r = r_diff + r_ter - r_act``. Take-over (take-over thesis §4.7): distance
over lap time at the segment end, plus staying on the road.

Every term is emitted under ("next", "reward_terms", name); its weight comes from the scenario
config (``reward_weights``), so the sign lives in the weight: an event term is 1.0 on the step the
event happens, and Table A.2's -10 is the weight of the "off_track" term.
"""

from __future__ import annotations

import torch

RACE_EVENTS = ("off_track", "turning_back", "moving_backwards", "low_progress", "stalled")
"""The termination events of ``race_events``, each a 0/1 reward term."""
RACE_TERMS = ("progress", "finish", *RACE_EVENTS, "action")
REFERENCE_SPEED_MPS = 20.0
"""v_ref of race paper eq. (7), Table A.2: the progress term in metres is divided by it."""
RACE_WEIGHTS = {
    "progress": 1.0 / REFERENCE_SPEED_MPS,
    "time": 0.0,
    "finish": 100.0,
    "off_track": -10.0,
    "turning_back": -10.0,
    "moving_backwards": -10.0,
    "low_progress": -10.0,
    "stalled": -10.0,
    "action": -1.0,
}
"""Race paper Table A.2 values; "action" enters eq. (10) with a minus sign. Progress is
weighted 1 / v_ref as in eq. (7); the constant -ts of eq. (7) is the "time" term (the step time,
s), weighted 0 as eq. (8) drops it (``+env.reward_weights.time=-1`` restores eq. (7): a step then
pays ts (v / v_ref - 1), positive only above v_ref). A -10 penalty weighs as much as 200 m of
progress, as in the paper's Table A.2 scale. "stalled" is
codriver's, not the paper's (see ``race_events``)."""
TOR_TERMS = ("finish_speed", "on_road", "off_road")
TOR_WEIGHTS = {"finish_speed": 1.0, "on_road": 0.01, "off_road": -1.0}


def progress_reward(s_delta_m: torch.Tensor) -> torch.Tensor:
    """Race paper eq. (8): r_diff = s_t - s_{t-1}, metres along the centre line this step.

    Eq. (7) is this divided by the free reference speed v_ref minus the constant step time; the
    division is the "progress" weight (``RACE_WEIGHTS``: 1 / v_ref, Table A.2's v_ref = 20 m/s).
    """
    return s_delta_m


def action_penalty(action: torch.Tensor, scale: float, bound: float) -> torch.Tensor:
    """Race paper eq. (9), r_act = (|a| / p_sc - p_bnd + 1)^2, summed over action dims, [B].

    As printed the parabola is smallest at |a| = p_sc (p_bnd - 1), so it would reward large
    actions over zero ones; its purpose ("promotes control inputs within the valid actuator range")
    is a barrier, so the bracket is taken as a hinge, max(0, .): zero while |a| / p_sc <= p_bnd - 1
    and quadratic beyond. ``action`` is the policy's raw action [B, A], before clipping to bounds.
    """
    excess = (action.abs() / scale - bound + 1.0).clamp_min(0.0)
    return (excess * excess).sum(-1)


def track_position(d_m: torch.Tensor, width_left_m: torch.Tensor, width_right_m: torch.Tensor) -> torch.Tensor:
    """TORCS' trackPos: lateral offset over the half width on that side, 0 on the centre line, +1 at
    the left edge, -1 at the right edge, [B]."""
    return torch.where(d_m >= 0, d_m / width_left_m, d_m / width_right_m)


def race_events(
    track_pos: torch.Tensor,
    heading_error_rad: torch.Tensor,
    progress_rate_mps: torch.Tensor,
    steps: torch.Tensor,
    episode_return: torch.Tensor,
    *,
    off_track_limit: float,
    backwards_speed_mps: float,
    low_progress_steps: int,
    stall_speed_mps: float = 0.0,
    stall_grace_steps: int = 0,
) -> dict[str, torch.Tensor]:
    """Race paper Table A.2 termination events, bool [B] each:

    - off_track: |track position| > ``off_track_limit`` (1.2),
    - turning_back: the car points backwards along the centre line (|angle| > pi/2),
    - moving_backwards: the car moves backwards along the centre line faster than
      ``backwards_speed_mps`` (the table's "speed < 0", with a tolerance for a car at rest),
    - low_progress: more than ``low_progress_steps`` steps (500) and a negative episode reward.
    (The table's "damage" has no counterpart: the race scenario has no collisions.)

    Not in the table: stalled, progressing slower than ``stall_speed_mps`` after more than
    ``stall_grace_steps`` steps (off when ``stall_speed_mps`` is 0). A car that brakes to a stop
    with a positive return is caught by none of the table's events and sits until the time limit
    (6000 useless steps of a training slot, and a deterministic policy that never drives on).
    """
    return {
        "off_track": track_pos.abs() > off_track_limit,
        "turning_back": torch.cos(heading_error_rad) < 0,
        "moving_backwards": progress_rate_mps < -backwards_speed_mps,
        "low_progress": (steps > low_progress_steps) & (episode_return < 0),
        "stalled": (steps > stall_grace_steps) & (progress_rate_mps < stall_speed_mps) & (stall_speed_mps > 0),
    }


def distance_over_time(distance_m: torch.Tensor, time_s: torch.Tensor, reached_end: torch.Tensor) -> torch.Tensor:
    """Take-over thesis section 4.7, ``AddReward(distance / laptimes)`` when the car reaches the end of
    the road segment: distance over the time it took, m/s, on the step it reaches the end, else 0."""
    return torch.where(reached_end, distance_m / time_s.clamp_min(1e-6), 0.0)


def on_road_progress(s_delta_m: torch.Tensor, policy_on_road: torch.Tensor) -> torch.Tensor:
    """Take-over thesis section 4.7's "staying on the road", per metre: the progress along the road this
    step (m, never negative) while the policy drives and the car is on the road, [B].

    Paid per metre rather than per step, so that stopping on the road after the TOR earns nothing:
    a per-step bonus made standing still until the time limit worth more than reaching the end.
    """
    return torch.where(policy_on_road, s_delta_m.clamp_min(0.0), 0.0)


def weighted_sum(terms: dict[str, torch.Tensor], weights: dict[str, float]) -> torch.Tensor:
    """The reward: sum of weight * term over the named terms, [B] (eq. (10) for the race)."""
    total = torch.zeros_like(next(iter(terms.values())), dtype=torch.float32)
    for name, value in terms.items():
        total = total + weights[name] * value.to(torch.float32)
    return total


OVERTAKE_TERMS = (
    "progress",
    "alive",
    "lane_centre",
    "headway",
    "steer",
    "steer_change",
    "finish",
    "collision",
    "off_road",
)
OVERTAKE_WEIGHTS = {
    "progress": 0.1,
    "alive": 0.2,
    "lane_centre": -0.1,
    "headway": -1.0,
    "steer": -3.0,
    "steer_change": -1.0,
    "finish": 10.0,
    "collision": -10.0,
    "off_road": -10.0,
}
"""Hug-DRL (Wu et al.) overtaking reward as its released code weighs it: +0.2 a step, -3 |steer|,
-1 per unit steering change, +-10 at the end (finish; collision or leaving the road), and a
distance term to the vehicles ahead (``headway``); codriver adds progress toward the finish line,
0.1 per metre (the released code reaches the line by its +10 alone, on a 55 m section), and the
lateral offset from the lane centre (lane keeping)."""
LANE_CHANGE_TERMS = (
    "jerk_long",
    "jerk_lat",
    "time",
    "lane",
    "speed",
    "progress",
    "near_collision",
    "collision",
    "off_road",
    "finish",
)
LANE_CHANGE_WEIGHTS = {
    "jerk_long": -1e-5,
    "jerk_lat": -1e-5,
    "time": -1.0,
    "lane": -0.1,
    "speed": -0.05,
    "progress": 0.5,
    "near_collision": -0.5,
    "collision": -200.0,
    "off_road": -200.0,
    "finish": 10.0,
}
"""Lane-change paper eqs. 6-8: comfort -alpha jx^2 - beta jy^2 (jerk_long, jerk_lat), efficiency
w_t R_time + w_l R_lane + w_s R_speed (time: the control period in s, lane: |d - d*| in m, speed:
|v - v_desired| in m/s), safety R_near-collision while the nearest vehicle is closer than 20 m and
-200 on a collision, leaving the road included (a collision with its edge). The paper prints no
weight but the -200; these are codriver's. The paper's per-step terms are all costs, so the -200
must outweigh what driving on costs over the discount horizon, or ending the episode pays:
alpha = beta = 1e-5, since an exploring policy's steering and pedal noise makes squared jerks of
1e3-1e4 (m/s^3)^2 a step (-10 a step at 1e-3), the expert's ~30. "progress" (m along the road,
codriver's) pays for driving on, so that standing still, where nothing can go wrong, costs more
than driving: 0.5 a metre, under w_s / dt = 1, so the reward still peaks at v_desired. "finish"
(reaching the road's end) is codriver's, so that driving on pays more than waiting for the time
limit."""


def squared_jerk(accel_mps2: torch.Tensor, prev_accel_mps2: torch.Tensor, dt_s: float) -> torch.Tensor:
    """Lane-change paper eq. 6's comfort term for one axis: the squared jerk
    ((a_t - a_{t-1}) / dt)^2, (m/s^3)^2, [B]."""
    jerk = (accel_mps2 - prev_accel_mps2) / dt_s
    return jerk * jerk


def near_collision(distance_m: torch.Tensor, threshold_m: float) -> torch.Tensor:
    """Lane-change paper eq. 8's near-collision indicator: 1.0 while the distance D to the
    nearest vehicle is below ``threshold_m`` (20 m), else 0, [B]."""
    return (distance_m < threshold_m).float()


def headway_penalty(gap_ahead_m: torch.Tensor, safe_gap_m: float) -> torch.Tensor:
    """Hug-DRL's distance-to-the-front term as a penalty in [0, 1]: 1 - gap / safe_gap while the
    bumper gap to the vehicle ahead in the ego lane is under ``safe_gap_m``, 0 beyond, [B]."""
    return (1.0 - gap_ahead_m.clamp_min(0.0) / safe_gap_m).clamp_min(0.0)
