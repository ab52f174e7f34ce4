import pytest
import torch

from codriver.envs.rng import slot_streams
from codriver.envs.traffic.config import TrafficConfig
from codriver.envs.traffic.spawn import spawn_traffic
from codriver.envs.traffic.state import KIND_CAR

B = 64


def spawn(cfg, seed=0, n=B, closed=False, length=2000.0, ego_s=150.0, ego_lane=1):
    return spawn_traffic(
        slot_streams(seed, n),
        torch.full((n,), 3, dtype=torch.int64),
        cfg,
        torch.full((n,), length),
        torch.full((n,), closed),
        3,
        3.5,
        torch.full((n,), ego_s),
        torch.full((n,), ego_lane, dtype=torch.int64),
    )


def test_counts_kinds_and_no_overlap():
    cfg = TrafficConfig(car_count=[5, 12], obstacle_count=[1, 3])
    st = spawn(cfg)
    cars = (st.active & (st.kind == KIND_CAR)).sum(1)
    obstacles = (st.active & (st.kind != KIND_CAR)).sum(1)
    assert cars.min() >= 5 and cars.max() <= 12 and obstacles.min() >= 1 and obstacles.max() <= 3
    assert cars.unique().numel() > 3
    same_lane = st.active[:, :, None] & st.active[:, None, :] & (st.lane[:, :, None] == st.lane[:, None, :])
    same_lane &= ~torch.eye(cfg.max_vehicles, dtype=torch.bool)
    gap = (st.s_m[:, :, None] - st.s_m[:, None, :]).abs() - 0.5 * (st.length_m[:, :, None] + st.length_m[:, None, :])
    assert (gap[same_lane] >= cfg.spawn_gap_m - 1e-3).all()
    ego_lane = st.active & (st.lane == 1)
    assert ((st.s_m - 150.0).abs()[ego_lane] >= cfg.ego_clearance_m).all()
    assert (st.s_m[st.active] >= 50.0 - 1e-3).all() and (st.s_m[st.active] <= 450.0).all()
    assert (st.lane[st.active] < 3).all()


def test_speed_cap_lets_every_car_stop_behind_its_leader():
    cfg = TrafficConfig(obstacle_count=[2, 4], spawn_decel_mps2=2.0)
    st = spawn(cfg)
    order = torch.argsort(torch.where(st.active, st.s_m, -1e9), dim=1, descending=True)
    for b in range(B):  # consecutive vehicles per lane: v_f^2 <= v_l^2 + 2 b gap
        for lane in range(3):
            idx = [int(k) for k in order[b] if st.active[b, k] and st.lane[b, k] == lane]
            for lead, follow in zip(idx, idx[1:]):
                gap = st.s_m[b, lead] - st.s_m[b, follow] - 0.5 * (st.length_m[b, lead] + st.length_m[b, follow])
                if st.kind[b, follow] == KIND_CAR:
                    assert st.speed_mps[b, follow] ** 2 <= st.speed_mps[b, lead] ** 2 + 4.0 * gap + 1e-3


def test_the_ego_car_can_stop_behind_every_vehicle_ahead_and_caps_those_behind():
    """With the ego car's speed given it is one more vehicle of the rule v_f^2 <= v_l^2 + 2 b gap: every
    car behind it in its lane can stop behind it, and it can stop behind every vehicle spawned ahead
    of it in its lane (the others are left inactive), consecutive pairs checked by hand."""
    cfg = TrafficConfig(car_count=[10, 16], obstacle_count=[2, 4], spawn_decel_mps2=2.0)
    n, ego_s, ego_v, ego_len = B, 150.0, 20.0, 4.5
    common = (torch.full((n,), 2000.0), torch.full((n,), False), 3, 3.5)
    ego = (torch.full((n,), ego_s), torch.full((n,), 1, dtype=torch.int64))
    st = spawn_traffic(slot_streams(0, n), torch.full((n,), 3, dtype=torch.int64), cfg, *common, *ego, ego_v, ego_len)
    free = spawn(cfg)  # the same draws without the ego car's speed
    checked_ahead = checked_behind = 0
    for b in range(n):
        in_lane = [k for k in range(cfg.max_vehicles) if st.active[b, k] and st.lane[b, k] == 1]
        ahead = [k for k in in_lane if st.s_m[b, k] > ego_s]
        behind = [k for k in in_lane if st.s_m[b, k] < ego_s]
        if ahead:
            k = min(ahead, key=lambda k: float(st.s_m[b, k]))
            gap = float(st.s_m[b, k]) - ego_s - 0.5 * (float(st.length_m[b, k]) + ego_len)
            assert ego_v**2 <= float(st.speed_mps[b, k]) ** 2 + 2 * 2.0 * gap + 1e-3
            checked_ahead += 1
        if behind:
            k = max(behind, key=lambda k: float(st.s_m[b, k]))
            gap = ego_s - float(st.s_m[b, k]) - 0.5 * (float(st.length_m[b, k]) + ego_len)
            if st.kind[b, k] == KIND_CAR:
                assert float(st.speed_mps[b, k]) ** 2 <= ego_v**2 + 2 * 2.0 * gap + 1e-3
                checked_behind += 1
    assert checked_ahead >= 10 and checked_behind >= 10
    removed = free.active & ~st.active
    assert removed.any() and (free.lane[removed] == 1).all() and (free.s_m[removed] > ego_s).all()
    assert (st.active <= free.active).all()


def test_batch_equals_batch_one_envs():
    cfg = TrafficConfig()
    batch = spawn(cfg, seed=7, n=5)
    for i in range(5):
        one = spawn(cfg, seed=7 + i, n=1)
        for name in ("s_m", "lane", "kind", "active", "speed_mps", "time_headway_s", "decision_timer_s"):
            torch.testing.assert_close(getattr(batch, name)[i : i + 1], getattr(one, name))


def test_circuit_wraps_positions():
    cfg = TrafficConfig(spawn_behind_m=100.0, spawn_ahead_m=300.0)
    st = spawn(cfg, closed=True, length=400.0, ego_s=20.0)
    assert (st.s_m[st.active] >= 0).all() and (st.s_m[st.active] < 400.0).all()
    in_ego_lane = st.active & (st.lane == 1)
    assert in_ego_lane.any()
    # the clearance holds across the seam too: distance to s = 20 going either way round
    around = torch.remainder(st.s_m - 20.0, 400.0)
    assert (torch.minimum(around, 400.0 - around)[in_ego_lane] >= cfg.ego_clearance_m).all()


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("cell_length_m", 10.0, "cell_length_m"),
        ("car_count", [5, 2], "car_count"),
        ("time_headway_s", [1.0, -1.0], "time_headway_s"),
        ("obstacle_kind_weights", {"tree": 1.0}, "tree"),
    ],
)
def test_bad_config_names_the_field(field, value, message):
    with pytest.raises(ValueError, match=message):
        TrafficConfig(**{field: value})
