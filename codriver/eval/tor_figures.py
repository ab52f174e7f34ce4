"""Figures 5.8-5.9 of the take-over thesis for a study's folds: per driver, the positive outcomes (%)
and the mean average speed (km/h), drivers sorted from lowest to highest by the human value, the
fold's model (or check) beside its held-out driver.

As in the thesis (§5.5.1-5.5.2), a driver more than two standard deviations from the drivers' mean is
drawn in red as a potential outlier, with the linear trend line over the sorted drivers for all of
them and, when there is an outlier, for the others.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from codriver.eval.plots import KMH_PER_MPS, save_figure

OUTLIER_SD = 2.0
"""§5.5.1: a driver over two standard deviations from the mean is a potential outlier."""
HUMAN_COLOR, OUTLIER_COLOR, MODEL_COLOR = "tab:gray", "tab:red", "tab:blue"
QUANTITIES = {
    "outcome": ("figure_5_8", "positive outcomes, %", "Figure 5.8: positive outcomes per driver, lowest to highest"),
    "speed": ("figure_5_9", "mean average speed, km/h", "Figure 5.9: mean average speed per driver, lowest to highest"),
}


def driver_values(folds: Sequence[Mapping], quantity: str) -> tuple[list[str], np.ndarray, np.ndarray]:
    """(participant ids, human values [F], model values [F]) of ``folds`` (``FoldComparison.to_dict()``
    rows), sorted by the human value (stable: ties keep the fold order). ``quantity``: ``outcome``
    (positive outcomes in % of the fold's situations) or ``speed`` (mean average speed, km/h)."""
    if quantity == "outcome":
        n = np.array([f["situations"] for f in folds], dtype=np.float64)
        human = 100.0 * np.array([f["human_positive"] for f in folds], dtype=np.float64) / n
        model = 100.0 * np.array([f["model_positive"] for f in folds], dtype=np.float64) / n
    elif quantity == "speed":
        human = KMH_PER_MPS * np.array([f["human_speed_mps"] for f in folds], dtype=np.float64)
        model = KMH_PER_MPS * np.array([f["model_speed_mps"] for f in folds], dtype=np.float64)
    else:
        raise ValueError(f"driver_values: quantity must be one of {sorted(QUANTITIES)}, got {quantity!r}")
    order = np.argsort(human, kind="stable")
    return [folds[i]["participant"] for i in order], human[order], model[order]


def outliers(values: np.ndarray, sd: float = OUTLIER_SD) -> np.ndarray:
    """[F] bool: values more than ``sd`` sample standard deviations from their mean."""
    if values.size < 2:
        return np.zeros(values.shape, dtype=bool)
    return np.abs(values - values.mean()) > sd * values.std(ddof=1)


def driver_figure(folds: Sequence[Mapping], quantity: str, model_label: str = "model") -> Figure:
    """The bar chart of ``quantity`` per driver: the human bar (red for an outlier) and the model's
    beside it, drivers sorted by the human value, with the thesis' trend lines over the human bars."""
    ids, human, model = driver_values(folds, quantity)
    _, ylabel, title = QUANTITIES[quantity]
    outlier = outliers(human)
    figure = Figure(figsize=(max(6.0, 0.6 * len(ids) + 4.0), 4.2), layout="constrained")
    FigureCanvasAgg(figure)
    ax = figure.add_subplot()
    rank = np.arange(len(ids), dtype=np.float64)
    width = 0.4
    colors = [OUTLIER_COLOR if o else HUMAN_COLOR for o in outlier]
    ax.bar(rank - width / 2, human, width, color=colors, gid="human")
    ax.bar(rank + width / 2, model, width, color=MODEL_COLOR, gid="model")
    if len(ids) >= 2:
        ax.plot(rank, np.polyval(np.polyfit(rank, human, 1), rank), color=OUTLIER_COLOR, lw=1, label="trend, all")
    if outlier.any() and (~outlier).sum() >= 2:
        fit = np.polyfit(rank[~outlier], human[~outlier], 1)
        ax.plot(rank, np.polyval(fit, rank), color=MODEL_COLOR, lw=1, ls="--", label="trend, without outliers")
    ax.set_xticks(rank, ids, rotation=45 if len(ids) > 8 else 0)
    ax.set_xlabel("driver (sorted by the human value)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, axis="y", alpha=0.3)
    handles = [Patch(color=HUMAN_COLOR, label="human")]
    if outlier.any():
        handles.append(Patch(color=OUTLIER_COLOR, label=f"human, > {OUTLIER_SD:g} SD from the mean"))
    handles += [Patch(color=MODEL_COLOR, label=model_label), *ax.lines]
    ax.legend(handles=handles, fontsize="small", loc="upper left", bbox_to_anchor=(1.0, 1.0))
    return figure


def write_driver_figures(
    folds: Sequence[Mapping], out_dir: str | os.PathLike, name: str, model_label: str | None = None
) -> list[Path]:
    """``<out_dir>/figure_5_8_<name>.png`` and ``figure_5_9_<name>.png`` of ``folds``."""
    if not folds:
        raise ValueError(f"write_driver_figures: no folds for {name!r}")
    label = name if model_label is None else model_label
    return [
        save_figure(driver_figure(folds, quantity, label), Path(out_dir) / f"{stem}_{name}.png")
        for quantity, (stem, _, _) in QUANTITIES.items()
    ]
