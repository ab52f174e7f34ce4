"""What the ego car senses of the traffic (``scenarios.sensing``), against hand-computed scenes."""

import math

import pytest
import torch

from codriver.envs.scenarios.sensing import box_lidar, lane_gaps, nearest_vehicles_features, occupancy_grid
from codriver.envs.traffic.state import place_vehicles
from codriver.envs.traffic.step import EgoCar

INF = math.inf


def t(*values):
    return torch.tensor([list(values)], dtype=torch.float32)


ZERO = torch.zeros(1)


def test_box_lidar_ranges_at_hand_computed_distances():
    angles = torch.tensor([0.0, math.atan2(0.5, 9.0), math.pi / 4])
    cos, sin = torch.cos(angles), torch.sin(angles)
    on = torch.tensor([[True]])
    # a 2 x 2 box centred 10 m ahead: front face at 9 m; the second ray meets it at (9, 0.5); the third misses
    ranges = box_lidar(ZERO, ZERO, ZERO, t(10.0), t(0.0), t(0.0), t(2.0), t(2.0), on, cos, sin, 50.0)
    torch.testing.assert_close(ranges[0], torch.tensor([9.0, math.hypot(9.0, 0.5), 50.0]))
    # turned by 45 degrees, its near corner is at 10 - sqrt(2)
    turned = box_lidar(ZERO, ZERO, ZERO, t(10.0), t(0.0), t(math.pi / 4), t(2.0), t(2.0), on, cos[:1], sin[:1], 50.0)
    assert turned.item() == pytest.approx(10.0 - math.sqrt(2.0), abs=1e-5)
    # the rays turn with the car: facing +y, the box at (0, 10) is 9 m ahead, the one at (30, 0) unseen
    facing_y = box_lidar(
        ZERO,
        ZERO,
        torch.tensor([math.pi / 2]),
        t(0.0, 30.0),
        t(10.0, 0.0),
        t(0.0, 0.0),
        t(2.0, 2.0),
        t(2.0, 2.0),
        torch.tensor([[True, True]]),
        cos[:1],
        sin[:1],
        50.0,
    )
    assert facing_y.item() == pytest.approx(9.0, abs=1e-5)
    hidden = box_lidar(ZERO, ZERO, ZERO, t(10.0), t(0.0), t(0.0), t(2.0), t(2.0), ~on, cos, sin, 50.0)
    torch.testing.assert_close(hidden[0], torch.full((3,), 50.0))
    inside = box_lidar(t(10.0)[0], ZERO, ZERO, t(10.0), t(0.0), t(0.0), t(2.0), t(2.0), on, cos, sin, 50.0)
    torch.testing.assert_close(inside[0], torch.zeros(3))


def test_nearest_vehicles_features_in_the_car_frame_scaled_and_padded():
    # the car at the origin facing +y at 10 m/s (body frame: vx 10, vy 0)
    car = (ZERO, ZERO, torch.tensor([math.pi / 2]), torch.tensor([10.0]), ZERO)
    x, y = t(0.0, -5.0, 0.0, 100.0), t(20.0, 0.0, 1.0, 0.0)
    yaw = t(math.pi / 2, 0.0, 0.0, 0.0)
    vx, vy = t(0.0, 10.0, 0.0, 0.0), t(8.0, 0.0, 0.0, 0.0)
    active = torch.tensor([[True, True, False, True]])
    rows = nearest_vehicles_features(*car, x, y, yaw, vx, vy, active, 5)
    expected = torch.tensor(
        [
            [1.0, 0.0, 5.0, -10.0, -10.0, 0.0, -1.0],  # 5 m to the left, crossing from left to right
            [1.0, 20.0, 0.0, -2.0, 0.0, 1.0, 0.0],  # 20 m ahead, 2 m/s slower
            [1.0, 0.0, -100.0, -10.0, 0.0, 0.0, -1.0],  # 100 m to the right at rest: closing at 10 m/s
            [0.0] * 7,  # the inactive vehicle
            [0.0] * 7,  # four vehicle slots for five rows: padding
        ]
    )
    expected[:, 1:3] /= 100.0
    expected[:, 3:5] /= 30.0
    torch.testing.assert_close(rows[0], expected, atol=1e-6, rtol=0)


def test_occupancy_grid_cells_of_a_box_ahead():
    box = (t(5.0), t(0.0), t(0.0), t(4.0), t(2.0), torch.tensor([[True]]))
    grid = occupancy_grid(ZERO, ZERO, ZERO, *box, rows=64, cols=32, cell_m=1.0, ahead_m=32.0, box_radius_m=2.3)
    assert grid.shape == (1, 64, 32)
    # x in [3, 7] ahead: cell centres 6.5 ... 3.5 m ahead = rows 25 ... 28; y in [-1, 1]: columns 15, 16
    expected = torch.zeros(64, 32)
    expected[25:29, 15:17] = 1.0
    torch.testing.assert_close(grid[0], expected)
    # the same scene turned by 90 degrees, and a box beside the car: the grid turns with the car
    turned = occupancy_grid(
        ZERO,
        ZERO,
        torch.tensor([math.pi / 2]),
        t(0.0),
        t(5.0),
        t(math.pi / 2),
        t(4.0),
        t(2.0),
        box[-1],
        64,
        32,
        1.0,
        32.0,
        2.3,
    )
    torch.testing.assert_close(turned[0], expected)
    left = occupancy_grid(ZERO, ZERO, ZERO, t(0.0), t(10.0), t(0.0), t(2.0), t(2.0), box[-1], 8, 32, 1.0, 4.0, 1.5)
    assert left[0].nonzero().tolist() == [[r, c] for r in (3, 4) for c in (5, 6)]  # y 9.5 and 10.5 m left
    absent = occupancy_grid(ZERO, ZERO, ZERO, *box[:-1], ~box[-1], 64, 32, 1.0, 32.0, 2.3)
    assert absent.sum() == 0


def _grid_by_every_cell(x, y, yaw, bx, by, byaw, length, width, active, rows, cols, cell, ahead):
    """The occupancy grid by testing every cell centre against every box (the reference)."""
    forward = ahead - (torch.arange(rows) + 0.5) * cell
    left = (0.5 * cols - torch.arange(cols) - 0.5) * cell
    f, lt = forward[:, None].expand(rows, cols).reshape(1, -1), left[None, :].expand(rows, cols).reshape(1, -1)
    c, s = torch.cos(yaw)[:, None], torch.sin(yaw)[:, None]
    px, py = x[:, None] + c * f - s * lt, y[:, None] + s * f + c * lt
    dx, dy = px[:, :, None] - bx[:, None, :], py[:, :, None] - by[:, None, :]
    bc, bs = torch.cos(byaw)[:, None, :], torch.sin(byaw)[:, None, :]
    inside = (
        ((bc * dx + bs * dy).abs() <= 0.5 * length[:, None, :])
        & ((-bs * dx + bc * dy).abs() <= 0.5 * width[:, None, :])
        & active[:, None, :]
    )
    return inside.any(-1).float().view(-1, rows, cols)


def test_occupancy_grid_windows_equal_testing_every_cell():
    """Random scenes: boxes up to 10 x 3 m at any heading, some across the grid's edges, some inactive;
    the windowed grid equals the every-cell reference (cells at 0.5 m and 1 m, cars turned)."""
    g = torch.Generator().manual_seed(0)
    b, k = 32, 12
    x, y, yaw = torch.rand(b, generator=g) * 50, torch.rand(b, generator=g) * 50, torch.rand(b, generator=g) * 6.3
    bx = x[:, None] + (torch.rand(b, k, generator=g) - 0.3) * 60
    by = y[:, None] + (torch.rand(b, k, generator=g) - 0.5) * 30
    byaw = torch.rand(b, k, generator=g) * 6.3
    length, width = 0.4 + torch.rand(b, k, generator=g) * 9.6, 0.4 + torch.rand(b, k, generator=g) * 2.6
    active = torch.rand(b, k, generator=g) < 0.8
    radius = 0.5 * math.hypot(10.0, 3.0)
    for rows, cols, cell, ahead in ((64, 24, 1.0, 48.0), (80, 40, 0.5, 30.0)):
        scene = (x, y, yaw, bx, by, byaw, length, width, active, rows, cols, cell, ahead)
        expected = _grid_by_every_cell(*scene)
        assert expected.sum() > 100
        torch.testing.assert_close(occupancy_grid(*scene, radius), expected)


def test_lane_gaps_speeds_and_times_to_collision():
    # the car in lane 1 (d = 0) of 3 lanes of 3.5 m at s 100 m, 20 m/s, 4 m long
    s = torch.tensor([[130.0, 80.0, 110.0, 60.0]])
    speed = torch.tensor([[15.0, 25.0, 25.0, 20.0]])
    traffic = place_vehicles(
        s, torch.tensor([[1, 1, 0, 0]]), speed, n_lanes=3, lane_width_m=3.5, length_m=4.0, width_m=2.0
    )
    traffic.d_m[0, 3] = -1.75  # on the line between lanes 0 and 1: its body overlaps both
    car = EgoCar(torch.tensor([100.0]), ZERO, torch.tensor([20.0]), torch.tensor([4.0]), torch.tensor([2.0]))
    road = (torch.tensor([1000.0]), torch.tensor([False]))
    gaps = lane_gaps(traffic, car, 3, 3.5, *road)
    torch.testing.assert_close(gaps.gap_ahead_m[0], torch.tensor([6.0, 26.0, INF]))
    torch.testing.assert_close(gaps.gap_behind_m[0], torch.tensor([36.0, 16.0, INF]))
    torch.testing.assert_close(gaps.speed_ahead_mps[0], torch.tensor([25.0, 15.0, 0.0]))
    torch.testing.assert_close(gaps.speed_behind_mps[0], torch.tensor([20.0, 25.0, 0.0]))
    torch.testing.assert_close(gaps.ttc_ahead_s[0], torch.tensor([INF, 26.0 / 5.0, INF]))
    torch.testing.assert_close(gaps.ttc_behind_s[0], torch.tensor([INF, 16.0 / 5.0, INF]))
    # the vehicle 6 m ahead in lane 0 starts changing into lane 1: it is ahead in both lanes
    traffic.target_lane[0, 2] = 1
    changing = lane_gaps(traffic, car, 3, 3.5, *road)
    torch.testing.assert_close(changing.gap_ahead_m[0], torch.tensor([6.0, 6.0, INF]))
    torch.testing.assert_close(changing.ttc_ahead_s[0], torch.tensor([INF, INF, INF]))


def test_lane_change_occupancy_part_marks_every_nearest_vehicle_in_its_window():
    """``occupancy_grid=[rows, cols]`` appends the grid to the observation and changes nothing before
    it; the cell under every observed nearest vehicle's centre (the ``vehicles`` part, computed apart)
    is occupied."""
    from codriver.envs.factory import make_env
    from codriver.envs.scenarios.sensing import POSITION_SCALE_M

    rows, cols, cell, ahead = 40, 16, 1.0, 30.0  # by default three quarters of the grid lie ahead
    plain = make_env("lane_change", batch_size=16, seed=3)
    gridded = make_env("lane_change", batch_size=16, seed=3, occupancy_grid=[rows, cols])
    layout = gridded.observation_layout()
    assert list(layout)[-1] == "occupancy" and layout["occupancy"].stop - layout["occupancy"].start == rows * cols
    obs, base = gridded.reset()["observation"], plain.reset()["observation"]
    torch.testing.assert_close(obs[:, : base.shape[1]], base)
    grid = obs[:, layout["occupancy"]].view(-1, rows, cols)
    assert set(grid.unique().tolist()) <= {0.0, 1.0}
    near = obs[:, layout["vehicles"]].view(16, -1, 7)
    forward, left = near[..., 1] * POSITION_SCALE_M, near[..., 2] * POSITION_SCALE_M
    row = torch.floor((ahead - forward) / cell).long()
    col = torch.floor((0.5 * cols * cell - left) / cell).long()
    seen = (near[..., 0] > 0) & (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
    assert seen.sum() >= 8  # the check has vehicles to look at
    slot = torch.arange(16)[:, None].expand_as(row)
    assert bool((grid[slot[seen], row[seen], col[seen]] == 1).all())
