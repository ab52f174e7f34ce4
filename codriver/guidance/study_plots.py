"""Figures and the JSON of the gesture study's comparison (``codriver.guidance.study compare --figures``).

- ``comparison.png``: per metric of Table I, every paired situation's guided and manual episode mean
  joined by a line, the modes' means as bars, the paper's values (its own units) in the title;
- ``vehicle.png``: one situation driven in both modes: the path in Frenet coordinates, and speed,
  |lateral acceleration|, |jerk| and the risk at the car over time;
- ``comparison.json``: the per-episode values, outcomes, traces and the paper's Table I.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from codriver.atomic import atomic_write
from codriver.envs.scenarios.multi_lane import OUTCOMES
from codriver.guidance.study import METRICS, PAPER_TABLE_I

MODES = ("guided", "manual")
COLORS = {"guided": "tab:blue", "manual": "tab:orange"}
UNITS = {"jerk": "m/s$^3$", "lateral_acceleration": "m/s$^2$", "risk": "risk field"}


def comparison_figure(guided: dict, manual: dict, *, title: str) -> Figure:
    """One panel per metric: episode means [N] of both modes, pairs joined, the means as bars."""
    figure = Figure(figsize=(4.2 * len(METRICS), 4.2), layout="constrained")
    FigureCanvasAgg(figure)
    figure.suptitle(f"guided vs manual driving, {title}")
    for ax, metric in zip(figure.subplots(1, len(METRICS)), METRICS):
        values = {mode: np.asarray(res[metric], dtype=float) for mode, res in (("guided", guided), ("manual", manual))}
        for i, mode in enumerate(MODES):
            ax.bar(i, values[mode].mean(), width=0.6, color=COLORS[mode], alpha=0.35, label=f"{mode} mean")
        ax.plot([0, 1], np.stack([values["guided"], values["manual"]]), color="0.3", lw=0.6, marker="o", ms=3)
        paper_guided, paper_manual = PAPER_TABLE_I[metric]
        ax.set_title(f"{metric.replace('_', ' ')}\npaper: HL {paper_guided:.4g} / manual {paper_manual:.4g}")
        ax.set_xticks([0, 1], list(MODES))
        ax.set_ylabel(f"episode mean ({UNITS[metric]})")
    return figure


def vehicle_figure(guided_trace: dict, manual_trace: dict, *, title: str) -> Figure:
    """The same situation in both modes (``study.TRACE_FIELDS`` per control step)."""
    figure = Figure(figsize=(11.0, 10.0), layout="constrained")
    FigureCanvasAgg(figure)
    figure.suptitle(f"one situation in both modes, {title}")
    grid = figure.add_gridspec(5, 1, height_ratios=(1.3, 1, 1, 1, 1))
    ax_path = figure.add_subplot(grid[0])
    panels = [("speed_mps", "speed (m/s)"), ("lateral_acceleration", "|a_lat| (m/s$^2$)")]
    panels += [("jerk", "|jerk| (m/s$^3$)"), ("risk", "risk at the car")]
    axes = [figure.add_subplot(grid[1])]
    axes += [figure.add_subplot(grid[i + 1], sharex=axes[0]) for i in range(1, len(panels))]
    for mode, trace in (("guided", guided_trace), ("manual", manual_trace)):
        ax_path.plot(trace["s_m"], trace["d_m"], color=COLORS[mode], label=mode)
        for ax, (field, _) in zip(axes, panels):
            ax.plot(trace["time_s"], trace[field], color=COLORS[mode], lw=1.0, label=mode)
    ax_path.set_xlabel("s along the road (m)")
    ax_path.set_ylabel("d, left of centre (m)")
    ax_path.legend(loc="upper right")
    for ax, (_, label) in zip(axes, panels):
        ax.set_ylabel(label)
    axes[-1].set_xlabel("time (s)")
    return figure


def comparison_record(guided: dict, manual: dict) -> dict:
    """JSON-ready: per-episode metric values, outcome names and traces of both modes, the paper's Table I."""

    def mode_record(res: dict) -> dict:
        record = {m: [float(v) for v in res[m]] for m in METRICS}
        record["outcome"] = [OUTCOMES[int(o)] for o in res["outcome"]]
        record["trace"] = res["trace"]
        return record

    return {
        "guided": mode_record(guided),
        "manual": mode_record(manual),
        "paper_table_i": {m: {"guided": g, "manual": h} for m, (g, h) in PAPER_TABLE_I.items()},
    }


def write_comparison(guided: dict, manual: dict, out_dir, *, title: str) -> list[Path]:
    """``comparison.png``, ``vehicle.png`` and ``comparison.json`` in ``out_dir``; their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "comparison.png", out / "vehicle.png", out / "comparison.json"]
    comparison_figure(guided, manual, title=title).savefig(paths[0], dpi=110)
    vehicle_figure(guided["trace"], manual["trace"], title=title).savefig(paths[1], dpi=110)
    with atomic_write(paths[2]) as f:
        f.write(json.dumps(comparison_record(guided, manual), indent=1).encode())
    return paths
