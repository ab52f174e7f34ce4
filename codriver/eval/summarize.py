"""Summarise a Hydra multirun: per configuration, mean, std and bootstrap interval of a metric
read back from each run's MCAP file, plus learning curves.

Layout read: ``<multirun dir>/**/<job>/.hydra/overrides.yaml`` + ``<job>/run.mcap`` (a job dir
is named by its number or by ``hydra.job.override_dirname``). Runs are grouped by their
overrides minus the ignored keys (default ``seed``), so each group is one configuration over
seeds. A run's value is the mean of the last ``last_n`` finite values of the metric's topic.

Command line: ``python -m codriver.eval.summarize MULTIRUN_DIR [--metric eval/return]``
(``codriver-eval summarize`` calls ``main``).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from codriver.eval.plots import plot_learning_curves
from codriver.eval.statistics import bootstrap_ci
from codriver.logger.mcap_logger import MCAPLogger
from codriver.logger.reader import Series, read_scalars

DEFAULTS_LABEL = "(defaults)"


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
    """One configuration over its runs; ``std`` has ddof 1 (NaN for one run), the interval is a
    percentile bootstrap of the mean (NaN for one run)."""

    config: str
    n_runs: int
    mean: float
    std: float
    ci_low: float
    ci_high: float
    values: tuple[float, ...]


@dataclass
class MultirunSummary:
    metric: str
    last_n: int
    confidence_level: float
    rows: list[ConfigSummary]
    runs: list[RunResult]
    skipped: list[tuple[str, str]] = field(default_factory=list)
    """(run dir, reason) of every job dir that gave no value."""

    def table(self) -> str:
        """The summary as an aligned text table."""
        level = f"{100 * self.confidence_level:g}% CI"
        header = ("configuration", "n", "mean", "std", level)
        lines = [(r.config, str(r.n_runs), f"{r.mean:.4g}", f"{r.std:.4g}", f"[{r.ci_low:.4g}, {r.ci_high:.4g}]")
                 for r in self.rows]
        widths = [max(len(row[i]) for row in [header, *lines]) for i in range(len(header))]
        out = [f"{self.metric} (mean of the last {self.last_n} value(s) per run)",
               "  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)).rstrip()]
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

        return clean({
            "metric": self.metric, "last_n": self.last_n, "confidence_level": self.confidence_level,
            "configurations": [asdict(r) for r in self.rows],
            "runs": [{"run_dir": str(r.run_dir), "config": r.config, "overrides": list(r.overrides),
                      "value": r.value} for r in self.runs],
            "skipped": [{"run_dir": d, "reason": why} for d, why in self.skipped],
        })

    def write(self, out_dir: str | os.PathLike) -> dict[str, Path]:
        """Write summary.txt, summary.json, summary.csv and learning_curves.png into ``out_dir``."""
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        paths = {"txt": out_dir / "summary.txt", "json": out_dir / "summary.json", "csv": out_dir / "summary.csv"}
        paths["txt"].write_text(self.table() + "\n")
        paths["json"].write_text(json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n")
        with open(paths["csv"], "w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(["configuration", "n_runs", "mean", "std", "ci_low", "ci_high", "values"])
            for r in self.rows:
                writer.writerow([r.config, r.n_runs, r.mean, r.std, r.ci_low, r.ci_high,
                                 " ".join(repr(v) for v in r.values)])
        curves: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
        for run in self.runs:
            curves.setdefault(run.config, []).append((run.curve.steps, run.curve.values))
        paths["png"] = plot_learning_curves(curves, out_dir / "learning_curves.png", metric=self.metric)
        return paths


def find_runs(multirun_dir: str | os.PathLike) -> list[Path]:
    """Every job directory (one holding ``.hydra/overrides.yaml``) under ``multirun_dir``, sorted."""
    root = Path(multirun_dir)
    if not root.is_dir():
        raise FileNotFoundError(f"multirun directory not found: {root}")
    return sorted(p.parent.parent for p in root.glob("**/.hydra/overrides.yaml"))


def _override_key(override: str) -> str:
    return override.split("=", 1)[0].lstrip("+~")


def config_label(overrides: Iterable[str], ignore: Sequence[str] = ("seed",)) -> str:
    """The configuration of a run: its overrides minus the ``ignore`` keys, sorted, comma-joined."""
    kept = sorted(o for o in overrides if _override_key(o) not in set(ignore))
    return ",".join(kept) or DEFAULTS_LABEL


def final_value(values: np.ndarray, last_n: int) -> float:
    """Mean of the last ``last_n`` finite values (NaN if there is none)."""
    finite = values[np.isfinite(values)]
    return float(finite[-last_n:].mean()) if finite.size else math.nan


def summarize_multirun(multirun_dir: str | os.PathLike, metric: str = "eval/return", *, last_n: int = 1,
                       mcap_name: str = "run.mcap", ignore: Sequence[str] = ("seed",),
                       confidence_level: float = 0.95, n_resamples: int = 9999, seed: int = 0) -> MultirunSummary:
    """Group the runs of ``multirun_dir`` by configuration and summarise ``metric`` over each group."""
    if last_n < 1:
        raise ValueError(f"summarize_multirun: last_n={last_n} must be >= 1")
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
        value = final_value(series.values, last_n)
        if math.isnan(value):
            skipped.append((str(run_dir), f"no finite value on {topic}"))
            continue
        runs.append(RunResult(run_dir, overrides, config_label(overrides, ignore), value, series))
    rows = []
    for config in sorted({r.config for r in runs}):
        values = np.array([r.value for r in runs if r.config == config])
        if values.size >= 2:
            ci = bootstrap_ci(values, confidence_level=confidence_level, method="percentile",
                              n_resamples=n_resamples, seed=seed)
            std, low, high = float(values.std(ddof=1)), ci.low, ci.high
        else:
            std = low = high = math.nan
        rows.append(ConfigSummary(config, int(values.size), float(values.mean()), std, low, high,
                                  tuple(float(v) for v in values)))
    return MultirunSummary(metric, last_n, confidence_level, rows, runs, skipped)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="codriver-eval summarize", description=__doc__.splitlines()[0])
    parser.add_argument("multirun_dir", type=Path)
    parser.add_argument("--metric", default="eval/return", help="scalar name as logged (default eval/return)")
    parser.add_argument("--last-n", type=int, default=1, help="average the last N values of each run")
    parser.add_argument("--mcap-name", default="run.mcap")
    parser.add_argument("--ignore", nargs="*", default=["seed"], help="override keys that do not define a "
                        "configuration (default: seed)")
    parser.add_argument("--out", type=Path, help="output directory (default: MULTIRUN_DIR)")
    args = parser.parse_args(argv)
    summary = summarize_multirun(args.multirun_dir, args.metric, last_n=args.last_n, mcap_name=args.mcap_name,
                                 ignore=args.ignore)
    print(summary.table())
    paths = summary.write(args.out or args.multirun_dir)
    print("wrote " + ", ".join(str(p) for p in paths.values()))
    return 0 if summary.rows else 1


if __name__ == "__main__":
    raise SystemExit(main())
