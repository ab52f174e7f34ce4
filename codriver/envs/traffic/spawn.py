"""``spawn_traffic``: the episode's vehicles and obstacles from counter-based random draws.

Each lane of the span [ego_s - spawn_behind_m, ego_s + spawn_ahead_m] is cut into cells of
``cell_length_m``; the cells on the road (and, in the ego car's lane, clear of the ego car) are
shuffled by a random key each, and vehicle k takes the k-th cell, so no two vehicles overlap
(a vehicle sits inside its cell with ``spawn_gap_m`` to spare). Obstacles take the first cells,
cars the next ones. Every number is ``rng.slot_uniform(stream, episode, draw)`` with its own draw
index, so a batch draws what B batch-1 envs with the streams ``seed, seed + 1, ...`` draw.
"""

from __future__ import annotations

import math

import torch

from codriver.envs.rng import slot_uniform
from codriver.envs.traffic.config import OBSTACLE_KINDS, TrafficConfig
from codriver.envs.traffic.lanes import lane_center_d_m
from codriver.envs.traffic.state import KIND_CAR, KIND_CONE, KIND_MOVING_OBSTACLE, KIND_ROAD_WORK, TrafficState

DRAW_BASE = 1 << 20
"""First draw index used by the traffic (scenario draws use small indices)."""
_DRAW_STRIDE = 1 << 16
(
    _CELL_KEY,
    _CAR_COUNT,
    _OBSTACLE_COUNT,
    _AGGRESSION,
    _DESIRED_SPEED,
    _SPEED_FRACTION,
    _LENGTH,
    _WIDTH,
    _OBSTACLE_KIND,
    _POSITION,
    _DECISION_PHASE,
    _MOVING_SPEED,
) = range(12)


def _uniform(stream, episode, field: int, count: int, draw_base: int) -> torch.Tensor:
    """[B, count] uniforms: draw ``draw_base + field * 2**16 + index``."""
    index = torch.arange(count, dtype=torch.int64, device=stream.device)
    return slot_uniform(stream[:, None], episode[:, None], draw_base + field * _DRAW_STRIDE + index[None, :])


def _between(pair, u: torch.Tensor) -> torch.Tensor:
    return pair[0] + (pair[1] - pair[0]) * u


def _count(pair, u: torch.Tensor) -> torch.Tensor:
    return (pair[0] + (u * (pair[1] - pair[0] + 1)).long()).clamp(max=pair[1])


def spawn_traffic(
    stream: torch.Tensor,
    episode: torch.Tensor,
    cfg: TrafficConfig,
    road_length_m: torch.Tensor,
    closed: torch.Tensor,
    n_lanes,
    lane_width_m: float,
    ego_s_m: torch.Tensor,
    ego_lane: torch.Tensor,
    ego_speed_mps=None,
    ego_length_m=4.5,
    max_lanes: int | None = None,
    draw_base: int = DRAW_BASE,
) -> TrafficState:
    """A [B, K] ``TrafficState`` (K = ``cfg.max_vehicles``) for the episodes ``episode`` [B] of the
    slot streams ``stream`` [B] (``rng.slot_streams``).

    road_length_m, closed: [B] road length and circuit flag (on circuits positions wrap modulo the
    length and the span must not exceed it; on open roads cells off the road are skipped);
    n_lanes: int or [B] int64 lanes per slot (``max_lanes``, an int, bounds it when it is a tensor);
    ego_s_m, ego_lane: [B] the ego car's arc length and lane (no vehicle spawns within
    ``ego_clearance_m`` of its centre in that lane); ego_speed_mps ([B] or a number), when given,
    with ego_length_m, makes the ego car one of the vehicles the speed cap below looks at: the cars
    behind it are capped by it, and since its own speed is given, a vehicle ahead of it in its lane
    that it could not stop behind at ``spawn_decel_mps2`` (the same rule) is left inactive.

    Car speeds start at ``initial_speed_fraction`` of v0, capped so that each car could stop at
    ``spawn_decel_mps2`` behind every vehicle ahead in its lane stopping at that deceleration:
    v_k^2 <= v_j^2 + 2 b G_kj, with G_kj the gap to j less the longest vehicle length for each
    vehicle between them (a lower bound of the summed gaps, which makes the cap hold pair by pair;
    on circuits "ahead" wraps round).
    """
    if isinstance(n_lanes, torch.Tensor) and max_lanes is None:
        raise ValueError("spawn_traffic: pass max_lanes (an int) when n_lanes is a tensor")
    max_lanes = int(n_lanes) if max_lanes is None else int(max_lanes)
    k_max, cell = cfg.max_vehicles, cfg.cell_length_m
    span = cfg.spawn_behind_m + cfg.spawn_ahead_m
    per_lane = math.ceil(span / cell)
    n_cells = max_lanes * per_lane
    device = ego_s_m.device
    n_lanes_b = torch.as_tensor(n_lanes, device=device).expand(ego_s_m.shape)[:, None]
    length_b, closed_b = road_length_m[:, None], closed[:, None]

    cell_index = torch.arange(n_cells, device=device)
    cell_lane = (cell_index // per_lane)[None, :]
    cell_start = ego_s_m[:, None] - cfg.spawn_behind_m + (cell_index % per_lane)[None, :] * cell  # [B, C]
    on_road = torch.where(
        closed_b,
        (cell_start - cell_start[:, :1] + cell) <= length_b,
        (cell_start >= 0) & (cell_start + cell <= length_b),
    )
    rel = cell_start - ego_s_m[:, None]

    def near_ego(offset):  # the cell, moved by offset, reaches into the ego car's clearance
        return (rel + offset < cfg.ego_clearance_m) & (rel + offset + cell > -cfg.ego_clearance_m)

    near = near_ego(0.0) | (closed_b & (near_ego(length_b) | near_ego(-length_b)))
    valid = on_road & (cell_lane < n_lanes_b) & ~(near & (cell_lane == ego_lane[:, None]))
    keys = torch.where(valid, _uniform(stream, episode, _CELL_KEY, n_cells, draw_base), 2.0)
    if n_cells < k_max:
        keys = torch.cat([keys, keys.new_full((keys.shape[0], k_max - n_cells), 3.0)], 1)
    order_keys, order = torch.topk(keys, k_max, dim=1, largest=False, sorted=True)  # [B, K]
    order = order.clamp(max=n_cells - 1)
    lane = torch.gather(cell_lane.expand(keys.shape[0], -1), 1, order)
    start = torch.gather(cell_start, 1, order)

    def draw(field, count=k_max):
        return _uniform(stream, episode, field, count, draw_base)

    rank = torch.arange(k_max, device=device)[None, :]
    n_obstacles = _count(cfg.obstacle_count, draw(_OBSTACLE_COUNT, 1))
    n_cars = _count(cfg.car_count, draw(_CAR_COUNT, 1))
    active = (order_keys < 1.0) & (rank < n_obstacles + n_cars)
    weights = torch.tensor([cfg.obstacle_kind_weights.get(k, 0.0) for k in OBSTACLE_KINDS], device=device)
    cum = torch.cumsum(weights, 0) / weights.sum().clamp(min=1e-12)
    obstacle_kind = 1 + (draw(_OBSTACLE_KIND)[..., None] >= cum[:-1]).sum(-1)
    kind = torch.where(rank < n_obstacles, obstacle_kind, KIND_CAR)

    u_len, u_wid = draw(_LENGTH), draw(_WIDTH)
    length = torch.where(
        kind == KIND_ROAD_WORK, _between(cfg.road_work_length_m, u_len), _between(cfg.car_length_m, u_len)
    )
    width = torch.where(
        kind == KIND_ROAD_WORK, _between(cfg.road_work_width_m, u_wid), _between(cfg.car_width_m, u_wid)
    )
    length = torch.where(kind == KIND_CONE, cfg.cone_size_m, length)
    width = torch.where(kind == KIND_CONE, cfg.cone_size_m, width)
    s = start + 0.5 * length + draw(_POSITION) * (cell - length - cfg.spawn_gap_m)

    u = draw(_AGGRESSION)
    v0 = _between(cfg.desired_speed_mps, draw(_DESIRED_SPEED))
    speed = torch.where(
        kind == KIND_CAR,
        v0 * _between(cfg.initial_speed_fraction, draw(_SPEED_FRACTION)),
        torch.where(kind == KIND_MOVING_OBSTACLE, _between(cfg.moving_obstacle_speed_mps, draw(_MOVING_SPEED)), 0.0),
    )
    b, longest = cfg.spawn_decel_mps2, cfg.max_vehicle_length_m
    if ego_speed_mps is None:
        gaps = _stopping_gaps(s, length, lane, active, road_length_m, closed, longest)
        speed = _spawn_speed_cap(_stopping_reach(gaps, speed, b), speed, active & (kind == KIND_CAR))
    else:  # the ego car is one more vehicle, ahead of those behind it and behind those ahead of it

        def with_ego(x, ego_value):
            column = torch.as_tensor(ego_value, dtype=x.dtype, device=device).expand(x.shape[0])
            return torch.cat([x, column[:, None]], 1)

        poses = (with_ego(s, ego_s_m), with_ego(length, ego_length_m), with_ego(lane, ego_lane))
        gaps = _stopping_gaps(*poses, with_ego(active, True), road_length_m, closed, longest)
        speeds = with_ego(speed, ego_speed_mps)
        speeds = _spawn_speed_cap(
            _stopping_reach(gaps, speeds, b), speeds, with_ego(active & (kind == KIND_CAR), False)
        )
        speed = speeds[:, :k_max]
        # the ego car cannot be slowed: a vehicle it could not stop behind is not spawned
        ego_reach = _stopping_reach(gaps, speeds, b)[:, k_max, :k_max]
        active = active & (ego_reach >= speeds[:, k_max : k_max + 1] ** 2)
    s = torch.where(closed_b, torch.remainder(s, length_b), s)
    d = lane_center_d_m(lane.to(torch.float32), n_lanes_b, lane_width_m)
    zeros = torch.zeros_like(s)
    return TrafficState(
        s_m=s,
        d_m=d,
        lane=lane,
        target_lane=lane.clone(),
        speed_mps=speed,
        heading_rad=zeros,
        length_m=length,
        width_m=width,
        kind=kind,
        active=active,
        lane_change_start_d_m=d.clone(),
        lane_change_elapsed_s=zeros.clone(),
        lane_change_duration_s=_between(cfg.lane_change_duration_s, u),
        decision_timer_s=draw(_DECISION_PHASE) * cfg.decision_period_s,
        desired_speed_mps=v0,
        time_headway_s=_between(cfg.time_headway_s, u),
        min_gap_m=_between(cfg.min_gap_m, u),
        max_accel_mps2=_between(cfg.max_accel_mps2, u),
        comfort_decel_mps2=_between(cfg.comfort_decel_mps2, u),
        politeness=_between(cfg.politeness, u),
        lane_change_threshold_mps2=_between(cfg.lane_change_threshold_mps2, u),
        safe_decel_mps2=_between(cfg.safe_decel_mps2, u),
        batch_size=s.shape,
    )


def _stopping_gaps(s_m, length_m, lane, present, road_length_m, closed, longest_m: float) -> torch.Tensor:
    """[B, k, j] G_kj: the gap from vehicle k to vehicle j ahead in its lane less the longest vehicle
    length for each vehicle between them (inf where j is not ahead of k in its lane); [B, J] inputs;
    on circuits "ahead" wraps round."""
    delta = s_m[:, None, :] - s_m[:, :, None]  # [B, k, j]
    wrap = closed[:, None, None]
    fwd = torch.where(wrap, torch.remainder(delta, road_length_m[:, None, None]), delta)
    ahead = present[:, None, :] & (lane[:, None, :] == lane[:, :, None]) & (fwd > 0)
    between = (ahead[:, :, None, :] & (fwd[:, :, None, :] < fwd[:, :, :, None])).sum(-1)  # [B, k, j]
    gap = (fwd - 0.5 * (length_m[:, None, :] + length_m[:, :, None]) - between * longest_m).clamp(min=0.0)
    return torch.where(ahead, gap, float("inf"))


def _stopping_reach(gaps: torch.Tensor, speed_mps, decel_mps2: float) -> torch.Tensor:
    """[B, k, j] v_j^2 + 2 b G_kj: the largest squared speed at which vehicle k can stop at ``decel_mps2``
    behind vehicle j stopping at it too (inf where j is not ahead of k)."""
    return speed_mps[:, None, :] ** 2 + 2.0 * decel_mps2 * gaps


def _spawn_speed_cap(reach: torch.Tensor, speed_mps, capped) -> torch.Tensor:
    """v_k = sqrt(min(v_k^2, min_j ``reach`` [B, k, j])) for the ``capped`` vehicles (``spawn_traffic``)."""
    limit = torch.minimum(speed_mps**2, reach.amin(-1)).sqrt()
    return torch.where(capped, limit, speed_mps)
