"""The gesture study's figures and JSON draw and hold exactly the comparison's values."""

from __future__ import annotations

import json

import numpy as np
import torch

from codriver.envs.scenarios.multi_lane import OUTCOMES
from codriver.guidance.study import METRICS, TRACE_FIELDS, run_mode
from codriver.guidance.study_plots import comparison_figure, vehicle_figure, write_comparison


def fake_mode(offset: float) -> dict:
    res = {m: torch.tensor([1.0, 2.0, 4.0]) + offset for m in METRICS}
    res["outcome"] = torch.tensor([OUTCOMES.index("time_limit")] * 3)
    res["trace"] = {name: [0.05 * (i + 1) + offset for i in range(4)] for name in TRACE_FIELDS}
    return res


def test_comparison_bars_are_the_mode_means_and_the_lines_join_each_pair():
    guided, manual = fake_mode(0.0), fake_mode(1.0)
    figure = comparison_figure(guided, manual, title="t")
    for ax in figure.axes:
        heights = [patch.get_height() for patch in ax.patches]
        np.testing.assert_allclose(heights, [7.0 / 3.0, 10.0 / 3.0])
        pairs = [line.get_ydata() for line in ax.get_lines()]
        np.testing.assert_allclose(pairs, [[1.0, 2.0], [2.0, 3.0], [4.0, 5.0]])


def test_vehicle_figure_plots_each_trace_over_time():
    guided, manual = fake_mode(0.0), fake_mode(10.0)
    figure = vehicle_figure(guided["trace"], manual["trace"], title="t")
    path_ax, speed_ax = figure.axes[0], figure.axes[1]
    np.testing.assert_allclose(path_ax.get_lines()[1].get_xdata(), manual["trace"]["s_m"])
    np.testing.assert_allclose(speed_ax.get_lines()[0].get_ydata(), guided["trace"]["speed_mps"])


def test_write_comparison_files_and_json(tmp_path):
    paths = write_comparison(fake_mode(0.0), fake_mode(1.0), tmp_path, title="t")
    assert [p.name for p in paths] == ["comparison.png", "vehicle.png", "comparison.json"]
    assert all(p.stat().st_size > 0 for p in paths)
    record = json.loads(paths[2].read_text())
    assert record["manual"]["jerk"] == [2.0, 3.0, 5.0]
    assert record["guided"]["outcome"] == ["time_limit"] * 3
    assert record["paper_table_i"]["jerk"] == {"guided": 15.8949, "manual": 19.9156}


def test_run_mode_trace_follows_slot_zero_until_its_episode_ends():
    res = run_mode("manual", "test1", 2, 3, 1.0, None, road_length_m=[300.0, 350.0], road_bank_size=2)
    trace = res["trace"]
    assert set(trace) == set(TRACE_FIELDS)
    n = len(trace["time_s"])
    assert n == 18  # 20 steps of 0.05 s; jerk needs two previous velocities
    np.testing.assert_allclose(np.diff(trace["time_s"]), 0.05, rtol=1e-6)
    assert all(b >= a for a, b in zip(trace["s_m"], trace["s_m"][1:]))
