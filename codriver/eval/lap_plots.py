"""The lap-analysis figure (``codriver.eval.lap_analysis``): one PNG per analysed lap."""

from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from codriver.eval.lap_analysis import LapAnalysis, centre_distance_m, gravity_units
from codriver.eval.plots import KMH_PER_MPS, SPEED_LABEL, draw_road


def lap_analysis_figure(analysis: LapAnalysis, road_xy: np.ndarray, *, title: str) -> Figure:
    """Left, over the distance along the centre line: speed against the reference profile (and the
    racing line's), the time delta to the reference with the sector times, steering, pedals.
    Right: the driven line on the track map coloured by speed against the racing line, and the
    g-g diagram with the friction circle at standstill and at the lap's top speed.
    ``road_xy`` [3, P, 2] m: centre line, left and right edges."""
    from matplotlib.collections import LineCollection
    from matplotlib.colors import Normalize

    trace, ref = analysis.trace, analysis.reference
    s = trace.distance_m
    speed_kmh = trace.speed_mps * KMH_PER_MPS
    figure = Figure(figsize=(16.0, 11.0), layout="constrained")
    FigureCanvasAgg(figure)
    figure.suptitle(title)
    grid = figure.add_gridspec(5, 2, width_ratios=(1.35, 1.0), height_ratios=(1.4, 1.1, 0.7, 0.7, 0.1))
    ax_speed = figure.add_subplot(grid[0, 0])
    ax_delta = figure.add_subplot(grid[1, 0], sharex=ax_speed)
    ax_steer = figure.add_subplot(grid[2, 0], sharex=ax_speed)
    ax_pedal = figure.add_subplot(grid[3, 0], sharex=ax_speed)
    ax_map = figure.add_subplot(grid[0:2, 1])
    ax_gg = figure.add_subplot(grid[2:5, 1])

    references = [ref] + ([] if analysis.racing_line is None else [analysis.racing_line])
    top_kmh = float(max(speed_kmh.max(initial=0.0), *(r.speed_mps.max() * KMH_PER_MPS for r in references)))
    ax_speed.plot(ref.s_m, ref.speed_mps * KMH_PER_MPS, color="0.4", lw=1.0, label="reference (centre line)")
    if analysis.racing_line is not None:
        racing = analysis.racing_line
        racing_s = centre_distance_m(ref, racing.x_m, racing.y_m)
        order = np.argsort(racing_s)
        ax_speed.plot(
            racing_s[order],
            racing.speed_mps[order] * KMH_PER_MPS,
            color="tab:red",
            lw=0.8,
            ls="--",
            label=f"racing line ({racing.lap_time_s:.2f} s)",
        )
    ax_speed.plot(s, speed_kmh, color="tab:blue", lw=1.2, label="driven")
    ax_speed.set(ylabel=SPEED_LABEL, ylim=(0.0, 1.05 * top_kmh))
    lap = f"lap {analysis.lap_time_s:.2f} s" if np.isfinite(analysis.lap_time_s) else f"no lap ({s.max():.0f} m)"
    ax_speed.set_title(f"speed: {lap}, reference {ref.lap_time_s:.2f} s")
    ax_speed.legend(fontsize="small", loc="lower right")

    ax_delta.plot(s, analysis.time_delta_s, color="tab:purple", lw=1.2)
    ax_delta.axhline(0.0, color="0.5", lw=0.6)
    ax_delta.set(ylabel="time delta, s", title="time delta to the reference (positive: behind)")
    bounds = np.linspace(0.0, ref.length_m, len(analysis.sector_times_s) + 1)
    for k, (t, t_ref) in enumerate(zip(analysis.sector_times_s, analysis.reference_sector_times_s)):
        for ax in (ax_speed, ax_delta, ax_steer, ax_pedal):
            ax.axvline(bounds[k + 1], color="0.7", lw=0.6, ls=":")
        label = f"S{k + 1}: {t:.2f} s (+{t - t_ref:.2f})" if np.isfinite(t) else f"S{k + 1}: -"
        ax_delta.text(
            0.5 * (bounds[k] + bounds[k + 1]),
            0.95,
            label,
            transform=ax_delta.get_xaxis_transform(),
            ha="center",
            va="top",
            fontsize="small",
        )

    ax_steer.plot(s, trace.steer, color="tab:green", lw=0.9)
    ax_steer.set(ylabel="steer", ylim=(-1.05, 1.05), title="steering command (positive left)")
    ax_pedal.plot(s, trace.throttle, color="tab:olive", lw=0.9, label="throttle")
    ax_pedal.plot(s, trace.brake, color="tab:red", lw=0.9, label="brake")
    ax_pedal.set(ylabel="pedal", ylim=(-0.05, 1.05), xlabel="distance along the centre line, m", title="pedals")
    ax_pedal.legend(fontsize="small", loc="upper right")
    for ax in (ax_speed, ax_delta, ax_steer, ax_pedal):
        ax.grid(True, alpha=0.3)
    ax_speed.set_xlim(0.0, max(ref.length_m, float(s.max(initial=0.0))))

    draw_road(ax_map, road_xy, closed=True)
    if analysis.racing_line is not None:
        ax_map.plot(
            analysis.racing_line.x_m, analysis.racing_line.y_m, color="tab:red", lw=0.7, ls="--", label="racing line"
        )
    norm = Normalize(0.0, top_kmh)
    xy = np.stack([trace.x_m, trace.y_m], -1)
    if len(xy) >= 2:
        lines = LineCollection(np.stack([xy[:-1], xy[1:]], 1), cmap="viridis", norm=norm, linewidths=2.2)
        lines.set_array(speed_kmh[:-1])
        ax_map.add_collection(lines)
        figure.colorbar(lines, ax=ax_map, label=SPEED_LABEL, shrink=0.8)
    ax_map.plot(ref.x_m[0], ref.y_m[0], "o", color="red", ms=5, label="start line")
    ax_map.set(aspect="equal", xlabel="x, m", ylabel="y, m", title="driven line coloured by speed")
    ax_map.legend(fontsize="small", loc="best")

    long_g, lat_g = gravity_units(analysis.long_accel_mps2), gravity_units(analysis.lat_accel_mps2)
    points = ax_gg.scatter(lat_g, long_g, c=speed_kmh, cmap="viridis", norm=norm, s=4)
    angle = np.linspace(0.0, 2.0 * np.pi, 181)
    v_top = float(trace.speed_mps.max(initial=0.0))
    for radius, style, label in (
        (analysis.grip_limit_mps2.min(initial=np.inf), "-", "friction circle, standing"),
        (analysis.grip_limit_mps2.max(initial=0.0), "--", f"at {v_top * KMH_PER_MPS:.0f} km/h (downforce)"),
    ):
        if np.isfinite(radius):
            r_g = gravity_units(radius)
            ax_gg.plot(r_g * np.cos(angle), r_g * np.sin(angle), color="0.3", lw=0.8, ls=style, label=label)
    grip = analysis.mean_grip_used
    ax_gg.set(
        aspect="equal",
        xlabel="lateral acceleration, g (positive left)",
        ylabel="longitudinal acceleration, g",
        title=f"g-g diagram: mean grip used {grip:.2f}",
    )
    ax_gg.axhline(0.0, color="0.7", lw=0.5)
    ax_gg.axvline(0.0, color="0.7", lw=0.5)
    ax_gg.legend(fontsize="small", loc="lower right")
    figure.colorbar(points, ax=ax_gg, label=SPEED_LABEL, shrink=0.8)
    return figure
