"""Figures 5.8-5.9: the bars read back from the Axes equal the hand-sorted per-driver values."""

import numpy as np
import pytest

from codriver.eval.tor_figures import driver_figure, outliers, write_driver_figures


def fold(participant, situations, model_positive, human_positive, model_speed_mps, human_speed_mps):
    return {
        "participant": participant,
        "situations": situations,
        "model_positive": model_positive,
        "human_positive": human_positive,
        "model_speed_mps": model_speed_mps,
        "human_speed_mps": human_speed_mps,
    }


FOLDS = [
    fold("P01", 10, 6, 7, 30.0, 31.0),
    fold("P02", 20, 4, 2, 20.0, 22.0),
    fold("P03", 5, 3, 4, 35.0, 33.0),
    fold("P04", 10, 5, 5, 25.0, 29.0),
]


def bars(figure, gid):
    ax = figure.axes[0]
    patches = sorted((p for p in ax.patches if p.get_gid() == gid), key=lambda p: p.get_x())
    return [p.get_height() for p in patches], patches


def test_outcome_bars_are_sorted_by_the_human_rate():
    figure = driver_figure(FOLDS, "outcome")
    human, _ = bars(figure, "human")
    model, _ = bars(figure, "model")
    # human positive %: P01 70, P02 10, P03 80, P04 50 -> P02, P04, P01, P03
    np.testing.assert_allclose(human, [10.0, 50.0, 70.0, 80.0])
    np.testing.assert_allclose(model, [20.0, 50.0, 60.0, 60.0])
    labels = [t.get_text() for t in figure.axes[0].get_xticklabels()]
    assert labels == ["P02", "P04", "P01", "P03"]


def test_speed_bars_are_km_per_h_sorted_and_the_outlier_is_red():
    folds = [fold(f"P{k:02d}", 10, 5, 5, 30.0, 30.0 + 0.1 * k) for k in range(1, 12)]
    folds.append(fold("P12", 10, 5, 5, 25.0, 10.0))  # 20 m/s below the others: > 2 SD from the mean
    figure = driver_figure(folds, "speed")
    human, patches = bars(figure, "human")
    expected = 3.6 * np.array([10.0] + [30.0 + 0.1 * k for k in range(1, 12)])
    np.testing.assert_allclose(human, expected)
    np.testing.assert_allclose(bars(figure, "model")[0], 3.6 * np.array([25.0] + [30.0] * 11))
    red = [p.get_facecolor() for p in patches]
    assert red[0] != red[1] and len(set(red[1:])) == 1
    assert len(figure.axes[0].lines) == 2  # the trend line of all drivers and of all but the outlier


def test_outliers_by_two_sample_standard_deviations():
    values = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 9.0])
    # mean 1.8, sample sd sqrt(57.6 / 9) = 2.53: 9 is 7.2 away (> 5.06), the ones 0.8
    assert outliers(values).tolist() == [False] * 9 + [True]
    assert not outliers(np.array([1.0, 2.0, 3.0])).any()


def test_write_driver_figures_writes_both_pngs(tmp_path):
    paths = write_driver_figures(FOLDS, tmp_path, "models", "model")
    assert [p.name for p in paths] == ["figure_5_8_models.png", "figure_5_9_models.png"]
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in paths)
    with pytest.raises(ValueError, match="quantity must be one of"):
        driver_figure(FOLDS, "reaction")
