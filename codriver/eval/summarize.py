"""Summarise a Hydra multirun: per configuration, mean, std and confidence interval of a metric
read back from each run's MCAP file, plus learning curves.

Layout read: ``<multirun dir>/**/<job>/.hydra/{overrides,hydra}.yaml`` + ``<job>/run.mcap`` (a job
dir is named by its number or by ``hydra.job.override_dirname``). A run's configuration label is
its override dirname as Hydra builds it (the run's own ``hydra.job.config.override_dirname``:
exclude keys and separators) with the ``ignore`` keys (default ``seed``) excluded too, so the
label is the sweep folder's name minus ``seed=<n>`` and each group is one configuration over
seeds. A run's value is the mean of the last ``last_n`` finite values of the metric's topic.

The interval of a group's mean is Student's t for fewer than ``T_INTERVAL_MAX_RUNS`` runs (a
percentile bootstrap of two seeds is just [min, max]) and a percentile bootstrap from there on.
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from hydra._internal.config_loader_impl import get_overrides_dirname
from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import MISSING, OmegaConf

from codriver.eval.cli import parse_command_line, usage_error
from codriver.eval.plots import plot_learning_curves
from codriver.eval.statistics import bootstrap_ci, t_ci
from codriver.logger.mcap_logger import MCAPLogger
from codriver.logger.reader import Series, read_scalars, scalar_wall_times_s

DEFAULTS_LABEL = "(defaults)"
X_AXES = {"frames": "frames", "wall_s": "wall time since the run's first log message, s"}
"""What a learning curve runs over (``x=``): the frames a scalar was logged at, or its wall time."""
T_INTERVAL_MAX_RUNS = 10
"""Groups of fewer runs get Student's t interval of the mean; larger ones a percentile bootstrap."""


@dataclass(frozen=True)
class RunResult:
    """One run: its directory, overrides, configuration label, final value and whole curve."""

    run_dir: Path
    overrides: tuple[str, ...]
    config: str
    value: float
    curve: Series


@dataclass(frozen=True)
class ConfigSummary:
    """One configuration over its runs; ``std`` has ddof 1 (NaN for one run), the interval of the
    mean is ``ci_method`` ("t" or "bootstrap", see ``T_INTERVAL_MAX_RUNS``; NaN for one run)."""

    config: str
    n_runs: int
    mean: float
    std: float
    ci_low: float
    ci_high: float
    ci_method: str
    values: tuple[float, ...]


@dataclass
class MultirunSummary:
    metric: str
    last_n: int
    confidence_level: float
    rows: list[ConfigSummary]
    x: str
    runs: list[RunResult]
    skipped: list[tuple[str, str]] = field(default_factory=list)
    """(run dir, reason) of every job dir that gave no value."""

    def table(self) -> str:
        """The summary as an aligned text table."""
        level = f"{100 * self.confidence_level:g}% CI"
        header = ("configuration", "n", "mean", "std", level, "method")
        lines = [
            (
                r.config,
                str(r.n_runs),
                f"{r.mean:.4g}",
                f"{r.std:.4g}",
                f"[{r.ci_low:.4g}, {r.ci_high:.4g}]",
                r.ci_method,
            )
            for r in self.rows
        ]
        widths = [max(len(row[i]) for row in [header, *lines]) for i in range(len(header))]
        out = [
            f"{self.metric} (mean of the last {self.last_n} value(s) per run)",
            "  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)).rstrip(),
        ]
        out += ["  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip() for row in lines]
        out += [f"skipped {run}: {reason}" for run, reason in self.skipped]
        return "\n".join(out)

    def to_dict(self) -> dict:
        """JSON-ready content (NaN as None)."""

        def clean(x):
            if isinstance(x, float):
                return x if math.isfinite(x) else None
            if isinstance(x, list | tuple):
                return [clean(v) for v in x]
            if isinstance(x, dict):
                return {k: clean(v) for k, v in x.items()}
            return x

        return clean(
            {
                "metric": self.metric,
                "last_n": self.last_n,
                "confidence_level": self.confidence_level,
                "configurations": [asdict(r) for r in self.rows],
                "runs": [
                    {"run_dir": str(r.run_dir), "config": r.config, "overrides": list(r.overrides), "value": r.value}
                    for r in self.runs
                ],
                "skipped": [{"run_dir": d, "reason": why} for d, why in self.skipped],
            }
        )

    def write(self, out_dir: str | os.PathLike) -> dict[str, Path]:
        """Write summary.txt, summary.json, summary.csv and learning_curves.png into ``out_dir``."""
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        paths = {"txt": out_dir / "summary.txt", "json": out_dir / "summary.json", "csv": out_dir / "summary.csv"}
        paths["txt"].write_text(self.table() + "\n")
        paths["json"].write_text(json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n")
        with open(paths["csv"], "w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(["configuration", "n_runs", "mean", "std", "ci_low", "ci_high", "ci_method", "values"])
            for r in self.rows:
                writer.writerow(
                    [
                        r.config,
                        r.n_runs,
                        r.mean,
                        r.std,
                        r.ci_low,
                        r.ci_high,
                        r.ci_method,
                        " ".join(repr(v) for v in r.values),
                    ]
                )
        curves: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
        for run in self.runs:
            curves.setdefault(run.config, []).append((run.curve.steps, run.curve.values))
        paths["png"] = plot_learning_curves(
            curves, out_dir / "learning_curves.png", metric=self.metric, xlabel=X_AXES[self.x]
        )
        return paths


def find_runs(multirun_dir: str | os.PathLike) -> list[Path]:
    """Every job directory (one holding ``.hydra/overrides.yaml``) under ``multirun_dir``, sorted."""
    root = Path(multirun_dir)
    if not root.is_dir():
        raise FileNotFoundError(f"multirun directory not found: {root}")
    return sorted(p.parent.parent for p in root.glob("**/.hydra/overrides.yaml"))


def config_label(overrides: Iterable[str], ignore: Sequence[str] = ("seed",), dirname_config=None) -> str:
    """The configuration of a run: Hydra's override dirname of ``overrides`` (``dirname_config``: a
    run's ``hydra.job.config.override_dirname``, its ``exclude_keys`` and separators; default none
    excluded, ``,`` and ``=``) with the ``ignore`` keys excluded as well."""
    item_sep, kv_sep, exclude = ",", "=", []
    if dirname_config is not None:
        item_sep, kv_sep, exclude = dirname_config.item_sep, dirname_config.kv_sep, list(dirname_config.exclude_keys)
    parsed = OverridesParser.create().parse_overrides(list(overrides))
    label = get_overrides_dirname(parsed, exclude_keys=[*exclude, *ignore], item_sep=item_sep, kv_sep=kv_sep)
    return label or DEFAULTS_LABEL


def run_label(run_dir: Path, ignore: Sequence[str] = ("seed",)) -> str:
    """``config_label`` of a job dir, from its ``.hydra/overrides.yaml`` and ``.hydra/hydra.yaml``
    (a run without ``hydra.yaml`` excludes only the ``ignore`` keys)."""
    overrides = [str(o) for o in OmegaConf.load(run_dir / ".hydra" / "overrides.yaml")]
    hydra_file = run_dir / ".hydra" / "hydra.yaml"
    dirname_config = None
    if hydra_file.is_file():
        dirname_config = OmegaConf.select(OmegaConf.load(hydra_file), "hydra.job.config.override_dirname")
    return config_label(overrides, ignore, dirname_config)


def mean_interval(values: np.ndarray, confidence_level: float, n_resamples: int, seed: int) -> tuple[float, float, str]:
    """(low, high, method) of the interval of the mean of ``values`` (at least two)."""
    if values.size < T_INTERVAL_MAX_RUNS:
        ci = t_ci(values, confidence_level=confidence_level)
        return ci.low, ci.high, "t"
    ci = bootstrap_ci(
        values, confidence_level=confidence_level, method="percentile", n_resamples=n_resamples, seed=seed
    )
    return ci.low, ci.high, "bootstrap"


def final_value(values: np.ndarray, last_n: int) -> float:
    """Mean of the last ``last_n`` finite values (NaN if there is none)."""
    finite = values[np.isfinite(values)]
    return float(finite[-last_n:].mean()) if finite.size else math.nan


def summarize_multirun(
    multirun_dir: str | os.PathLike,
    metric: str = "eval/return",
    *,
    last_n: int = 1,
    mcap_name: str = "run.mcap",
    ignore: Sequence[str] = ("seed",),
    confidence_level: float = 0.95,
    n_resamples: int = 9999,
    seed: int = 0,
    x: str = "frames",
) -> MultirunSummary:
    """Group the runs of ``multirun_dir`` by configuration and summarise ``metric`` over each group;
    the learning curves run over ``x`` (``X_AXES``)."""
    if last_n < 1:
        raise ValueError(f"summarize_multirun: last_n={last_n} must be >= 1")
    if x not in X_AXES:
        raise ValueError(f"summarize_multirun: x={x!r}; choose one of {sorted(X_AXES)}")
    topic = MCAPLogger.topic(metric)
    runs: list[RunResult] = []
    skipped: list[tuple[str, str]] = []
    for run_dir in find_runs(multirun_dir):
        overrides = tuple(str(o) for o in OmegaConf.load(run_dir / ".hydra" / "overrides.yaml"))
        mcap_path = run_dir / mcap_name
        if not mcap_path.is_file():
            skipped.append((str(run_dir), f"no {mcap_name}"))
            continue
        series = read_scalars(mcap_path, [topic]).get(topic)
        if series is None:
            skipped.append((str(run_dir), f"no topic {topic} in {mcap_name}"))
            continue
        if x == "wall_s":
            series = Series(scalar_wall_times_s(mcap_path, topic), series.values)
        value = final_value(series.values, last_n)
        if math.isnan(value):
            skipped.append((str(run_dir), f"no finite value on {topic}"))
            continue
        runs.append(RunResult(run_dir, overrides, run_label(run_dir, ignore), value, series))
    rows = []
    for config in sorted({r.config for r in runs}):
        values = np.array([r.value for r in runs if r.config == config])
        if values.size >= 2:
            std = float(values.std(ddof=1))
            low, high, method = mean_interval(values, confidence_level, n_resamples, seed)
        else:
            std = low = high = math.nan
            method = "none"
        rows.append(
            ConfigSummary(
                config, int(values.size), float(values.mean()), std, low, high, method, tuple(float(v) for v in values)
            )
        )
    return MultirunSummary(metric, last_n, confidence_level, rows, x, runs, skipped)


@dataclass
class SummarizeArgs:
    """``codriver-eval summarize <dir> [key=value ...]``."""

    dir: str = MISSING
    metric: str = "eval/return"
    last_n: int = 1
    mcap_name: str = "run.mcap"
    ignore: list[str] = field(default_factory=lambda: ["seed"])
    x: str = "frames"
    out: str | None = None


USAGE = """usage: codriver-eval summarize <multirun dir> [key=value ...]

Per configuration of a Hydra multirun (codriver-train -m ...): mean, std and 95% interval of a
metric over seeds (Student's t below 10 runs, else a percentile bootstrap), read from each run's
run.mcap, plus learning curves. Configurations are labelled like the sweep's job folders (Hydra's
override dirname) without seed. Writes summary.txt, summary.json, summary.csv and
learning_curves.png into out.

keys:
  metric=eval/return   scalar name as logged
  last_n=1             average the last N finite values of each run
  mcap_name=run.mcap   the log file of each job
  ignore=[seed]        override keys that do not define a configuration (besides the run's own
                       hydra.job.config.override_dirname.exclude_keys)
  x=frames             the learning curves' axis: frames | wall_s (wall time since the run's
                       first log message)
  out=<dir>            output directory (default: the multirun dir)

The directory may be one run's: codriver-eval summarize outputs/<date>/<run> metric=eval/lap_time_ratio x=wall_s

example:
  codriver-eval summarize multirun/2026-12-16/10-00-00 metric=eval/laps last_n=3"""


def main(argv: list[str] | None = None) -> int:
    """``codriver-eval summarize``: print the table, write the files; 1 when no run gave a value."""
    example = "codriver-eval summarize multirun/<date>/<time> metric=eval/return"
    args = parse_command_line(
        sys.argv[1:] if argv is None else argv,
        SummarizeArgs,
        prog="codriver-eval summarize",
        positional="dir",
        usage=USAGE,
        example=example,
    )
    if not Path(args.dir).is_dir():
        usage_error("codriver-eval summarize", f"{args.dir} is not a directory", example)
    if args.x not in X_AXES:
        usage_error("codriver-eval summarize", f"x={args.x}: choose one of {', '.join(X_AXES)}", example)
    summary = summarize_multirun(
        args.dir, args.metric, last_n=args.last_n, mcap_name=args.mcap_name, ignore=args.ignore, x=args.x
    )
    print(summary.table())
    paths = summary.write(args.out or args.dir)
    print("wrote " + ", ".join(str(p) for p in paths.values()))
    return 0 if summary.rows else 1


if __name__ == "__main__":
    raise SystemExit(main())
