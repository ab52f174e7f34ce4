"""PNG plots of runs (matplotlib's Agg canvas directly: no pyplot, no global backend switch)."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure


def mean_curve(curves: Sequence[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean and standard deviation (ddof 1; 0 for a single run) over runs of curves ``(steps [N_i],
    values [N_i])``.

    Each run's finite points are linearly interpolated onto the union of all steps within the
    range every run covers, so every point of the result averages all runs. Returns
    ``(steps [M], mean [M], std [M])``; M = 0 when the runs' step ranges do not overlap.
    """
    finite = [(np.asarray(s, np.float64)[np.isfinite(v)], np.asarray(v, np.float64)[np.isfinite(v)])
              for s, v in curves]
    finite = [(s[np.argsort(s, kind="stable")], v[np.argsort(s, kind="stable")]) for s, v in finite if s.size]
    if not finite:
        empty = np.zeros(0)
        return empty, empty, empty
    lo = max(s[0] for s, _ in finite)
    hi = min(s[-1] for s, _ in finite)
    grid = np.unique(np.concatenate([s for s, _ in finite]))
    grid = grid[(grid >= lo) & (grid <= hi)]
    stacked = np.stack([np.interp(grid, s, v) for s, v in finite])  # [runs, M]
    std = stacked.std(axis=0, ddof=1) if len(finite) > 1 else np.zeros_like(grid)
    return grid, stacked.mean(axis=0), std


def plot_learning_curves(curves: Mapping[str, Sequence[tuple[np.ndarray, np.ndarray]]],
                         path: str | os.PathLike, *, metric: str, xlabel: str = "frames") -> Path:
    """One line per configuration: the mean over its runs (seeds) with a +- 1 std band.

    ``curves``: {configuration label: [(steps, values) per run]}. Writes a PNG at ``path``.
    """
    figure = Figure(figsize=(8.0, 4.8), layout="constrained")
    FigureCanvasAgg(figure)
    ax = figure.add_subplot()
    for label, runs in curves.items():
        steps, mean, std = mean_curve(runs)
        if steps.size == 0:
            continue
        (line,) = ax.plot(steps, mean, label=f"{label} (n={len(runs)})")
        ax.fill_between(steps, mean - std, mean + std, color=line.get_color(), alpha=0.2, linewidth=0)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(metric)
    ax.set_title(f"{metric}: mean ± std over seeds")
    ax.grid(True, alpha=0.3)
    if ax.lines:
        ax.legend(fontsize="small")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=120)
    return path
