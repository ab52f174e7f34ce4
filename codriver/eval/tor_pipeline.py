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

from codriver.collectors.demonstrations import METADATA_FILE, load_demonstrations
from codriver.collectors.humans.tor_population import (
    Situations,
    drive_situations,
    participant_id,
    participants_policy,
    record_study_participants,
    study_participants,
    study_situations,
    tor_records,
)
from codriver.eval.cli import parse_command_line
from codriver.eval.evaluate import build_policy, load_run
from codriver.eval.summarize import find_runs
from codriver.eval.tor_figures import write_driver_figures
from codriver.eval.tor_study import FoldComparison, compare_fold, study_decisions
from codriver.eval.tor_thesis import TABLE_5_1, TABLE_5_2, TABLE_5_3_P, TABLE_5_4_P
from codriver.keys import ACTION, OBSERVATION

MPS_TO_KMH = 3.6


class FoldPolicies(TensorDictModuleBase):
    """Every fold's model at once: slot b is driven by the model of its participant's fold, each on the
    observation standardised by its own run's normaliser."""

    def __init__(self, actors: list, obs_norms: list, slot_fold: torch.Tensor) -> None:
        super().__init__()
        self.actors = torch.nn.ModuleList(actors)
        self.obs_norms = obs_norms
        self.slot_fold = slot_fold
        self.in_keys, self.out_keys = [OBSERVATION], [ACTION]

    def forward(self, td):
        observation = td.get(OBSERVATION)
        action = None
        for fold, (actor, norm) in enumerate(zip(self.actors, self.obs_norms, strict=True)):
            obs = observation if norm is None else (observation - norm[0]) / norm[1]
            out = actor(TensorDict({OBSERVATION: obs}, td.batch_size)).get(ACTION)
            action = out.clone() if action is None else action
            action[self.slot_fold == fold] = out[self.slot_fold == fold]
        td.set(ACTION, action)
        return td


def fold_models(runs_dir: str | Path, ids: list[str], obs_dim: int, action_spec) -> tuple[list, list]:
    """Actors and observation normalisers of the ``last`` checkpoint of each fold run under ``runs_dir``
    (keyed by its ``algo.demonstrations.held_out``), in ``ids`` order."""
    by_held_out = {}
    for run_dir in find_runs(runs_dir):
        run_cfg, state = load_run(run_dir, "last")
        by_held_out[OmegaConf.select(run_cfg, "algo.demonstrations.held_out")] = (run_cfg, state)
    missing = [pid for pid in ids if pid not in by_held_out]
    if missing:
        raise FileNotFoundError(f"runs={runs_dir}: no fold run for held-out participant(s) {missing}")
    actors, norms = [], []
    for pid in ids:
        run_cfg, state = by_held_out[pid]
        actors.append(build_policy(run_cfg, state, obs_dim, action_spec, torch.device("cpu")))
        norms.append(state["obs_norm"])
    return actors, norms


def load_participants(directory: Path) -> tuple[Situations, dict[str, dict[str, np.ndarray]]]:
    """The situations and every participant's TOR records from the recorded sets under ``directory``."""
    records, situations = {}, None
    for path in sorted(p for p in directory.iterdir() if (p / METADATA_FILE).is_file()):
        _, metadata = load_demonstrations(path)
        records[metadata["driver"]] = {k: np.asarray(v) for k, v in metadata["tor_records"].items()}
        s = metadata["situations"]
        situations = Situations(tuple(s["counts"]), s["env_seed"], tuple(sorted(s["env_overrides"].items())))
    return situations, records


def compare_all(rollout_records: dict, situations: Situations, human: dict) -> list[FoldComparison]:
    """``compare_fold`` of every participant against the slots of ``rollout_records`` they own."""
    folds = []
    for index in range(len(situations.counts)):
        slots, pid = situations.slots(index), participant_id(index)
        model = {name: value[slots].numpy() for name, value in rollout_records.items()}
        folds.append(compare_fold(pid, model, human[pid]))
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
class StudyArgs:
    participants: str = MISSING
    runs: Optional[str] = None
    out: str = "tor_study/results"
    seed: int = 0
    reaction_factor: float = 2.0
    participants_count: int = 12
    situations: list = field(default_factory=lambda: [45, 75])
    """[min, max] TOR situations per participant (the thesis: 45-75)."""
    road_length_m: Optional[list] = None
    """[min, max] road length of the situations; None: the TOR scenario's."""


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
    directory, out = Path(args.participants), Path(args.out)
    drivers = study_participants(args.participants_count, seed=args.seed)
    if not directory.is_dir() or not any((p / METADATA_FILE).is_file() for p in directory.iterdir()):
        overrides = {} if args.road_length_m is None else {"road_length_m": [float(v) for v in args.road_length_m]}
        situations = study_situations(args.participants_count, args.seed, tuple(args.situations), **overrides)
        record_study_participants(directory, drivers, situations, seed=args.seed)
    situations, human = load_participants(directory)
    env = situations.env()
    results = {}
    again = tor_records(
        drive_situations(participants_policy(env, drivers, situations, seed=args.seed + 1), situations, env)
    )
    slower = drivers.clone()
    slower.reaction_median_s *= args.reaction_factor
    different = tor_records(
        drive_situations(participants_policy(env, slower, situations, seed=args.seed + 2), situations, env)
    )
    checks = {
        "same_drivers_again": compare_all(again, situations, human),
        f"reaction_x{args.reaction_factor:g}": compare_all(different, situations, human),
    }
    if args.runs is not None:
        ids = [participant_id(k) for k in range(len(situations.counts))]
        obs_dim = int(env.observation_spec[OBSERVATION].shape[-1])
        actors, norms = fold_models(args.runs, ids, obs_dim, env.action_spec_unbatched)
        policy = FoldPolicies(actors, norms, situations.slot_participant())
        checks["models"] = compare_all(tor_records(drive_situations(policy, situations, env)), situations, human)
    out.mkdir(parents=True, exist_ok=True)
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
