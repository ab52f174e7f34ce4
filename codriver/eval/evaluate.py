"""``codriver-eval``: evaluate a trained run, summarise a sweep, recover a cut MCAP file.

    codriver-eval checkpoint=<run dir> env=race track=<track CSV> episodes=8   # a Hydra app
    codriver-eval checkpoint=<run dir> which=last heldout=false               # training roads
    codriver-eval checkpoint=<run dir> env=race env.lidar_range_m=200 ...     # change an env field
    codriver-eval checkpoint=pretrained track=sprint                          # the packaged policy
    codriver-eval summarize <multirun dir> [metric=eval/return ...]           # codriver.eval.summarize
    codriver-eval recover <file.mcap> [out=<out.mcap>]                        # codriver.logger.recover
    codriver-eval export <run dir> out=<policy.pt> [which=best]               # a small policy file
    codriver-eval reference track=<track CSV or name> [line=min_curvature]    # codriver.eval.reference
    codriver-eval hug-study <multirun dir>                                    # codriver.eval.hug_study
    codriver-eval tor-study <participants dir> [runs=<multirun dir>]          # codriver.eval.tor_pipeline

Every subcommand takes Hydra-style ``key=value`` arguments and ``--help``. An evaluation rebuilds
the run's policy from ``<run dir>/.hydra/config.yaml`` and ``checkpoints/<which>.pt`` (with the
run's observation normaliser), or from an exported policy file (``checkpoint=<file.pt>``, see
``codriver.checkpoint.export_policy``; ``checkpoint=pretrained`` is the one in
``codriver.pretrained``), drives ``episodes`` episodes deterministically (one per env slot) and
writes into ``out`` (default ``<run dir>/eval/<track or road set>_<which>/``, for a policy file
``./eval/<file stem>_<track or road set>/``):

- ``summary.json``: per-episode metrics, their means, and what was evaluated (on one fixed race
  track also ``lap_time_ratio`` against ``reference_lap_time_s``, the centre-line reference lap);
- ``summary.md``: the same as a table (also printed);
- ``episodes.png``: per circuit, every car's path coloured by speed and its speed profile (km/h);
- ``episodes.mcap``: the first ``scenes`` episodes as Foxglove scenes;
- ``episode_<i>.gif`` and ``video.mcap``: bird's-eye videos of the first ``video_episodes``
  episodes (every ``video_stride``-th step; ``/eval/camera`` CompressedImage PNGs, on the scene
  file's timeline);
- with ``analysis=true`` (race): the lap analysis of the first episode on each circuit against
  the car's reference lap, ``lap_analysis_<circuit>.png``, ``lap_analysis.{md,json}`` and
  ``lap_analysis.mcap`` with its Foxglove layout (``codriver.eval.lap_report``).
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import hydra
import torch
from hydra.utils import instantiate
from omegaconf import MISSING, DictConfig, OmegaConf

from codriver.checkpoint import export_policy, load_checkpoint, load_policy_file
from codriver.config import register, resolve_device
from codriver.envs.transforms import wrap_env
from codriver.eval.cli import parse_command_line, usage_error
from codriver.eval.metrics import (
    evaluate,
    first_episode_mask,
    race_metrics,
    scene_arrays,
    summarize_metrics,
)
from codriver.eval.plots import episodes_figure, save_figure
from codriver.eval.reference import env_reference_lap_time_s
from codriver.eval.report import episodes_table
from codriver.eval.video import EpisodeFrames, write_videos
from codriver.logger.scenes import write_scene_file
from codriver.pretrained import PRETRAINED, pretrained_path

register(train=False)
ON_POLICY_ACTOR = ("on_policy", "pretrain", "adversarial")
"""Families whose policy is the TanhNormal PPO actor; ``off_policy`` uses the TD3 actor."""


PROG = "codriver-eval"
EXAMPLE = f"{PROG} checkpoint=outputs/<date>/<run> track=sprint (or checkpoint=pretrained)"


def policy_file(checkpoint: str) -> Path | None:
    """The exported policy file ``checkpoint`` names (a ``codriver.pretrained`` name or a ``.pt``
    file), else None (a run directory)."""
    packaged = pretrained_path(checkpoint)
    if packaged is not None:
        return packaged
    return Path(checkpoint) if Path(checkpoint).suffix == ".pt" else None


def load_run(checkpoint: str | Path, which: str) -> tuple[DictConfig, dict]:
    """The run's composed config and its ``which`` ("best" or "last") checkpoint; for an exported
    policy file (``policy_file``) its config and state (``which`` is the one it was exported from)."""
    if which not in ("best", "last"):
        raise ValueError(f"which={which!r}: choose best or last")
    exported = policy_file(str(checkpoint))
    if exported is not None:
        state = load_policy_file(exported)
        return OmegaConf.create(state.pop("config")), state
    run_dir = Path(checkpoint)
    config = run_dir / ".hydra" / "config.yaml"
    if not config.is_file():
        raise FileNotFoundError(
            f"checkpoint={run_dir}: {config} does not exist (not a codriver-train run dir, "
            f"an exported .pt policy or one of {sorted(PRETRAINED)})"
        )
    return OmegaConf.load(config), load_checkpoint(run_dir, which)


def build_policy(run_cfg: DictConfig, state: dict, obs_dim: int, action_spec, device: torch.device):
    """The run's deterministic-evaluation policy with the checkpoint's weights."""
    network = instantiate(run_cfg.network)
    if run_cfg.algo.family in ON_POLICY_ACTOR:
        policy, _ = network.ppo_actor_critic(obs_dim, action_spec)
    else:
        policy = network.td3_actor(obs_dim, action_spec)
    policy.load_state_dict(state["policy"])
    return policy.to(device)


def command_line_env_fields(overrides: list[str]) -> list[str]:
    """The env fields a command line sets as ``env.<field>=<value>`` (``env=race`` itself names
    only the scenario; every other field comes from the run unless set like this)."""
    keys = (item.split("=", 1)[0].lstrip("+~") for item in overrides)
    return list(dict.fromkeys(key.split(".")[1] for key in keys if key.startswith("env.")))


def evaluation_env(cfg: DictConfig, run_cfg: DictConfig, state: dict, device: torch.device, env_fields: list[str] = ()):
    """The run's env config with this evaluation's scenario, roads, batch and seed; ``env_fields``
    (``command_line_env_fields``) are taken from ``cfg.env`` as well."""
    scenario = run_cfg.env.scenario if cfg.env is None else cfg.env.scenario
    if scenario != run_cfg.env.scenario:
        raise ValueError(
            f"env={scenario}: the policy was trained on env={run_cfg.env.scenario} (its observation "
            f"and action layout); evaluate it there"
        )
    if env_fields and cfg.env is None:
        raise ValueError(f"env.{env_fields[0]}=...: name the scenario too (env=race or env=tor)")
    from_command_line = {name: _plain(cfg.env[name]) for name in env_fields}
    overrides = {
        "batch_size": cfg.episodes,
        "seed": cfg.seed,
        "device": str(device),
        "heldout": cfg.heldout,
        **OmegaConf.to_container(run_cfg.eval.env_overrides),
        **from_command_line,
        **OmegaConf.to_container(cfg.env_overrides),
    }
    if cfg.track is not None:
        overrides["track"] = cfg.track
    base = instantiate(run_cfg.env, **overrides)
    obs_norm = state["obs_norm"]
    return wrap_env(base, None if obs_norm is None else tuple(t.to(device) for t in obs_norm))


def _plain(value):
    """A config value as plain Python (lists and dicts out of OmegaConf containers)."""
    return OmegaConf.to_container(value, resolve=True) if OmegaConf.is_config(value) else value


def output_dir(cfg: DictConfig) -> Path:
    """``out``, else ``<run dir>/eval/<roads>_<which>`` or, for a policy file, ``./eval/<stem>_<roads>``."""
    if cfg.out is not None:
        return Path(cfg.out)
    roads = Path(cfg.track).stem if cfg.track is not None else ("heldout" if cfg.heldout else "train")
    exported = policy_file(str(cfg.checkpoint))
    if exported is not None:
        return Path("eval") / f"{exported.stem}_{roads}"
    return Path(cfg.checkpoint) / "eval" / f"{roads}_{cfg.which}"


def markdown_table(summary: dict[str, float], episodes: dict[str, list[float]]) -> str:
    """Rows: metric | mean | per-episode values."""
    lines = ["| metric | mean | episodes |", "|---|---|---|"]
    for name, mean in summary.items():
        values = ", ".join(_fmt(v) for v in episodes[name])
        lines.append(f"| {name} | {_fmt(mean)} | {values} |")
    return "\n".join(lines) + "\n"


def _fmt(x: float) -> str:
    return "nan" if not math.isfinite(x) else f"{x:.4g}"


SCENE_GAP_S = 1.0
"""Pause between episodes in ``episodes.mcap``; ``video.mcap`` keeps the same timeline."""


def run_title(cfg: DictConfig, run_cfg: DictConfig, frames: int, which: str) -> str:
    """What was evaluated, for figure titles: run, algorithm, checkpoint, roads, episodes."""
    roads = Path(cfg.track).stem if cfg.track is not None else ("held-out" if cfg.heldout else "training") + " roads"
    return (
        f"{Path(cfg.checkpoint).resolve().name} ({run_cfg.algo.name}, {which} checkpoint at {frames:,} "
        f"frames) on {roads}: {cfg.episodes} episodes"
    )


def plot_episodes(path: Path, env, rollout, poses: dict, *, title: str, track: str | None) -> None:
    """``episodes.png``: per circuit driven, the paths coloured by speed and the speed profiles."""
    arrays = scene_arrays(env, rollout, poses, rollout.shape[0])
    bank = getattr(env, "base_env", env).scenario.bank
    names = [Path(track).stem] if track is not None else [f"road {int(r)}" for r in bank.road_id]
    figure = episodes_figure(
        arrays["roads_xy"],
        arrays["trajectories_xy"],
        arrays["speed_mps"],
        arrays["valid"],
        arrays["road_index"],
        title=title,
        road_names=names,
        closed_roads=arrays["closed_roads"],
        episode_metadata=arrays["episode_metadata"],
    )
    save_figure(figure, path)


def episode_start_times_ns(valid, dt_s: float, t0_ns: int) -> list[int]:
    """Log time of each episode's first step in ``episodes.mcap`` (episodes back to back,
    ``SCENE_GAP_S`` apart; ``valid`` [N, T]: the steps of each episode)."""
    lengths_ns = valid.sum(-1) * round(dt_s * 1e9) + round(SCENE_GAP_S * 1e9)
    return [t0_ns + int(x) for x in [0, *lengths_ns.cumsum()[:-1]]]


def run_evaluation(cfg: DictConfig, env_fields: list[str] = ()) -> dict:
    """Evaluate ``cfg.checkpoint``; returns the summary written to ``summary.json``. ``env_fields``:
    the ``env.<field>`` keys the command line set (``command_line_env_fields``)."""
    device = torch.device(resolve_device(cfg.device))
    run_cfg, state = load_run(cfg.checkpoint, cfg.which)
    env = evaluation_env(cfg, run_cfg, state, device, env_fields)
    policy = build_policy(
        run_cfg, state, int(env.observation_spec["observation"].shape[-1]), env.action_spec_unbatched, device
    )
    frames = EpisodeFrames(min(cfg.video_episodes, cfg.episodes), cfg.video_stride, cfg.video_size_px)
    rollout, poses = evaluate(
        policy, env, cfg.max_steps, seed=cfg.seed, on_step=frames if cfg.video_episodes > 0 else None
    )
    metrics = race_metrics(env, rollout, poses["road_idx"])
    reference_s = env_reference_lap_time_s(env)
    per_episode = {k: [float(x) for x in v] for k, v in metrics.items()}
    summary = summarize_metrics(metrics)
    out = output_dir(cfg)
    out.mkdir(parents=True, exist_ok=True)
    which = state.get("checkpoint", cfg.which)
    record = {
        "checkpoint": str(cfg.checkpoint),
        "which": which,
        "frames": state["frames"],
        "scenario": run_cfg.env.scenario,
        "track": cfg.track,
        "heldout": cfg.heldout,
        "episodes": cfg.episodes,
        "max_steps": cfg.max_steps,
        "seed": cfg.seed,
        "algo": run_cfg.algo.name,
        "reference_lap_time_s": reference_s,
        "mean": {k: (v if math.isfinite(v) else None) for k, v in summary.items()},
        "per_episode": {k: [x if math.isfinite(x) else None for x in v] for k, v in per_episode.items()},
    }
    (out / "summary.json").write_text(json.dumps(record, indent=2) + "\n")
    table = markdown_table(summary, per_episode)
    (out / "summary.md").write_text(table)
    if cfg.plots:
        plot_episodes(
            out / "episodes.png",
            env,
            rollout,
            poses,
            title=run_title(cfg, run_cfg, state["frames"], which),
            track=cfg.track,
        )
    t0_ns = time.time_ns()
    dt_s = float(getattr(env, "base_env", env).scenario.cfg.dt_s)
    starts = episode_start_times_ns(first_episode_mask(rollout).cpu().numpy(), dt_s, t0_ns)
    if cfg.analysis:
        from codriver.eval.lap_report import write_lap_analysis

        title = run_title(cfg, run_cfg, state["frames"], which)
        write_lap_analysis(out, env, rollout, poses, track=cfg.track, title=title, start_times_ns=starts)
    if cfg.scenes > 0:
        scenes = scene_arrays(env, rollout, poses, cfg.scenes)
        write_scene_file(
            out / "episodes.mcap",
            **scenes,
            file_metadata={"checkpoint": str(cfg.checkpoint), "which": which},
            start_time_ns=t0_ns,
            gap_s=SCENE_GAP_S,
        )
    if cfg.video_episodes > 0:
        write_videos(
            out,
            frames.videos(),
            fps=1.0 / (dt_s * cfg.video_stride),
            start_times_ns=starts,
            metadata={"checkpoint": str(cfg.checkpoint), "which": which},
        )
    roads = f"track {cfg.track}" if cfg.track is not None else ("held-out roads" if cfg.heldout else "training roads")
    print(
        f"{cfg.checkpoint} ({which}, {state['frames']:,} frames, {run_cfg.algo.name}) on {roads}: "
        f"{cfg.episodes} episode(s) of at most {cfg.max_steps} steps"
    )
    print(episodes_table(summary, per_episode))
    print(f"wrote {out}")
    return record


@hydra.main(version_base="1.3", config_path="../conf", config_name="evaluate")
def _evaluate_app(cfg: DictConfig) -> None:
    from hydra.core.hydra_config import HydraConfig

    if OmegaConf.is_missing(cfg, "checkpoint"):
        usage_error(
            PROG,
            "checkpoint= is missing (a codriver-train run dir, an exported .pt policy or "
            f"{' / '.join(sorted(PRETRAINED))})",
            EXAMPLE,
        )
    try:
        run_evaluation(cfg, command_line_env_fields(list(HydraConfig.get().overrides.task)))
    except FileNotFoundError as error:  # a checkpoint, run dir or track file that is not there
        usage_error(PROG, str(error), EXAMPLE)


@dataclass
class RecoverArgs:
    """``codriver-eval recover <file> [out=<file>]``."""

    file: str = MISSING
    out: str | None = None


RECOVER_USAGE = """usage: codriver-eval recover <file.mcap> [out=<file.mcap>]

Salvage an MCAP file cut short (a killed run's run.mcap): every complete message, metadata and
attachment is copied into a finished file (summary and footer) that readers accept.

keys:
  out=<file.mcap>   output file (default: <file>.recovered.mcap; out=<file> itself rewrites it in place)

example:
  codriver-eval recover outputs/2026-12-16/10-00-00_race_ppo_seed0/run.mcap"""


def recover(argv: list[str]) -> int:
    """``codriver-eval recover``: ``codriver.logger.recover`` with key=value arguments."""
    from codriver.logger.recover import main as recover_main

    example = f"{PROG} recover outputs/<date>/<run>/run.mcap"
    args = parse_command_line(
        argv, RecoverArgs, prog=f"{PROG} recover", positional="file", usage=RECOVER_USAGE, example=example
    )
    if not Path(args.file).is_file():
        usage_error(f"{PROG} recover", f"{args.file} is not a file", example)
    return recover_main([args.file] if args.out is None else [args.file, args.out])


@dataclass
class ExportArgs:
    """``codriver-eval export <run dir> out=<file.pt> [which=best]``."""

    run: str = MISSING
    out: str = MISSING
    which: str = "best"


EXPORT_USAGE = """usage: codriver-eval export <run dir> out=<policy.pt> [which=best]

Write the policy of a codriver-train run into one small file (policy weights, observation
normaliser, the run's config; no critic, optimiser or replay buffer) that evaluates like the run:
codriver-eval checkpoint=<policy.pt>.

keys:
  out=<policy.pt>   the file to write (required)
  which=best        best | last: the run's checkpoint to export

example:
  codriver-eval export outputs/2026-12-16/10-00-00_race_ppo_seed0 out=race_ppo.pt"""


def export(argv: list[str]) -> int:
    """``codriver-eval export``: ``codriver.checkpoint.export_policy`` with key=value arguments."""
    example = f"{PROG} export outputs/<date>/<run> out=policy.pt"
    args = parse_command_line(
        argv, ExportArgs, prog=f"{PROG} export", positional="run", usage=EXPORT_USAGE, example=example
    )
    try:
        path = export_policy(args.run, args.out, args.which)
    except (FileNotFoundError, ValueError) as error:
        usage_error(f"{PROG} export", str(error), example)
    print(f"wrote {path} ({path.stat().st_size / 1e3:.0f} kB): evaluate it with {PROG} checkpoint={path}")
    return 0


def main(argv: list[str] | None = None) -> int | None:
    """Console entry point: the ``summarize``, ``hug-study``, ``tor-study``, ``recover``, ``export`` and ``reference``
    subcommands, else the Hydra app."""
    args = sys.argv[1:] if argv is None else argv
    if args and args[0] == "summarize":
        from codriver.eval.summarize import main as summarize_main

        return summarize_main(args[1:])
    if args and args[0] == "hug-study":
        from codriver.eval.hug_study import main as hug_study_main

        return hug_study_main(args[1:])
    if args and args[0] == "recover":
        return recover(args[1:])
    if args and args[0] == "export":
        return export(args[1:])
    if args and args[0] == "tor-study":
        from codriver.eval.tor_pipeline import main as tor_study_main

        return tor_study_main(args[1:])
    if args and args[0] == "reference":
        from codriver.eval.reference import main as reference_main

        return reference_main(args[1:])
    sys.argv = [sys.argv[0], *args]
    _evaluate_app()
    return None


if __name__ == "__main__":
    sys.exit(main())
