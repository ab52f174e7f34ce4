"""Lap analyses (``codriver.eval.lap_analysis``) as a Foxglove file and the layout that shows it.

``lap_analysis.mcap``, on the same timeline as the evaluation's ``episodes.mcap`` (each analysed
episode at its own start time), holds:

====================  ========================  =================================================
topic                 schema                    content
====================  ========================  =================================================
/analysis/lap         codriver.LapSample (JSON) every step: distance, time delta, speeds, g-g,
                                                grip used, steer and pedals
/analysis/lines       foxglove.SceneUpdate      at episode start: track edges, racing line, the
                                                driven line coloured by speed (per-point colours)
/analysis/sectors     codriver.LapSectors       at episode end: sector times against the reference
====================  ========================  =================================================

``lap_analysis.layout.json`` is a Foxglove layout (import it with Layouts > Import): Plot panels
of speed and reference speed, time delta, steering and pedals over ``distance_m`` (x axis
``custom``), the g-g trace (longitudinal over lateral), and a 3D panel of ``/analysis/lines``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.colors import Normalize
from mcap.writer import CompressionType, Writer

from codriver.atomic import atomic_write
from codriver.eval.lap_analysis import LapAnalysis, gravity_units
from codriver.logger import foxglove_schemas as fg

LAP_TOPIC, LINES_TOPIC, SECTORS_TOPIC = "/analysis/lap", "/analysis/lines", "/analysis/sectors"
SAMPLE_FIELDS = {
    "episode": "integer",
    "step": "integer",
    "distance_m": "number",
    "time_s": "number",
    "time_delta_s": "number",
    "speed_kmh": "number",
    "reference_speed_kmh": "number",
    "racing_line_speed_kmh": "number",
    "long_accel_g": "number",
    "lat_accel_g": "number",
    "grip_used": "number",
    "steer": "number",
    "throttle": "number",
    "brake": "number",
}
"""Fields of a ``codriver.LapSample`` (a NaN, e.g. the acceleration of a one-step lap, is null)."""
LAP_SAMPLE_SCHEMA = json.dumps(
    {
        "title": "codriver.LapSample",
        "type": "object",
        "properties": {name: {"type": [kind, "null"]} for name, kind in SAMPLE_FIELDS.items()},
        "required": list(SAMPLE_FIELDS),
    }
).encode()
LAP_SECTORS_SCHEMA = json.dumps(
    {
        "title": "codriver.LapSectors",
        "type": "object",
        "properties": {
            "episode": {"type": "integer"},
            "name": {"type": "string"},
            "lap_time_s": {"type": ["number", "null"]},
            "reference_lap_time_s": {"type": "number"},
            "sectors": {
                "type": "array",
                "items": {
                    "type": "object",
                    "properties": {
                        "sector": {"type": "integer"},
                        "time_s": {"type": ["number", "null"]},
                        "reference_s": {"type": "number"},
                        "loss_s": {"type": ["number", "null"]},
                    },
                },
            },
        },
        "required": ["episode", "name", "lap_time_s", "reference_lap_time_s", "sectors"],
    }
).encode()
RACING_LINE_RGBA = (1.0, 0.2, 0.2, 1.0)


def _finite(x) -> float | None:
    x = float(x)
    return x if np.isfinite(x) else None


def lap_samples(analysis: LapAnalysis, episode: int) -> list[dict]:
    """The ``codriver.LapSample`` messages of one analysis, one per step."""
    trace = analysis.trace
    kmh = 3.6
    columns = {
        "distance_m": trace.distance_m,
        "time_s": trace.time_s,
        "time_delta_s": analysis.time_delta_s,
        "speed_kmh": trace.speed_mps * kmh,
        "reference_speed_kmh": analysis.reference_speed_mps * kmh,
        "racing_line_speed_kmh": (
            np.full(len(trace.time_s), np.nan)
            if analysis.racing_line_speed_mps is None
            else analysis.racing_line_speed_mps * kmh
        ),
        "long_accel_g": gravity_units(analysis.long_accel_mps2),
        "lat_accel_g": gravity_units(analysis.lat_accel_mps2),
        "grip_used": analysis.grip_used,
        "steer": trace.steer,
        "throttle": trace.throttle,
        "brake": trace.brake,
    }
    return [
        {"episode": episode, "step": k, **{name: _finite(values[k]) for name, values in columns.items()}}
        for k in range(len(trace.time_s))
    ]


def _speed_coloured_line(analysis: LapAnalysis) -> dict:
    trace = analysis.trace
    top = max(float(trace.speed_mps.max(initial=0.0)), float(analysis.reference.speed_mps.max()))
    rgba = colormaps["viridis"](Normalize(0.0, top)(trace.speed_mps))
    line = fg.line(np.stack([trace.x_m, trace.y_m], -1), z=0.1, thickness_m=0.8, rgba=(1.0, 1.0, 1.0, 1.0))
    line["colors"] = [fg.color(c) for c in rgba]
    return line


def _lines(analysis: LapAnalysis, road_xy: np.ndarray) -> list[dict]:
    lines = [
        fg.line(
            points[np.isfinite(points).all(-1)], z=0.0, thickness_m=0.1 if i == 0 else 0.3, rgba=(1, 1, 1, 1), loop=True
        )
        for i, points in enumerate(np.asarray(road_xy, np.float64))
    ]
    if analysis.racing_line is not None:
        racing = np.stack([analysis.racing_line.x_m, analysis.racing_line.y_m], -1)
        lines.append(fg.line(racing, z=0.05, thickness_m=0.3, rgba=RACING_LINE_RGBA, loop=True))
    if len(analysis.trace.time_s) >= 2:
        lines.append(_speed_coloured_line(analysis))
    return lines


def write_lap_panels(
    path: str | os.PathLike,
    analyses: Sequence[LapAnalysis],
    roads_xy: Sequence[np.ndarray],
    episodes: Sequence[int],
    start_times_ns: Sequence[int],
) -> tuple[Path, Path]:
    """Write ``path`` (``lap_analysis.mcap``) and the layout beside it (``<stem>.layout.json``).
    ``roads_xy``: per analysis its road [3, P, 2] m; ``episodes``: its episode index;
    ``start_times_ns``: the log time of its first step. Returns both paths."""
    if not len(analyses) == len(roads_xy) == len(episodes) == len(start_times_ns):
        raise ValueError(
            f"write_lap_panels: {len(analyses)} analyses, {len(roads_xy)} roads, {len(episodes)} episodes and "
            f"{len(start_times_ns)} start times must agree"
        )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path) as f:
        writer = Writer(f, compression=CompressionType.ZSTD)
        writer.start(profile="", library="codriver")
        sample_ch = writer.register_channel(
            LAP_TOPIC, "json", writer.register_schema("codriver.LapSample", "jsonschema", LAP_SAMPLE_SCHEMA)
        )
        sectors_ch = writer.register_channel(
            SECTORS_TOPIC, "json", writer.register_schema("codriver.LapSectors", "jsonschema", LAP_SECTORS_SCHEMA)
        )
        scene_sid = writer.register_schema(fg.SCENE_UPDATE, "jsonschema", fg.schema_bytes(fg.SCENE_UPDATE))
        lines_ch = writer.register_channel(LINES_TOPIC, "json", scene_sid)

        def put(channel: int, t_ns: int, message: dict) -> None:
            data = json.dumps(message, allow_nan=False).encode()
            writer.add_message(channel, log_time=t_ns, publish_time=t_ns, data=data)

        for analysis, road_xy, episode, t0 in zip(analyses, roads_xy, episodes, start_times_ns):
            entity = fg.entity("lap_analysis", t0, metadata={"name": analysis.name}, lines=_lines(analysis, road_xy))
            put(lines_ch, t0, fg.scene_update(t0, [entity], delete_all=True))
            times_ns = t0 + np.round(analysis.trace.time_s * 1e9).astype(np.int64)
            for t_ns, sample in zip(times_ns, lap_samples(analysis, episode)):
                put(sample_ch, int(t_ns), sample)
            summary = analysis.summary()
            put(
                sectors_ch,
                int(times_ns[-1]) if len(times_ns) else t0,
                {
                    "episode": episode,
                    **{k: summary[k] for k in ("name", "lap_time_s", "reference_lap_time_s")},
                    "sectors": summary["sectors"],
                },
            )
        writer.finish()
    layout = path.with_name(f"{path.stem}.layout.json")
    layout.write_text(json.dumps(lap_layout(), indent=2) + "\n")
    return path, layout


def _plot(title: str, paths: Sequence[str], x_path: str) -> dict:
    return {
        "title": title,
        "paths": [{"value": p, "enabled": True, "timestampMethod": "receiveTime"} for p in paths],
        "showXAxisLabels": True,
        "showYAxisLabels": True,
        "showLegend": True,
        "legendDisplay": "floating",
        "showPlotValuesInLegend": False,
        "isSynced": False,
        "xAxisVal": "custom",
        "xAxisPath": {"value": x_path, "enabled": True},
        "sidebarDimension": 240,
    }


def lap_layout() -> dict:
    """The Foxglove layout of ``lap_analysis.mcap`` (see the module docstring)."""
    distance = f"{LAP_TOPIC}.distance_m"
    panels = {
        "Plot!speed": _plot(
            "speed, km/h",
            [f"{LAP_TOPIC}.{k}" for k in ("speed_kmh", "reference_speed_kmh", "racing_line_speed_kmh")],
            distance,
        ),
        "Plot!delta": _plot("time delta to the reference, s", [f"{LAP_TOPIC}.time_delta_s"], distance),
        "Plot!controls": _plot(
            "steer and pedals", [f"{LAP_TOPIC}.{k}" for k in ("steer", "throttle", "brake")], distance
        ),
        "Plot!gg": _plot(
            "g-g: longitudinal over lateral, g", [f"{LAP_TOPIC}.long_accel_g"], f"{LAP_TOPIC}.lat_accel_g"
        ),
        "3D!lines": {"followMode": "follow-none", "topics": {LINES_TOPIC: {"visible": True}}},
    }
    left = {
        "direction": "column",
        "first": {"direction": "column", "first": "Plot!speed", "second": "Plot!delta", "splitPercentage": 50},
        "second": "Plot!controls",
        "splitPercentage": 67,
    }
    right = {"direction": "column", "first": "3D!lines", "second": "Plot!gg", "splitPercentage": 55}
    return {
        "configById": panels,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1},
        "layout": {"direction": "row", "first": left, "second": right, "splitPercentage": 60},
    }
