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
    finite = [(np.asarray(s, np.float64)[np.isfinite(v)], np.asarray(v, np.float64)[np.isfinite(v)]) for s, v in curves]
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


def plot_learning_curves(
    curves: Mapping[str, Sequence[tuple[np.ndarray, np.ndarray]]],
    path: str | os.PathLike,
    *,
    metric: str,
    xlabel: str = "frames",
) -> Path:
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
    return save_figure(figure, path, dpi=120)


KMH_PER_MPS = 3.6
"""Speeds are shown in km/h in every figure (the env and its logs keep m/s)."""
SPEED_LABEL = "speed, km/h"
MOVED_KMH = 1.0
"""Below this top speed a car counts as not having moved: no speed colour scale is drawn."""


def path_distance_m(xy: np.ndarray) -> np.ndarray:
    """[T] m: distance driven along a path ``xy`` [T, 2] (0 at its first point)."""
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])


def draw_road(ax, road_xy: np.ndarray, closed: bool) -> None:
    """Centre line (dashed) and edges of one road [3, P, 2] m (non-finite padding dropped)."""
    for k, line in enumerate(road_xy):
        line = line[np.isfinite(line).all(-1)]
        if closed and len(line):
            line = np.concatenate([line, line[:1]])
        ax.plot(
            line[:, 0],
            line[:, 1],
            color="0.6" if k == 0 else "0.3",
            lw=0.5 if k == 0 else 0.8,
            ls="--" if k == 0 else "-",
        )


def _episode_label(meta: Mapping[str, float] | None, index: int) -> str:
    if meta is not None and meta.get("laps", 0) >= 1 and np.isfinite(meta.get("lap_time_s", np.nan)):
        return f"episode {index}: lap {meta['lap_time_s']:.2f} s"
    return f"episode {index}" + ("" if meta is None else ": no lap")


def episodes_figure(
    roads_xy: Sequence[np.ndarray],
    trajectories_xy: np.ndarray,
    speed_mps: np.ndarray,
    valid: np.ndarray,
    road_index: Sequence[int],
    *,
    title: str,
    road_names: Sequence[str] | None = None,
    closed_roads: bool = True,
    episode_metadata: Sequence[Mapping[str, float]] | None = None,
    max_roads: int = 8,
) -> Figure:
    """One row per circuit driven: the road with every car's path coloured by speed (left) and
    the speed over the distance driven (right); speeds in km/h, one colour scale from 0 to the top
    speed of all episodes (none, and a note, when no car moved).

    ``roads_xy``: per road of the bank [3, P, 2] m (centre line, left, right edge);
    ``trajectories_xy`` [N, T, 2] m, ``speed_mps`` [N, T], ``valid`` [N, T] bool (the steps to
    draw), ``road_index`` [N]: each episode's road; ``episode_metadata``: N mappings with ``laps``
    and ``lap_time_s`` for the legend. At most ``max_roads`` circuits (the first driven) are drawn.
    """
    from matplotlib.cm import ScalarMappable
    from matplotlib.collections import LineCollection
    from matplotlib.colors import Normalize

    valid = np.asarray(valid, bool)
    road_index = np.asarray(road_index, np.int64)
    speed_kmh = np.asarray(speed_mps, np.float64) * KMH_PER_MPS
    trajectories_xy = np.asarray(trajectories_xy, np.float64)
    if (
        trajectories_xy.shape[:2] != valid.shape
        or speed_kmh.shape != valid.shape
        or road_index.shape != valid.shape[:1]
    ):
        raise ValueError(
            f"episodes_figure: trajectories_xy {trajectories_xy.shape}, speed_mps {speed_kmh.shape}, "
            f"valid {valid.shape} and road_index {road_index.shape} disagree ([N, T, 2], [N, T], [N])"
        )
    names = road_names if road_names is not None else [f"road {r}" for r in range(len(roads_xy))]
    driven = list(dict.fromkeys(road_index.tolist()))[:max_roads]
    top_kmh = float(speed_kmh[valid].max()) if valid.any() else 0.0
    norm = Normalize(0.0, top_kmh) if top_kmh >= MOVED_KMH else None

    figure = Figure(figsize=(12.0, 4.6 * len(driven) + 0.6), layout="constrained")
    FigureCanvasAgg(figure)
    figure.suptitle(title)
    axes = figure.subplots(len(driven), 2, squeeze=False, gridspec_kw={"width_ratios": (1.15, 1.0)})
    for (ax_map, ax_speed), road in zip(axes, driven):
        draw_road(ax_map, roads_xy[road], closed_roads)
        episodes = np.flatnonzero(road_index == road)
        for i in episodes:
            xy, speed = trajectories_xy[i][valid[i]], speed_kmh[i][valid[i]]
            if not len(xy):
                continue
            label = _episode_label(None if episode_metadata is None else episode_metadata[i], int(i))
            if norm is not None and len(xy) >= 2:
                lines = LineCollection(np.stack([xy[:-1], xy[1:]], 1), cmap="viridis", norm=norm, linewidths=2.0)
                lines.set_array(speed[:-1])
                ax_map.add_collection(lines)
            ax_map.plot(*xy[0], "o", color="red", ms=5)
            ax_speed.plot(path_distance_m(xy), speed, lw=1.0, label=label)
        if norm is None:
            ax_map.text(
                0.5,
                0.5,
                f"no car moved (top speed {top_kmh:.1f} km/h)",
                transform=ax_map.transAxes,
                ha="center",
                va="center",
                bbox={"facecolor": "white", "alpha": 0.8},
            )
        ax_map.set(
            title=f"{names[road]}: {len(episodes)} episode{'s' * (len(episodes) != 1)}, start = red dot",
            xlabel="x, m",
            ylabel="y, m",
            aspect="equal",
        )
        ax_speed.set(title=f"{names[road]}: speed along the path", xlabel="distance driven, m", ylabel=SPEED_LABEL)
        ax_speed.set_ylim(bottom=0.0)
        ax_speed.grid(True, alpha=0.3)
        if 0 < len(episodes) <= 10:
            ax_speed.legend(fontsize="small")
    if norm is not None:
        figure.colorbar(
            ScalarMappable(norm=norm, cmap="viridis"), ax=axes[:, 0].tolist(), label=SPEED_LABEL, shrink=0.8
        )
    return figure


def save_figure(figure: Figure, path: str | os.PathLike, dpi: int = 110) -> Path:
    """Write ``figure`` as a PNG at ``path`` (parent directories created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=dpi)
    return path
