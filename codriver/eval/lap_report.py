"""``codriver-eval ... analysis=true``: the lap analysis (``codriver.eval.lap_analysis``) of an
evaluation's race episodes, the first one on each circuit driven, written as

- ``lap_analysis_<circuit>.png``: speed, time delta, steering and pedals over distance, the driven
  line on the map, the g-g diagram (``codriver.eval.lap_plots``);
- ``lap_analysis.md`` and ``lap_analysis.json``: sector times and the phases that lost most time;
- ``lap_analysis.mcap`` and ``lap_analysis.layout.json``: the Foxglove panels (``codriver.eval.lap_panels``).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDictBase

from codriver.envs.actions import controls
from codriver.eval.lap_analysis import LapAnalysis, LapTrace, analyse_lap, markdown_report
from codriver.eval.lap_panels import write_lap_panels
from codriver.eval.lap_plots import lap_analysis_figure
from codriver.eval.metrics import episode_metrics, first_episode_mask, road_polylines
from codriver.eval.plots import save_figure
from codriver.eval.reference import PointMass, ReferenceLap, reference_lap
from codriver.keys import ACTION, INFO, NEXT

log = logging.getLogger(__name__)


def episode_trace(env, rollout: TensorDictBase, poses: dict, episode: int) -> LapTrace:
    """The ``LapTrace`` of slot ``episode``'s first episode in an ``evaluate`` rollout."""
    base = getattr(env, "base_env", env)
    scenario = base.scenario
    valid = first_episode_mask(rollout)[episode]

    def column(key) -> np.ndarray:
        return rollout.get(key)[episode][valid].reshape(-1).double().cpu().numpy()

    action = scenario.clip_action(rollout.get(ACTION)[episode][valid])
    steer, throttle, brake = (c.double().cpu().numpy() for c in controls(action, scenario.cfg.action_layout))
    return LapTrace(
        distance_m=column((NEXT, INFO, "progress")),
        time_s=column((NEXT, INFO, "time")),
        x_m=poses["x_m"][episode][valid].double().cpu().numpy(),
        y_m=poses["y_m"][episode][valid].double().cpu().numpy(),
        speed_mps=column((NEXT, INFO, "speed")),
        steer=steer,
        throttle=throttle,
        brake=brake,
        dt_s=float(scenario.cfg.dt_s),
    )


def analysed_episodes(road_idx: torch.Tensor) -> list[int]:
    """The first episode on each road of ``road_idx`` [B], in episode order."""
    first: dict[int, int] = {}
    for episode, road in enumerate(road_idx.tolist()):
        first.setdefault(road, episode)
    return list(first.values())


def _racing_line(road, car: PointMass, name: str) -> ReferenceLap | None:
    try:
        return reference_lap(road, car, line="min_curvature")
    except (ValueError, RuntimeError) as error:  # a road too narrow for the car, a QP that did not settle
        log.warning("lap analysis of %s without a racing line: %s", name, error)
        return None


def analyse_episodes(env, rollout: TensorDictBase, poses: dict, track: str | None) -> list[tuple[int, LapAnalysis]]:
    """``(episode, LapAnalysis)`` of the first episode on each circuit of an ``evaluate`` rollout,
    against the centre-line reference of the env's car (and its racing line)."""
    scenario = getattr(env, "base_env", env).scenario
    if getattr(scenario.cfg, "laps", None) is None or not bool(scenario.bank.closed.all()):
        raise ValueError(f"analysis=true analyses race laps; the {scenario.name} scenario drives none")
    if scenario.cfg.random_start:
        raise ValueError("analysis=true needs every episode to start at the start line (env random_start=false)")
    car = PointMass.of(scenario.params)
    metrics = episode_metrics(rollout)
    out = []
    for episode in analysed_episodes(poses["road_idx"]):
        r = int(poses["road_idx"][episode])
        name = Path(track).stem if track is not None else f"road {int(scenario.bank.road_id[r])}"
        road = scenario.bank[r : r + 1]
        analysis = analyse_lap(
            name,
            episode_trace(env, rollout, poses, episode),
            reference_lap(road, car),
            car,
            racing_line=_racing_line(road, car, name),
            lap_time_s=float(metrics["lap_time_s"][episode]),
            sectors=int(scenario.cfg.sectors),
        )
        out.append((episode, analysis))
    return out


def file_stem(name: str) -> str:
    """A file-name part of a circuit name ("road 70" -> "road_70")."""
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in name)


def write_lap_analysis(
    out: Path, env, rollout: TensorDictBase, poses: dict, *, track: str | None, title: str, start_times_ns: list[int]
) -> list[LapAnalysis]:
    """Analyse the episodes (``analyse_episodes``) and write the files of the module docstring into
    ``out``; ``start_times_ns``: each episode's first log time in ``episodes.mcap``."""
    analysed = analyse_episodes(env, rollout, poses, track)
    roads = road_polylines(getattr(env, "base_env", env).scenario.bank)
    road_of = [roads[int(poses["road_idx"][episode])] for episode, _ in analysed]
    for (episode, analysis), road_xy in zip(analysed, road_of):
        figure = lap_analysis_figure(analysis, road_xy, title=f"{title}: {analysis.name}, episode {episode}")
        save_figure(figure, out / f"lap_analysis_{file_stem(analysis.name)}.png")
    report = "\n".join(markdown_report(analysis) for _, analysis in analysed)
    (out / "lap_analysis.md").write_text(report)
    summaries = [{"episode": episode, **analysis.summary()} for episode, analysis in analysed]
    (out / "lap_analysis.json").write_text(json.dumps(summaries, indent=2, allow_nan=False) + "\n")
    write_lap_panels(
        out / "lap_analysis.mcap",
        [analysis for _, analysis in analysed],
        road_of,
        [episode for episode, _ in analysed],
        [start_times_ns[episode] for episode, _ in analysed],
    )
    print(report)
    return [analysis for _, analysis in analysed]
