"""codriver-bench env and gpu: tiny runs through the dispatcher report consistent figures (the
interleaved ratio is the median of the per-round ratios of the reported slices), and the memory
per env slot is what the state's tensors hold."""

import json
import statistics

import pytest

from codriver.bench.cli import main as bench_main
from codriver.bench.memory import measure
from codriver.envs import make_env
from codriver.envs.traffic.state import TRAFFIC_FIELDS

TINY = ["--batch-sizes", "2", "--rounds", "3", "--slice-seconds", "0.02", "--threads", "1", "--no-compile"]


def _run(tmp_path, argv):
    out = tmp_path / "bench.json"
    bench_main([*argv, "--json", str(out)])
    return json.loads(out.read_text())


def test_env_bench_without_peer_reports_every_slice(tmp_path):
    argv = ["env", "--scenario", "lane_change", "--traffic-vehicles", "6", *TINY, "--no-peer", "--memory-batch", "16"]
    report = _run(tmp_path, argv)
    case = report["eager_2"]
    assert len(case["ours"]["slice_rates"]) == len(case["ours"]["slice_foreign_cores"]) == 3
    assert report["sps_eager_2"] == pytest.approx(statistics.median(case["ours"]["slice_rates"]), abs=0.06)
    assert all(f >= 0 for f in case["ours"]["slice_foreign_cores"])
    assert "ratio_eager_2" not in report and "peer_sps" not in report
    memory = report["memory"]
    assert memory["batch"] == 16 and memory["scenario"] == "lane_change"
    assert memory["peak_rss_mib"] >= memory["rss_before_env_mib"] > 0 and memory["peak_bytes_per_slot"] >= 0


def test_env_bench_with_the_occupancy_grid_steps_and_stores_it(tmp_path):
    """``--occupancy-grid 8,4``: the benchmarked env observes the grid, and each slot's state holds its
    8 x 4 float32 cells more than without it."""
    argv = ["env", "--scenario", "lane_change", "--traffic-vehicles", "6", *TINY, "--no-peer", "--memory-batch", "0"]
    report = _run(tmp_path, [*argv, "--occupancy-grid", "8,4"])
    assert "8 x 4 occupancy grid" in report["scenario"] and report["sps_eager_2"] > 0
    plain, gridded = measure("lane_change", 2), measure("lane_change", 2, occupancy_grid=[8, 4])
    extra = gridded["state_bytes_per_slot"] - plain["state_bytes_per_slot"]
    assert extra == 8 * 4 * 4
    with pytest.raises(ValueError, match="--occupancy-grid: only the traffic scenarios"):
        bench_main(["env", "--scenario", "race", *TINY, "--no-peer", "--occupancy-grid", "8,4"])
    with pytest.raises(ValueError, match=r"--occupancy-grid must be ROWS,COLS \(two integers\), got '8x4'"):
        bench_main(["env", "--scenario", "lane_change", *TINY, "--no-peer", "--occupancy-grid", "8x4"])


def test_env_bench_ratio_is_the_median_of_per_round_ratios(tmp_path):
    pytest.importorskip("highway_env", reason="highway-env is the [bench] extra: pip install codriver[bench]")
    report = _run(tmp_path, ["env", "--scenario", "race", *TINY, "--memory-batch", "0"])
    case = report["eager_2"]
    ours, peer = case["ours"]["slice_rates"], case["peer"]["slice_rates"]
    assert len(ours) == len(peer) == 3
    expected = statistics.median(o / p for o, p in zip(ours, peer))
    assert report["ratio_eager_2"] == pytest.approx(expected, rel=0.02, abs=0.06)
    assert report["peer"] == "racetrack-v0" and report["peer_sps"] in peer
    assert "memory" not in report


@pytest.mark.parametrize("scenario", ["race", "lane_change"])
def test_state_bytes_per_slot_do_not_depend_on_the_batch(scenario):
    small, large = measure(scenario, 2), measure(scenario, 6)
    assert small["state_bytes_per_slot"] == large["state_bytes_per_slot"] > 0


def test_each_traffic_vehicle_adds_its_fields_bytes_to_a_slot():
    five = measure("lane_change", 2, traffic={"max_vehicles": 5})
    six = measure("lane_change", 2, traffic={"max_vehicles": 6})
    # one more vehicle: every TrafficState field gains one element; the observation holds a fixed
    # number of nearest vehicles, so it does not grow
    traffic = make_env("lane_change", preset=None, traffic={"max_vehicles": 5}).task_state.traffic
    per_vehicle = sum(getattr(traffic, name).element_size() for name in TRAFFIC_FIELDS)
    assert six["state_bytes_per_slot"] - five["state_bytes_per_slot"] == per_vehicle


def test_gpu_bench_plumbing_on_cpu(tmp_path):
    sb3 = pytest.importorskip("stable_baselines3", reason="stable-baselines3 is the [bench] extra")
    assert sb3
    report = _run(
        tmp_path,
        ["gpu", "--device", "cpu", "--scenarios", "race", *TINY[:6], "--threads", "1", "--no-compile"]
        + ["--memory-batch", "4", "--ppo-num-envs", "4", "--ppo-steps", "8", "--ppo-rounds", "1"]
        + ["network.precision=bfloat16"],
    )
    assert report["device"] == "cpu"
    env = report["env"]["race"]
    assert env["device"] == "cpu" and env["sps_eager_2"] > 0 and env["memory"]["batch"] == 4
    assert ("ratio_eager_2" in env) != ("peer" in report["skipped"])
    case = report["ppo"]["cases"]["4"]
    assert case["frames_per_iteration"] == 32 and case["codriver"]["fps"] > 0
    assert case["network"]["precision"] == "bfloat16"  # the overrides reach the PPO benchmark
