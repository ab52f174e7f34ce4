"""``codriver-eval hug-study <multirun dir>``: the comparison of Hug-DRL's Experiment A (Wu et al.) from
a ``+experiment=hug_drl_study`` multirun, side by side with the paper.

Per method (the run's ``algo.name``), over its seeds:
- during training: mean reward per step and episode length (``train/reward_per_step``,
  ``train/episode_length``), mean +- std of each run's mean, and the learning curves (one line
  per method, a +- 1 std band over seeds) against training frames;
- the asymptotic reward: each run's mean reward per step over the last ``asymptote_fraction`` of
  its training batches, with a bootstrap interval over seeds and its % over vanilla TD3
  (100 (m - m_TD3) / |m_TD3|) beside the paper's +31.9 / +14.2 / +7.1 %;
- one-way ANOVA and Welch's ANOVA of the asymptotic rewards over methods, pairwise Welch t-tests
  with Holm-adjusted p-values and Hedges' g;
- interventions started per 1000 training steps and the share of steps the human drove;
- success (reached the end) and collision rates on every test layout (``eval/<layout>/summary.json``
  written by ``codriver.eval.test_layouts``).

Writes ``study.md``, ``study.json``, ``reward_per_step.png`` and ``episode_length.png``.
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
from omegaconf import MISSING, OmegaConf

from codriver.eval.cli import parse_command_line, usage_error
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
PAPER_IMPROVEMENT_PCT = {"hug_td3": 31.9, "iarl_td3": 14.2, "hirl_td3": 7.1}
"""Hug-DRL (Wu et al.), Experiment A: asymptotic reward over vanilla TD3, %."""
LAYOUT_RATES = {"success": "reached_end", "collision": "collision"}
"""Rates per test layout: the share of episodes that reached the end, that ended in a collision."""
CURVES = ("train/reward_per_step", "train/episode_length", "train/intervention_starts", "train/intervention_rate")


@dataclass
class StudyRun:
    """One trained run: its method, seed, training curves {metric: (frames, values)} and its test
    layout summaries {layout: mean metrics}."""

    run_dir: Path
    method: str
    seed: int
    curves: dict[str, tuple[np.ndarray, np.ndarray]]
    layouts: dict[str, dict[str, float]]

    def curve(self, metric: str) -> tuple[np.ndarray, np.ndarray]:
        empty = np.zeros(0)
        return self.curves.get(metric, (empty, empty))

    def mean_of(self, metric: str) -> float:
        values = self.curve(metric)[1]
        values = values[np.isfinite(values)]
        return float(values.mean()) if values.size else math.nan

    def asymptotic_reward(self, fraction: float) -> float:
        """Mean reward per step over the last ``fraction`` of the training batches."""
        values = self.curve("train/reward_per_step")[1]
        values = values[np.isfinite(values)]
        if not values.size:
            return math.nan
        return float(values[-max(1, math.ceil(fraction * values.size)) :].mean())

    def interventions_per_1k_steps(self) -> float:
        """Interventions started per 1000 training frames (episodes may outlast a short run, so not
        per episode)."""
        frames, starts = self.curve("train/intervention_starts")
        if not starts.size or not frames[-1]:
            return math.nan
        return float(1000.0 * np.nansum(starts) / frames[-1])

    def guided_share(self) -> float:
        """The share of training steps the human drove (mean of the batches' ``intervention_rate``)."""
        return self.mean_of("train/intervention_rate")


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
        runs.append(StudyRun(run_dir, str(cfg.algo.name), int(cfg.seed), curves, layouts))
    return runs, skipped


def _mean_std(values: list[float]) -> tuple[float, float]:
    x = np.asarray([v for v in values if math.isfinite(v)], np.float64)
    if not x.size:
        return math.nan, math.nan
    return float(x.mean()), float(x.std(ddof=1)) if x.size > 1 else math.nan


def _layout_rate(runs: list[StudyRun], layout: str, key: str) -> tuple[float, float]:
    return _mean_std([r.layouts[layout].get(key, math.nan) for r in runs if layout in r.layouts])


def _cell(mean: float, std: float) -> str:
    return format_number(mean) if not math.isfinite(std) else f"{format_number(mean)} ± {format_number(std)}"


def study_report(runs: list[StudyRun], *, asymptote_fraction: float = 0.2, seed: int = 0) -> dict:
    """Every number of the comparison as a JSON-ready dict (see the module docstring)."""
    if not 0 < asymptote_fraction <= 1:
        raise ValueError(f"asymptote_fraction must lie in (0, 1], got {asymptote_fraction}")
    methods = [m for m in METHODS if any(r.method == m for r in runs)]
    methods += sorted({r.method for r in runs} - set(methods))
    by_method = {m: [r for r in runs if r.method == m] for m in methods}
    asymptotic = {m: [r.asymptotic_reward(asymptote_fraction) for r in rs] for m, rs in by_method.items()}
    report: dict = {"asymptote_fraction": asymptote_fraction, "methods": {}, "tests": {}}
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
            "seeds": sorted(r.seed for r in rs),
            "reward_per_step": _mean_std([r.mean_of("train/reward_per_step") for r in rs]),
            "episode_length": _mean_std([r.mean_of("train/episode_length") for r in rs]),
            "asymptotic_reward": [mean, std],
            "asymptotic_reward_ci95": interval,
            "asymptotic_reward_per_seed": asymptotic[m],
            "over_td3_pct": over_td3 if over_td3 is None or math.isfinite(over_td3) else None,
            "paper_over_td3_pct": PAPER_IMPROVEMENT_PCT.get(m),
            "interventions_per_1k_steps": _mean_std([r.interventions_per_1k_steps() for r in rs]),
            "guided_share": _mean_std([r.guided_share() for r in rs]),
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


def markdown(report: dict) -> str:
    """The report's tables as Markdown."""
    methods = report["methods"]
    pct = report["asymptote_fraction"] * 100
    lines = ["## Training (mean ± std over seeds)", ""]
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
                m,
                str(len(r["seeds"])),
                _cell(*r["reward_per_step"]),
                _cell(*r["episode_length"]),
                _cell(*r["asymptotic_reward"]),
                ci,
                over,
                paper,
                _cell(*r["interventions_per_1k_steps"]),
                _cell(*r["guided_share"]),
            ]
        )
    header = ["method", "seeds", "reward/step", "episode length", f"asymptotic reward (last {pct:g} %)",
              "95% bootstrap CI", "vs TD3", "paper vs TD3", "interventions/1k steps", "guided share"]  # fmt: skip
    lines += [aligned_table(header, rows), ""]
    tests = report["tests"]
    if tests:
        lines += ["## Asymptotic reward across methods", ""]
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
        lines += ["## Test layouts: success / collision rate (mean ± std over seeds)", ""]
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
    return "\n".join(lines)


def write_study(runs: list[StudyRun], report: dict, out: str | os.PathLike) -> dict[str, Path]:
    """study.md, study.json and the two learning-curve figures under ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"md": out / "study.md", "json": out / "study.json"}
    paths["md"].write_text(markdown(report) + "\n")
    paths["json"].write_text(json.dumps(report, indent=2, allow_nan=True) + "\n")
    for metric in ("train/reward_per_step", "train/episode_length"):
        curves = {m: [r.curve(metric) for r in runs if r.method == m] for m in report["methods"]}
        paths[metric] = plot_learning_curves(curves, out / f"{metric.split('/')[-1]}.png", metric=metric)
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

The Hug-DRL comparison of a codriver-train +experiment=hug_drl_study multirun: reward per step and
episode length during training, asymptotic reward and its % over vanilla TD3 beside the paper's,
ANOVA, Welch ANOVA, pairwise Welch t-tests (Holm) with Hedges' g, interventions per episode,
success and collision rates per test layout, learning curves. Writes study.md, study.json,
reward_per_step.png and episode_length.png into out.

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
