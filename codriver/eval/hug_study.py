"""``codriver-eval hug-study <multirun dir>``: the comparison of Hug-DRL's Experiment A (Wu et al.) from
a ``+experiment=hug_drl_study`` multirun, side by side with the paper.

The study runs both forms of the guidance loss (``algo.loss.form``: the paper's eqs. 8-9 and the
authors' released code, ``HugTD3Loss``); a run's arm is its method (``algo.name``) and its form.
Vanilla TD3 (no guidance loss) and HI-RL (guidance loss off, ``weighting: none``) have no form:
their runs are shared by both forms as they are. Per form, per method, over its seeds:
- during training: mean reward per step and episode length (``train/reward_per_step``,
  ``train/episode_length``), mean +- std of each run's mean, and the learning curves (one line
  per method, a +- 1 std band over seeds) against training frames;
- the asymptotic reward: each run's mean reward per step over the last ``asymptote_fraction`` of
  its training batches, with a bootstrap interval over seeds and its % over vanilla TD3
  (100 (m - m_TD3) / |m_TD3|) beside the paper's +31.9 / +14.2 / +7.1 %;
- one-way ANOVA and Welch's ANOVA of the asymptotic rewards over methods, pairwise Welch t-tests
  with Holm-adjusted p-values and Hedges' g;
- interventions started per 1000 training steps and the share of steps the human drove, over the
  whole run and over its last ``asymptote_fraction`` of batches;
- per simulated participant (``participants.json`` of each run, ``codriver.training.participant_tally``):
  its traits, the share of its slots' steps it drove, its interventions per 1000 steps and the
  reward per step of its slots, averaged over the seeds of each guided method;
- success (reached the end) and collision rates on every test layout (``eval/<layout>/summary.json``
  written by ``codriver.eval.test_layouts``);
- the two forms side by side: each method's asymptotic reward and % over TD3 under each form, and a
  Welch t-test of code against paper.

Writes ``study.md``, ``study.json`` and per form ``reward_per_step_<form>.png`` and
``episode_length_<form>.png``.
"""

from __future__ import annotations

import json
import math
import os
import sys
from dataclasses import dataclass
from itertools import combinations
from pathlib import Path

import numpy as np
from omegaconf import MISSING, DictConfig, OmegaConf

from codriver.eval.cli import parse_command_line, usage_error
from codriver.eval.participant_tally import PARTICIPANTS_FILE
from codriver.eval.plots import plot_learning_curves
from codriver.eval.report import aligned_table, format_number
from codriver.eval.statistics import bootstrap_ci, hedges_g, holm_correction, one_way_anova, welch_anova, welch_t_test
from codriver.eval.summarize import find_runs
from codriver.eval.test_layouts import SUMMARY_FILE
from codriver.logger.mcap_logger import MCAPLogger
from codriver.logger.reader import read_scalars

METHODS = ("hug_td3", "iarl_td3", "hirl_td3", "td3")
"""The study's methods in the paper's order; the baseline last."""
BASELINE = "td3"
FORMS = ("paper", "code")
"""The forms of the guidance loss (``HugTD3Loss``), in report order."""
NO_FORM = "any"
"""The report's one group when no run has a form (only TD3 and HI-RL)."""
PAPER_IMPROVEMENT_PCT = {"hug_td3": 31.9, "iarl_td3": 14.2, "hirl_td3": 7.1}
"""Hug-DRL (Wu et al.), Experiment A: asymptotic reward over vanilla TD3, %."""
CURVES = ("train/reward_per_step", "train/episode_length", "train/intervention_starts", "train/intervention_rate")
TRAITS = {
    "reaction_delay_s": "delay s",
    "steering_noise_std": "noise",
    "steering_bias": "bias",
    "miss_prob": "miss",
    "wrong_share": "wrong",
}
"""The participant traits shown in the per-participant table (``ParticipantRanges``), with their headers."""


def run_form(cfg: DictConfig) -> str | None:
    """The form of a run's guidance loss (``algo.loss.form``); None where the run has none: vanilla
    TD3's loss, and ``HugTD3Loss`` with ``weighting: none`` (HI-RL), which ignores its form."""
    loss = cfg.algo.get("loss") or {}
    form = loss.get("form")
    return None if form is None or loss.get("weighting") == "none" else str(form)


@dataclass
class StudyRun:
    """One trained run: its method, form (None: shared by both), seed, training curves {metric:
    (frames, values)}, its test layout summaries {layout: mean metrics} and its participants' rows
    (``participants.json``; None without simulated participants)."""

    run_dir: Path
    method: str
    seed: int
    curves: dict[str, tuple[np.ndarray, np.ndarray]]
    layouts: dict[str, dict[str, float]]
    form: str | None = None
    participants: dict | None = None

    def curve(self, metric: str) -> tuple[np.ndarray, np.ndarray]:
        empty = np.zeros(0)
        return self.curves.get(metric, (empty, empty))

    def mean_of(self, metric: str, last_fraction: float = 1.0) -> float:
        """Mean of ``metric`` over the last ``last_fraction`` of the batches (NaN batches left out)."""
        values = self.curve(metric)[1]
        values = values[np.isfinite(values)]
        if not values.size:
            return math.nan
        return float(values[-max(1, math.ceil(last_fraction * values.size)) :].mean())

    def asymptotic_reward(self, fraction: float) -> float:
        """Mean reward per step over the last ``fraction`` of the training batches."""
        return self.mean_of("train/reward_per_step", fraction)

    def interventions_per_1k_steps(self) -> float:
        """Interventions started per 1000 training frames (episodes may outlast a short run, so not
        per episode)."""
        frames, starts = self.curve("train/intervention_starts")
        if not starts.size or not frames[-1]:
            return math.nan
        return float(1000.0 * np.nansum(starts) / frames[-1])

    def human_share(self, last_fraction: float = 1.0) -> float:
        """The share of training steps the human drove (the mean of the batches' ``intervention_rate``,
        batches of one size) over the last ``last_fraction`` of the batches."""
        return self.mean_of("train/intervention_rate", last_fraction)


def load_study(multirun_dir: str | os.PathLike, mcap_name: str = "run.mcap") -> tuple[list[StudyRun], list[str]]:
    """The runs of a study multirun, and a line per job that could not be read."""
    runs, skipped = [], []
    topics = [MCAPLogger.topic(metric) for metric in CURVES]
    for run_dir in find_runs(multirun_dir):
        cfg = OmegaConf.load(run_dir / ".hydra" / "config.yaml")
        mcap = run_dir / mcap_name
        if not mcap.is_file() or not (run_dir / "checkpoints" / "last.pt").is_file():
            skipped.append(f"{run_dir}: not finished (no {mcap_name} or checkpoints/last.pt)")
            continue
        series = read_scalars(mcap, topics)
        curves = {
            metric: (np.asarray(series[topic].steps, np.float64), np.asarray(series[topic].values, np.float64))
            for metric, topic in zip(CURVES, topics)
            if topic in series
        }
        layouts = {}
        for summary in sorted((run_dir / "eval").glob(f"*/{SUMMARY_FILE}")):
            record = json.loads(summary.read_text())
            layouts[summary.parent.name] = {k: (math.nan if v is None else v) for k, v in record["mean"].items()}
        participants_file = run_dir / PARTICIPANTS_FILE
        participants = json.loads(participants_file.read_text()) if participants_file.is_file() else None
        runs.append(StudyRun(run_dir, str(cfg.algo.name), int(cfg.seed), curves, layouts, run_form(cfg), participants))
    return runs, skipped


def _mean_std(values: list[float]) -> tuple[float, float]:
    x = np.asarray([v for v in values if math.isfinite(v)], np.float64)
    if not x.size:
        return math.nan, math.nan
    return float(x.mean()), float(x.std(ddof=1)) if x.size > 1 else math.nan


def _cell(mean: float, std: float) -> str:
    return format_number(mean) if not math.isfinite(std) else f"{format_number(mean)} ± {format_number(std)}"


def _pct_cell(mean: float, std: float) -> str:
    """A share as a percentage, one decimal."""
    if not math.isfinite(mean):
        return ""
    return f"{100 * mean:.1f} %" if not math.isfinite(std) else f"{100 * mean:.1f} ± {100 * std:.1f} %"


def _ordered(names) -> list[str]:
    names = set(names)
    return [m for m in METHODS if m in names] + sorted(names - set(METHODS))


def study_forms(runs: list[StudyRun]) -> list[str]:
    """The forms the runs were trained with, in report order; ``[NO_FORM]`` when none has one."""
    forms = {r.form for r in runs} - {None}
    return [f for f in FORMS if f in forms] + sorted(forms - set(FORMS)) or [NO_FORM]


def form_runs(runs: list[StudyRun], form: str) -> list[StudyRun]:
    """The runs of ``form``, and the shared runs (no form: TD3, HI-RL)."""
    return [r for r in runs if r.form in (form, None)]


def participant_report(runs: list[StudyRun]) -> list[dict]:
    """Per simulated participant (keyed by population seed and id), over the runs that hold their
    ``participants.json``: the traits and, per run, the share of its slots' steps it drove, the
    interventions it started per 1000 of those steps and their reward per step; mean +- std over runs."""
    people: dict[tuple, dict] = {}
    for run in runs:
        if run.participants is None:
            continue
        seed = run.participants.get("population_seed")
        for row in run.participants["participants"]:
            steps = row["steps"]
            person = people.setdefault(
                (seed, row["id"]),
                {"population_seed": seed, "id": row["id"], **{t: row.get(t, math.nan) for t in TRAITS}, "_runs": []},
            )
            person["_runs"].append(
                {
                    "human_share": row["human_steps"] / steps if steps else math.nan,
                    "interventions_per_1k_steps": 1000.0 * row["interventions"] / steps if steps else math.nan,
                    "reward_per_step": row["reward"] / steps if steps else math.nan,
                }
            )
    report = []
    for key in sorted(people, key=lambda k: (str(k[0]), k[1])):
        person = people[key]
        per_run = person.pop("_runs")
        person["runs"] = len(per_run)
        for name in ("human_share", "interventions_per_1k_steps", "reward_per_step"):
            person[name] = _mean_std([r[name] for r in per_run])
        report.append(person)
    return report


def arm_report(runs: list[StudyRun], *, asymptote_fraction: float, seed: int = 0) -> dict:
    """The comparison of the methods of ``runs`` (one form): per method and the tests."""
    methods = _ordered(r.method for r in runs)
    by_method = {m: [r for r in runs if r.method == m] for m in methods}
    asymptotic = {m: [r.asymptotic_reward(asymptote_fraction) for r in rs] for m, rs in by_method.items()}
    report: dict = {"methods": {}, "tests": {}}
    baseline_mean = _mean_std(asymptotic.get(BASELINE, []))[0]
    for m, rs in by_method.items():
        values = [v for v in asymptotic[m] if math.isfinite(v)]
        mean, std = _mean_std(values)
        interval = None
        if len(values) >= 2:
            ci = bootstrap_ci(values, method="percentile", n_resamples=9999, seed=seed)
            interval = [ci.low, ci.high]
        over_td3 = 100.0 * (mean - baseline_mean) / abs(baseline_mean) if m != BASELINE and baseline_mean else None
        report["methods"][m] = {
            "shared": all(r.form is None for r in rs),
            "seeds": sorted(r.seed for r in rs),
            "reward_per_step": _mean_std([r.mean_of("train/reward_per_step") for r in rs]),
            "episode_length": _mean_std([r.mean_of("train/episode_length") for r in rs]),
            "asymptotic_reward": [mean, std],
            "asymptotic_reward_ci95": interval,
            "asymptotic_reward_per_seed": asymptotic[m],
            "over_td3_pct": over_td3 if over_td3 is None or math.isfinite(over_td3) else None,
            "paper_over_td3_pct": PAPER_IMPROVEMENT_PCT.get(m),
            "interventions_per_1k_steps": _mean_std([r.interventions_per_1k_steps() for r in rs]),
            "human_share": _mean_std([r.human_share() for r in rs]),
            "human_share_late": _mean_std([r.human_share(asymptote_fraction) for r in rs]),
            "layouts": {
                layout: {
                    "success": _mean_std(
                        [r.layouts[layout].get("reached_end", math.nan) for r in rs if layout in r.layouts]
                    ),
                    "collision": _mean_std(
                        [r.layouts[layout].get("collision", math.nan) for r in rs if layout in r.layouts]
                    ),
                }
                for layout in sorted({name for r in rs for name in r.layouts})
            },
            "participants": participant_report(rs),
        }
    testable = {m: [v for v in asymptotic[m] if math.isfinite(v)] for m in methods}
    testable = {m: v for m, v in testable.items() if len(v) >= 2}
    if len(testable) >= 2:
        groups = list(testable.values())
        report["tests"]["anova"] = one_way_anova(*groups).__dict__
        report["tests"]["welch_anova"] = welch_anova(*groups).__dict__
        pairs = list(combinations(testable, 2))
        results = [welch_t_test(testable[a], testable[b]) for a, b in pairs]
        adjusted = holm_correction([r.p_value for r in results]).p_adjusted
        report["tests"]["pairwise"] = [
            {
                "a": a,
                "b": b,
                "difference": r.mean_difference,
                "t": r.statistic,
                "df": r.df,
                "p": r.p_value,
                "p_holm": float(p_holm),
                "hedges_g": hedges_g(testable[a], testable[b]),
            }
            for (a, b), r, p_holm in zip(pairs, results, adjusted)
        ]
    return report


def form_comparison(forms: dict[str, dict]) -> list[dict]:
    """Per method, its asymptotic reward and % over TD3 under each form side by side, and where it
    was trained in both "code" and "paper" forms a Welch t-test of code - paper and Hedges' g."""
    rows = []
    for m in _ordered(m for report in forms.values() for m in report["methods"]):
        arms = {f: report["methods"][m] for f, report in forms.items() if m in report["methods"]}
        row = {
            "method": m,
            "shared": all(arm["shared"] for arm in arms.values()),
            "asymptotic_reward": {f: arm["asymptotic_reward"] for f, arm in arms.items()},
            "over_td3_pct": {f: arm["over_td3_pct"] for f, arm in arms.items()},
            "paper_over_td3_pct": PAPER_IMPROVEMENT_PCT.get(m),
        }
        per_seed = {
            f: [v for v in arms[f]["asymptotic_reward_per_seed"] if math.isfinite(v)] for f in FORMS if f in arms
        }
        if not row["shared"] and len(per_seed) == 2 and min(map(len, per_seed.values())) >= 2:
            test = welch_t_test(per_seed["code"], per_seed["paper"])
            row["code_vs_paper"] = {
                "difference": test.mean_difference,
                "t": test.statistic,
                "df": test.df,
                "p": test.p_value,
                "hedges_g": hedges_g(per_seed["code"], per_seed["paper"]),
            }
        rows.append(row)
    return rows


def study_report(runs: list[StudyRun], *, asymptote_fraction: float = 0.2, seed: int = 0) -> dict:
    """Every number of the comparison as a JSON-ready dict (see the module docstring): per form
    (``forms``), the per-method comparison with the shared runs (TD3, HI-RL) in each, and the forms
    side by side (``form_comparison``)."""
    if not 0 < asymptote_fraction <= 1:
        raise ValueError(f"asymptote_fraction must lie in (0, 1], got {asymptote_fraction}")
    forms = {
        form: arm_report(form_runs(runs, form), asymptote_fraction=asymptote_fraction, seed=seed)
        for form in study_forms(runs)
    }
    return {"asymptote_fraction": asymptote_fraction, "forms": forms, "form_comparison": form_comparison(forms)}


def _arm_markdown(report: dict, asymptote_fraction: float, mark_shared: bool) -> list[str]:
    methods = report["methods"]
    pct = asymptote_fraction * 100
    rows = []
    for m, r in methods.items():
        over = "" if r["over_td3_pct"] is None else f"{r['over_td3_pct']:+.1f} %"
        paper = "" if r["paper_over_td3_pct"] is None else f"+{r['paper_over_td3_pct']:.1f} %"
        ci = (
            ""
            if r["asymptotic_reward_ci95"] is None
            else "[{}, {}]".format(*map(format_number, r["asymptotic_reward_ci95"]))
        )
        rows.append(
            [
                m + (" (shared)" if mark_shared and r["shared"] else ""),
                str(len(r["seeds"])),
                _cell(*r["reward_per_step"]),
                _cell(*r["episode_length"]),
                _cell(*r["asymptotic_reward"]),
                ci,
                over,
                paper,
                _cell(*r["interventions_per_1k_steps"]),
                _pct_cell(*r["human_share"]),
                _pct_cell(*r["human_share_late"]),
            ]
        )
    header = ["method", "seeds", "reward/step", "episode length", f"asymptotic reward (last {pct:g} %)",
              "95% bootstrap CI", "vs TD3", "paper vs TD3", "interventions/1k steps", "human share of steps",
              f"human share (last {pct:g} %)"]  # fmt: skip
    lines = [aligned_table(header, rows), ""]
    tests = report["tests"]
    if tests:
        lines += ["Asymptotic reward across methods:", ""]
        for name in ("anova", "welch_anova"):
            t = tests[name]
            lines.append(
                f"- {'one-way ANOVA' if name == 'anova' else 'Welch ANOVA'}: F({t['df_between']:.0f}, "
                f"{t['df_within']:.2f}) = {t['statistic']:.3f}, p = {t['p_value']:.4g}, eta^2 = {t['eta_squared']:.3f}"
            )
        lines += ["", "Pairwise Welch t-tests (Holm-adjusted p) and Hedges' g:", ""]
        rows = [
            [
                f"{p['a']} - {p['b']}",
                format_number(p["difference"]),
                f"{p['t']:.3f}",
                f"{p['df']:.2f}",
                f"{p['p']:.4g}",
                f"{p['p_holm']:.4g}",
                f"{p['hedges_g']:.3f}",
            ]  # fmt: skip
            for p in tests["pairwise"]
        ]
        lines += [aligned_table(["pair", "difference", "t", "df", "p", "p (Holm)", "Hedges' g"], rows), ""]
    layouts = sorted({layout for r in methods.values() for layout in r["layouts"]})
    if layouts:
        lines += ["Test layouts: success / collision rate (mean ± std over seeds):", ""]
        rows = [
            [m]
            + [
                f"{_cell(*r['layouts'][layout]['success'])} / {_cell(*r['layouts'][layout]['collision'])}"
                if layout in r["layouts"]
                else ""
                for layout in layouts
            ]
            for m, r in methods.items()
        ]
        lines += [aligned_table(["method", *layouts], rows), ""]
    return lines


def _participants_markdown(report: dict) -> list[str]:
    """One row per participant, per guided method: human share of its steps / interventions per 1k
    steps / reward per step (means over seeds)."""
    guided = {m: r["participants"] for m, r in report["methods"].items() if r["participants"]}
    if not guided:
        return []
    people = {(p["population_seed"], p["id"]): p for rows in guided.values() for p in rows}
    by_method = {m: {(p["population_seed"], p["id"]): p for p in rows} for m, rows in guided.items()}
    rows = []
    for key in sorted(people, key=lambda k: (str(k[0]), k[1])):
        person = people[key]
        cells = [str(person["id"]), *(f"{person[t]:.3f}" for t in TRAITS)]
        for m in guided:
            p = by_method[m].get(key)
            cells.append(
                ""
                if p is None
                else f"{100 * p['human_share'][0]:.1f} % / {format_number(p['interventions_per_1k_steps'][0])}"
                f" / {format_number(p['reward_per_step'][0])}"
            )
        rows.append(cells)
    seeds = sorted({str(k[0]) for k in people})
    return [
        f"Per participant (population seed {', '.join(seeds)}), per method: human share of its slots' steps / "
        "interventions per 1k steps / reward per step, means over seeds:",
        "",
        aligned_table(["participant", *TRAITS.values(), *guided], rows),
        "",
    ]


def markdown(report: dict) -> str:
    """The report's tables as Markdown: the forms side by side, then each form's comparison."""
    fraction = report["asymptote_fraction"]
    forms = list(report["forms"])
    lines = []
    if len(forms) > 1:
        title = f"asymptotic reward, last {fraction * 100:g} %, mean ± std over seeds"
        lines += [f"## The forms side by side ({title})", ""]
        rows = []
        for row in report["form_comparison"]:
            cells = [row["method"] + (" (shared)" if row["shared"] else "")]
            for f in forms:
                over = row["over_td3_pct"].get(f)
                reward = "" if f not in row["asymptotic_reward"] else _cell(*row["asymptotic_reward"][f])
                cells += [reward, "" if over is None else f"{over:+.1f} %"]
            test = row.get("code_vs_paper")
            cells.append("" if test is None else f"{test['p']:.4g} (g {test['hedges_g']:.2f})")
            cells.append("" if row["paper_over_td3_pct"] is None else f"+{row['paper_over_td3_pct']:.1f} %")
            rows.append(cells)
        header = ["method", *(c for f in forms for c in (f"reward ({f})", f"vs TD3 ({f})"))]
        lines += [aligned_table([*header, "code - paper: Welch p", "paper vs TD3"], rows), ""]
    for form, arm in report["forms"].items():
        shared = " (shared: the same runs in every form)" if len(forms) > 1 else ""
        lines += [f"## Form: {form}, mean ± std over seeds{shared}", ""]
        lines += _arm_markdown(arm, fraction, mark_shared=len(forms) > 1)
        lines += _participants_markdown(arm)
    return "\n".join(lines)


def write_study(runs: list[StudyRun], report: dict, out: str | os.PathLike) -> dict[str, Path]:
    """study.md, study.json and per form the two learning-curve figures under ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"md": out / "study.md", "json": out / "study.json"}
    paths["md"].write_text(markdown(report) + "\n")
    paths["json"].write_text(json.dumps(report, indent=2, allow_nan=True) + "\n")
    for form, arm in report["forms"].items():
        members = form_runs(runs, form)
        for metric in ("train/reward_per_step", "train/episode_length"):
            curves = {m: [r.curve(metric) for r in members if r.method == m] for m in arm["methods"]}
            name = f"{metric.split('/')[-1]}_{form}"
            paths[name] = plot_learning_curves(curves, out / f"{name}.png", metric=f"{metric} ({form} form)")
    return paths


@dataclass
class StudyArgs:
    """``codriver-eval hug-study <multirun dir> [key=value ...]``."""

    dir: str = MISSING
    asymptote_fraction: float = 0.2
    mcap_name: str = "run.mcap"
    out: str | None = None
    seed: int = 0


USAGE = """usage: codriver-eval hug-study <multirun dir> [key=value ...]

The Hug-DRL comparison of a codriver-train +experiment=hug_drl_study multirun, per form of the
guidance loss (paper, code; TD3 and HI-RL runs shared by both) and the forms side by side: reward
per step and episode length during training, asymptotic reward and its % over vanilla TD3 beside
the paper's, ANOVA, Welch ANOVA, pairwise Welch t-tests (Holm) with Hedges' g, interventions per
1000 steps and the human's share of steps, per simulated participant, success and collision rates
per test layout, learning curves. Writes study.md, study.json, reward_per_step_<form>.png and
episode_length_<form>.png into out.

keys:
  asymptote_fraction=0.2   the share of the last training batches the asymptotic reward averages
  mcap_name=run.mcap       the log file of each job
  out=<dir>                output directory (default: the multirun dir)
  seed=0                   seeds the bootstrap

example:
  codriver-eval hug-study multirun/2026-12-17/02-00-00"""


def main(argv: list[str] | None = None) -> int:
    """Print the tables, write the files; 1 when no run could be read."""
    example = "codriver-eval hug-study multirun/<date>/<time>"
    args = parse_command_line(
        sys.argv[1:] if argv is None else argv, StudyArgs, prog="codriver-eval hug-study", positional="dir",
        usage=USAGE, example=example,
    )  # fmt: skip
    if not Path(args.dir).is_dir():
        usage_error("codriver-eval hug-study", f"{args.dir} is not a directory", example)
    runs, skipped = load_study(args.dir, args.mcap_name)
    for line in skipped:
        print(f"skipped {line}")
    if not runs:
        print(f"codriver-eval hug-study: no readable run under {args.dir}")
        return 1
    report = study_report(runs, asymptote_fraction=args.asymptote_fraction, seed=args.seed)
    print(markdown(report))
    paths = write_study(runs, report, args.out or args.dir)
    print("wrote " + ", ".join(str(p) for p in paths.values()))
    return 0
