"""``codriver-eval tor-study``: the take-over study end to end, after the folds are trained.

    codriver-eval tor-study tor_study/participants                       # record the 12 participants (once)
    codriver-train -m +experiment=tor_study algo.demonstrations.held_out=P01,P02,...,P12 hydra/launcher=joblib
    codriver-eval tor-study tor_study/participants runs=multirun/<date>/<time> out=tor_study/results

Without ``runs`` it records the participants (when the directory holds none yet) and runs the two
calibration checks; with ``runs`` it also replays every fold's model on its held-out participant's
situations (one batched env for all folds, each slot driven by its fold's model) and compares them.
The checks: the same participants driving their situations again with fresh noise and reaction times
(the null: the tests should find few differences) and the participants with ``reaction_factor`` x their
median take-over time (a deliberately different "model": the tests should find it in most folds, the
power the thesis never showed). Writes ``tables.md`` (Tables 5.1-5.4 beside the thesis' printed
values), ``study.json`` and, per comparison, Figures 5.8-5.9 (``figure_5_8_<name>.png``: positive
outcomes per driver, ``figure_5_9_<name>.png``: mean speed, sorted, the model beside the driver).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np
import torch
from omegaconf import MISSING, OmegaConf
from tensordict import TensorDict
from tensordict.nn import TensorDictModuleBase

from codriver.collectors.demonstration_stream import HEADER_FILE, is_demonstration_stream, load_demonstration_stream
from codriver.collectors.demonstrations import METADATA_FILE, load_demonstrations
from codriver.collectors.humans.tor_population import (
    RECORD_FIELDS,
    Situations,
    drive_situations,
    participants_policy,
    record_study_participants,
    study_participants,
    study_situations,
    tor_records,
)
from codriver.envs import OUTCOMES
from codriver.eval.cli import parse_command_line
from codriver.eval.evaluate import build_policy, load_run
from codriver.eval.summarize import find_runs
from codriver.eval.tor_figures import write_driver_figures
from codriver.eval.tor_study import FoldComparison, compare_fold, study_decisions
from codriver.eval.tor_thesis import TABLE_5_1, TABLE_5_2, TABLE_5_3_P, TABLE_5_4_P
from codriver.keys import ACTION, OBSERVATION

MPS_TO_KMH = 3.6
RECORD_STREAM = "tor_records"
"""A live participant's TOR records: a demonstration stream in their session's directory."""


class FoldPolicies(TensorDictModuleBase):
    """Every fold's model at once: row b is driven by the model of fold ``row_fold[b]``, on the
    observation standardised by that run's normaliser; each model runs on its own rows only."""

    def __init__(self, actors: list, obs_norms: list, row_fold: torch.Tensor) -> None:
        super().__init__()
        self.actors = torch.nn.ModuleList(actors)
        self.obs_norms = obs_norms
        self.fold_rows = [torch.nonzero(row_fold == fold).squeeze(-1) for fold in range(len(actors))]
        self.in_keys, self.out_keys = [OBSERVATION], [ACTION]

    def forward(self, td):
        observation = td.get(OBSERVATION)
        action = None
        for actor, norm, rows in zip(self.actors, self.obs_norms, self.fold_rows, strict=True):
            obs = observation[rows] if norm is None else (observation[rows] - norm[0]) / norm[1]
            out = actor(TensorDict({OBSERVATION: obs}, [rows.numel()])).get(ACTION)
            action = out.new_zeros(observation.shape[0], out.shape[-1]) if action is None else action
            action[rows] = out
        td.set(ACTION, action)
        return td


def fold_models(runs_dir: str | Path, obs_dim: int, action_spec) -> dict[str, tuple]:
    """(actor, observation normaliser) of the ``last`` checkpoint of each fold run under ``runs_dir``,
    by its held-out participant (``algo.demonstrations.held_out``)."""
    models = {}
    for run_dir in find_runs(runs_dir):
        run_cfg, state = load_run(run_dir, "last")
        held_out = OmegaConf.select(run_cfg, "algo.demonstrations.held_out")
        if held_out is None:
            raise ValueError(f"runs={runs_dir}: {run_dir} is not a fold of the study (no algo.demonstrations.held_out)")
        if held_out in models:
            raise ValueError(f"runs={runs_dir}: two fold runs hold out {held_out}")
        actor = build_policy(run_cfg, state, obs_dim, action_spec, torch.device("cpu"))
        models[held_out] = (actor, state["obs_norm"])
    if not models:
        raise FileNotFoundError(f"runs={runs_dir}: no fold runs in it")
    return models


def replay_folds(
    models: dict[str, tuple], situations: Situations, human: dict, *, compile: bool = False
) -> dict[str, torch.Tensor]:
    """The TOR records [B] of every fold's model driving its held-out participant's situations (the
    slots they drove), in one batched env of just those slots (its step compiled with ``compile``);
    rows of other slots stay 0."""
    unknown = sorted(set(models) - set(human))
    if unknown:
        raise ValueError(f"fold runs hold out {unknown}, who are not among the participants {sorted(human)}")
    ids = sorted(models)
    slots = torch.cat([torch.as_tensor(human[pid]["slot"], dtype=torch.int64) for pid in ids])
    row_fold = torch.cat([torch.full((len(human[pid]["slot"]),), k) for k, pid in enumerate(ids)])
    env = situations.env(batch_size=slots.numel(), compile=compile)
    policy = FoldPolicies([models[pid][0] for pid in ids], [models[pid][1] for pid in ids], row_fold)
    replayed = tor_records(drive_situations(policy, situations, env, slots=slots))
    full = {}
    for name, value in replayed.items():
        full[name] = value.new_zeros(situations.total)
        full[name][slots] = value
    return full


def tor_record_fields(env) -> dict[str, tuple[torch.dtype, tuple[int, ...]]]:
    """The fields of a live participant's TOR record stream (``RECORD_STREAM``): the env's TOR
    manager record (``RECORD_FIELDS``, dtypes of its info spec) and the situation's ``slot``."""
    shapes = getattr(env, "base_env", env).scenario.info_shapes()
    return {**{name: (shapes[name][1], ()) for name in RECORD_FIELDS}, "slot": (torch.int64, ())}


def _situations(metadata: dict) -> Situations:
    s = metadata["situations"]
    return Situations(tuple(s["counts"]), s["env_seed"], tuple(sorted(s["env_overrides"].items())))


def is_participant(path: Path) -> bool:
    """Whether ``path`` holds a participant: a recorded set or a live session's stream."""
    return (path / METADATA_FILE).is_file() or is_demonstration_stream(path)


def load_participants(directory: Path) -> tuple[Situations, dict[str, dict[str, np.ndarray]], set[str]]:
    """The situations and every participant's TOR records (``RECORD_FIELDS``, ``positive`` and the
    situations' ``slot``) from the participants under ``directory``: recorded sets of the synthetic
    participants (``record_study_participants``) or live sessions (``codriver-drive tor-study``: a
    demonstration stream with a ``RECORD_STREAM`` stream of one row per situation driven), and the
    ids of the live ones."""
    records, situations, live = {}, {}, set()
    for path in sorted(p for p in directory.iterdir() if is_participant(p)):
        if is_demonstration_stream(path):
            metadata = json.loads((path / HEADER_FILE).read_text())
            rows, _ = load_demonstration_stream(path / RECORD_STREAM)
            own = {name: rows.get(name).numpy() for name in (*RECORD_FIELDS, "slot")}
            own["positive"] = own["outcome"] == OUTCOMES.index("reached_end")
            live.add(metadata["driver"])
        else:
            _, metadata = load_demonstrations(path)
            own = {k: np.asarray(v) for k, v in metadata["tor_records"].items()}
            own["slot"] = np.arange(*metadata["slots"])
        records[metadata["driver"]] = own
        situations[metadata["driver"]] = _situations(metadata)
    if any(s != next(iter(situations.values())) for s in situations.values()):
        raise ValueError(
            f"{directory}: the participants drove different situations (seed, counts or env overrides): "
            + ", ".join(f"{pid}: {s}" for pid, s in situations.items())
        )
    if not situations:
        raise FileNotFoundError(f"{directory}: no participants' recordings in it")
    return next(iter(situations.values())), records, live


def compare_all(rollout_records: dict, human: dict) -> list[FoldComparison]:
    """``compare_fold`` of every participant of ``human`` against the slots of ``rollout_records``
    they drove (their ``slot`` records)."""
    folds = []
    for pid, own in human.items():
        model = {name: value[torch.as_tensor(own["slot"])].numpy() for name, value in rollout_records.items()}
        folds.append(compare_fold(pid, model, own))
    return folds


def _p(p: float) -> str:
    return "n/a" if not np.isfinite(p) else ("<0.001" if p < 0.001 else f"{p:.3f}")


def format_tables(folds: list[FoldComparison]) -> str:
    """Tables 5.1-5.4 of our folds, the thesis' printed values beside them."""
    lines = [
        "## Table 5.1: outcomes (ours | thesis)",
        "",
        "| participant | model +/- | human +/- | thesis AI +/- | thesis human +/- |",
        "|---|---|---|---|---|",
    ]
    for fold, (_, ap, an, hp, hn) in zip(folds, TABLE_5_1, strict=False):
        lines.append(
            f"| {fold.participant} | {fold.model_positive}/{fold.situations - fold.model_positive} | "
            f"{fold.human_positive}/{fold.situations - fold.human_positive} | {ap}/{an} | {hp}/{hn} |"
        )
    lines += [
        "",
        "## Table 5.2: outcome tests (ours | thesis' printed z)",
        "",
        "| participant | McNemar p | z unpooled | p | z pooled | p | thesis z | thesis critical |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for fold, (_, z, critical) in zip(folds, TABLE_5_2, strict=False):
        lines.append(
            f"| {fold.participant} | {_p(fold.outcome_mcnemar_p)} | {fold.outcome_z_unpooled:.3f} | "
            f"{_p(fold.outcome_z_unpooled_p)} | {fold.outcome_z_pooled:.3f} | {_p(fold.outcome_z_pooled_p)} | "
            f"{z:g} | {critical:g} |"
        )
    lines += [
        "",
        "## Table 5.3: average speed, paired t (ours | thesis)",
        "",
        "| participant | model km/h | human km/h | difference km/h [95 % CI] | p | thesis p |",
        "|---|---|---|---|---|---|",
    ]
    for fold, thesis_p in zip(folds, TABLE_5_3_P, strict=False):
        low, high = (MPS_TO_KMH * v for v in fold.speed_ci_mps)
        lines.append(
            f"| {fold.participant} | {MPS_TO_KMH * fold.model_speed_mps:.1f} | "
            f"{MPS_TO_KMH * fold.human_speed_mps:.1f} | "
            f"{MPS_TO_KMH * fold.speed_difference_mps:.2f} [{low:.2f}, {high:.2f}] | {_p(fold.average_speed_p)} | "
            f"{_p(thesis_p)} |"
        )
    lines += [
        "",
        "## Table 5.4: reaction time, paired t (ours | thesis)",
        "",
        "| participant | pairs | model s | human s | difference s [95 % CI] | p | thesis p | model methods | "
        "human methods |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for fold, thesis_p in zip(folds, TABLE_5_4_P, strict=False):
        low, high = fold.reaction_ci_s
        lines.append(
            f"| {fold.participant} | {fold.reaction_pairs} | {fold.model_reaction_s:.2f} | "
            f"{fold.human_reaction_s:.2f} | "
            f"{fold.reaction_difference_s:.2f} [{low:.2f}, {high:.2f}] | {_p(fold.reaction_time_p)} | {_p(thesis_p)} | "
            f"{fold.model_methods} | {fold.human_methods} |"
        )
    decisions = study_decisions(folds)
    lines += ["", "## Folds not significantly different (raw 5 % | Holm across folds)", ""]
    lines += [
        f"- {family}: {d['not_different']} | {d['not_different_holm']} of {len(folds)}"
        for family, d in decisions.items()
    ]
    return "\n".join(lines) + "\n"


@dataclass
class SituationArgs:
    """The keys that fix the study's situations, shared by ``codriver-eval tor-study`` and
    ``codriver-drive tor-study`` (the same keys give the same roads and TOR positions)."""

    seed: int = 0
    participants_count: int = 12
    situations: list = field(default_factory=lambda: [45, 75])
    """[min, max] TOR situations per participant (the thesis: 45-75)."""
    road_length_m: Optional[list] = None
    """[min, max] road length of the situations; None: the TOR scenario's."""

    def study_situations(self) -> Situations:
        overrides = {} if self.road_length_m is None else {"road_length_m": [float(v) for v in self.road_length_m]}
        return study_situations(self.participants_count, self.seed, tuple(self.situations), **overrides)


@dataclass
class StudyArgs(SituationArgs):
    participants: str = MISSING
    runs: Optional[str] = None
    out: str = "tor_study/results"
    reaction_factor: float = 2.0
    checks: bool = True
    """Run the null and power checks (on the synthetic participants only)."""
    compile: bool = False
    """torch.compile the env steps (minutes of compilation; pays off when the drives run to the time limit)."""
    threads: Optional[int] = 1
    """torch threads; one by default: the replay's small matrix products ran about 40x slower per call
    with two threads on a loaded 2-core machine. null: torch's default."""


USAGE = """usage: codriver-eval tor-study <participants dir> [key=value ...]

The take-over study (thesis chapter 5): records the synthetic participants into the directory when it
holds none yet, runs the null check (the same drivers again) and the power check (reaction_factor x
their take-over time) and, with runs, replays every leave-one-out fold's model on its held-out
participant's situations. Writes tables.md (Tables 5.1-5.4 beside the thesis'), study.json and Figures
5.8-5.9 (figure_5_8_<check>.png, figure_5_9_<check>.png: outcomes and mean speed per driver, sorted).

keys:
  runs=<multirun dir>      the +experiment=tor_study folds to compare (default: none, the checks only)
  out=tor_study/results    output directory
  seed=0                   seeds the participants, their situations and the checks
  reaction_factor=2.0      the power check's take-over time factor
  checks=true              run the null and power checks (synthetic participants only)
  compile=false            torch.compile the env steps
  threads=1                torch threads (null: torch's default)
  participants_count=12    participants to record
  situations=[45,75]       [min, max] TOR situations per participant
  road_length_m=null       [min, max] road length of the situations (default: the TOR scenario's)

example:
  codriver-eval tor-study tor_study/participants runs=multirun/2026-12-17/03-00-00"""


def main(argv: list[str] | None = None) -> int:
    args = parse_command_line(
        argv or [],
        StudyArgs,
        prog="codriver-eval tor-study",
        positional="participants",
        usage=USAGE,
        example="codriver-eval tor-study tor_study/participants runs=multirun/2026-12-17/03-00-00",
    )
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    directory, out = Path(args.participants), Path(args.out)
    drivers = study_participants(args.participants_count, seed=args.seed)
    if not directory.is_dir() or not any(is_participant(p) for p in directory.iterdir()):
        record_study_participants(directory, drivers, args.study_situations(), seed=args.seed)
    situations, human, live = load_participants(directory)
    synthetic = {pid: records for pid, records in human.items() if pid not in live}
    checks = {}
    if args.checks and synthetic:
        env = situations.env(compile=args.compile)
        again = participants_policy(env, drivers, situations, seed=args.seed + 1)
        checks["same_drivers_again"] = compare_all(tor_records(drive_situations(again, situations, env)), synthetic)
        slower = drivers.clone()
        slower.reaction_median_s *= args.reaction_factor
        different = participants_policy(env, slower, situations, seed=args.seed + 2)
        checks[f"reaction_x{args.reaction_factor:g}"] = compare_all(
            tor_records(drive_situations(different, situations, env)), synthetic
        )
    if args.runs is not None:
        probe = situations.env(batch_size=1)
        obs_dim = int(probe.observation_spec[OBSERVATION].shape[-1])
        models = fold_models(args.runs, obs_dim, probe.action_spec_unbatched)
        replayed = replay_folds(models, situations, human, compile=args.compile)
        checks["models"] = compare_all(replayed, {pid: human[pid] for pid in sorted(models)})
    if not checks:
        raise SystemExit("codriver-eval tor-study: nothing to compare: checks=false and no runs=")
    out.mkdir(parents=True, exist_ok=True)
    results = {}
    text = []
    for name, folds in checks.items():
        results[name] = {"folds": [f.to_dict() for f in folds], "decisions": study_decisions(folds)}
        text.append(f"# {name}\n\n{format_tables(folds)}")
        write_driver_figures(results[name]["folds"], out, name, "model" if name == "models" else name)
    (out / "tables.md").write_text("\n".join(text))
    (out / "study.json").write_text(json.dumps(results, indent=2, default=float) + "\n")
    for name, result in results.items():
        summary = ", ".join(
            f"{f} {d['not_different_holm']}/{len(result['folds'])}" for f, d in result["decisions"].items()
        )
        print(f"codriver-eval tor-study: {name}: not different (Holm): {summary}")
    print(f"codriver-eval tor-study: wrote {out / 'tables.md'}, {out / 'study.json'} and Figures 5.8-5.9 in {out}")
    return 0
