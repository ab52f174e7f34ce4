"""Evaluation of a trained run on the overtaking scenario's test layouts (Hug-DRL's five test
scenarios), as a Hydra callback, so every job of a study's multirun evaluates its own policy as
soon as it has trained: ``hydra.callbacks.test_layouts`` in ``conf/experiment/hug_drl_study.yaml``.

Each layout writes ``<run dir>/eval/<layout>/summary.json`` (``codriver.eval.evaluate``), which
``codriver-eval hug-study`` reads.
"""

from __future__ import annotations

import logging
from pathlib import Path

from hydra.core.utils import JobReturn, JobStatus
from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from codriver.config import EvaluateSchema

log = logging.getLogger("codriver.train")
SUMMARY_FILE = "summary.json"


def layout_summary_path(run_dir: str | Path, layout: str) -> Path:
    """Where the evaluation of ``run_dir`` on ``layout`` writes its summary."""
    return Path(run_dir) / "eval" / layout / SUMMARY_FILE


def evaluate_layouts(
    run_dir: str | Path,
    layouts: list[str],
    *,
    episodes: int,
    max_steps: int,
    seed: int,
    which: str = "last",
    plots: bool = True,
) -> dict[str, dict]:
    """Evaluate the policy of ``run_dir`` (checkpoint ``which``) deterministically on each overtaking
    layout (``env.layout``); returns {layout: summary record}. ``plots``: each layout's episodes.png."""
    from codriver.eval.evaluate import run_evaluation

    records = {}
    for layout in layouts:
        cfg = OmegaConf.structured(EvaluateSchema)
        cfg.merge_with(
            {
                "checkpoint": str(run_dir),
                "which": which,
                "episodes": episodes,
                "max_steps": max_steps,
                "seed": seed,
                "scenes": 0,
                "plots": plots,
                "video_episodes": 0,
                "env_overrides": {"layout": layout, "compile": False},
                "out": str(layout_summary_path(run_dir, layout).parent),
            }
        )
        records[layout] = run_evaluation(cfg)
    return records


class TestLayoutsCallback(Callback):
    """After each successful training job, evaluate its run on ``layouts`` (``plots``: each layout's
    episodes.png; the study's report reads only the summaries)."""

    def __init__(
        self, layouts: list[str], episodes: int = 8, max_steps: int = 1000, seed: int = 12345, plots: bool = True
    ) -> None:
        if not layouts:
            raise ValueError("hydra.callbacks.test_layouts.layouts is empty")
        self.layouts = list(layouts)
        self.episodes, self.max_steps, self.seed, self.plots = episodes, max_steps, seed, plots

    def on_job_end(self, config: DictConfig, job_return: JobReturn, **kwargs) -> None:
        if job_return.status != JobStatus.COMPLETED:
            return
        run_dir = job_return.hydra_cfg.hydra.runtime.output_dir
        evaluate_layouts(
            run_dir, self.layouts, episodes=self.episodes, max_steps=self.max_steps, seed=self.seed, plots=self.plots
        )
        log.info("evaluated %s on %s", run_dir, ", ".join(self.layouts))
