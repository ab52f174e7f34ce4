import math

import numpy as np
import pytest
import torch

from codriver.envs.rng import slot_streams
from codriver.envs.roads import RoadBank
from codriver.envs.scenarios.sensing import box_lidar, lane_gaps, nearest_vehicles_features, occupancy_grid
from codriver.envs.traffic.collision import ego_collides
from codriver.envs.traffic.config import TrafficConfig
from codriver.envs.traffic.spawn import spawn_traffic
from codriver.envs.traffic.step import EgoCar, step_traffic, traffic_world_pose, traffic_world_velocity


@pytest.mark.slow
def test_traffic_step_and_sensing_compile_without_graph_breaks():
    """torch.compile(fullgraph=True) of a scenario-like step: traffic, world poses, collision,
    lidar, features, grid and gaps, all at once; compiled and eager agree over several steps."""
    b = 8
    xy = np.stack([np.arange(501.0) * 2.0, 20.0 * np.sin(np.arange(501.0) / 50.0)], 1)
    bank = RoadBank.from_polylines([(xy, np.full(501, 5.25), np.full(501, 5.25), False)])
    road = torch.zeros(b, dtype=torch.int64)
    length, closed = bank.length_m[road], bank.closed[road]
    cfg = TrafficConfig()
    st = spawn_traffic(
        slot_streams(3, b),
        torch.zeros(b, dtype=torch.int64),
        cfg,
        length,
        closed,
        3,
        3.5,
        torch.full((b,), 200.0),
        torch.ones(b, dtype=torch.int64),
        ego_speed_mps=20.0,
    )
    ego = EgoCar(
        torch.full((b,), 200.0), torch.zeros(b), torch.full((b,), 20.0), torch.full((b,), 4.5), torch.full((b,), 1.8)
    )
    angles = torch.linspace(-math.pi / 2, math.pi / 2, 17)
    ray_cos, ray_sin = torch.cos(angles), torch.sin(angles)

    def step(state):
        state = step_traffic(state, ego, 3.5, 3, 0.1, length, closed)
        x, y, yaw = traffic_world_pose(bank, road, state)
        vx, vy = traffic_world_velocity(state, yaw)
        ex, ey, eyaw = x[:, 0] * 0 + 400.0, y[:, 0] * 0, yaw[:, 0] * 0
        hit = ego_collides(ex, ey, eyaw, 4.5, 1.8, x, y, yaw, state.length_m, state.width_m, state.active)
        lidar = box_lidar(ex, ey, eyaw, x, y, yaw, state.length_m, state.width_m, state.active, ray_cos, ray_sin, 100.0)
        feats = nearest_vehicles_features(ex, ey, eyaw, ex * 0 + 20.0, ey, x, y, yaw, vx, vy, state.active, 5)
        grid = occupancy_grid(
            ex, ey, eyaw, x, y, yaw, state.length_m, state.width_m, state.active, 64, 24, 1.0, 48.0, 5.3
        )
        gaps = lane_gaps(state, ego, 3, 3.5, length, closed)
        return state, (hit, lidar, feats, grid) + gaps

    compiled = torch.compile(step, fullgraph=True, dynamic=False)
    eager_state, compiled_state = st, st
    for _ in range(3):
        eager_state, eager_out = step(eager_state)
        compiled_state, compiled_out = compiled(compiled_state)
        for name in ("s_m", "d_m", "speed_mps", "lane", "target_lane", "active"):
            torch.testing.assert_close(getattr(compiled_state, name), getattr(eager_state, name), atol=1e-4, rtol=1e-5)
        for e, c in zip(eager_out, compiled_out):
            torch.testing.assert_close(c, e, atol=1e-3, rtol=1e-5)
