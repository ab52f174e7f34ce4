"""What the training-loop benchmarks (``codriver-bench ppo``, ``codriver-bench td3``) share: the
composed ``conf/train.yaml``, timers on the calls a loop makes, a side's per-iteration record, the
interleaved run of the two sides over every batch size, the per-part table and the common options.

A side is a callable running one training iteration (collect one batch of B x T frames, update on
it) that records the seconds of each part of it in ``result`` and returns its frames; the sides
of one batch size run in interleaved slices (``codriver.bench.interleave``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import torch
from hydra import compose, initialize_config_module
from hydra.utils import instantiate
from omegaconf import DictConfig
from torchrl.envs import EnvBase

from codriver.bench.interleave import Slice, interleave, median_ratio, side_summary
from codriver.config import register

COLLECTOR_FRAMES = 10**12
"""``total_frames`` of a benchmarked config: the interleaved rounds, not the collector, end the run
(it enters only the schedules, learning rate or exploration, which then stay near their start)."""


def compose_train(
    num_envs: int, steps: int, *, compile_env: bool, device: str, overrides: list[str], frames: int = COLLECTOR_FRAMES
) -> DictConfig:
    """``conf/train.yaml`` for a benchmark of B x T batches (``collector.num_envs`` = ``num_envs``,
    ``collector.steps_per_env`` = ``steps``), without logger or progress bar; ``overrides`` last."""
    register()
    base = [
        f"collector.num_envs={num_envs}",
        f"collector.steps_per_env={steps}",
        f"total_frames={frames}",
        f"env.compile={compile_env}",
        f"device={device}",
        "logger=none",
        "progress.enabled=false",
    ]
    with initialize_config_module("codriver.conf", version_base="1.3"):
        return compose("train", overrides=base + list(overrides))


class CallTimer:
    """Wall seconds spent in ``obj.<name>(...)`` since the last ``take()``: the attribute is wrapped
    on the instance (or module) until ``restore()``; as a context manager, for the ``with`` block."""

    def __init__(self, obj, name: str):
        self.seconds = 0.0
        self._obj, self._name = obj, name
        self._own = name in vars(obj)  # an attribute of obj itself (a module's function), not its class's
        inner = self._inner = getattr(obj, name)

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return inner(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - t0

        setattr(obj, name, timed)

    def take(self) -> float:
        seconds, self.seconds = self.seconds, 0.0
        return seconds

    def restore(self) -> None:
        """Put the unwrapped attribute back."""
        if self._own:
            setattr(self._obj, self._name, self._inner)
        else:
            delattr(self._obj, self._name)

    def __enter__(self) -> CallTimer:
        return self

    def __exit__(self, *exc) -> None:
        self.restore()


@dataclass
class SideResult:
    """Per timed iteration, the seconds of each named part (``add``; the JSON names them ``<part>_s``)
    and, where a side counts them, its gradient steps (``updates``)."""

    frames_per_iteration: int
    seconds: dict[str, list[float]] = field(default_factory=dict)
    updates: list[int] = field(default_factory=list)
    setup_s: float = 0.0
    warmup_s: float = 0.0

    def add(self, updates: int | None = None, **seconds: float) -> None:
        if self.seconds and set(seconds) != set(self.seconds):
            raise KeyError(f"parts {sorted(seconds)} differ from the recorded {sorted(self.seconds)}")
        for part, s in seconds.items():
            self.seconds.setdefault(part, []).append(s)
        if updates is not None:
            self.updates.append(updates)

    def drop_last(self) -> None:
        for values in self.seconds.values():
            values.pop()
        if self.updates:
            self.updates.pop()

    def mean_s(self) -> dict[str, float]:
        """Mean seconds per iteration of every part."""
        return {part: sum(values) / len(values) for part, values in self.seconds.items()}

    def summary(self, slices: list[Slice], side: str, breakdown_ms: dict[str, float]) -> dict:
        interleaved = side_summary(slices, side)
        return {
            "fps": interleaved["median_rate"],
            "ms_per_iteration": {k: round(v, 1) for k, v in breakdown_ms.items()},
            "foreign_cores": interleaved["median_foreign_cores"],
            "slices": interleaved,
            "frames_per_iteration": self.frames_per_iteration,
            **{f"{part}_s": values for part, values in self.seconds.items()},
            **({"updates": self.updates} if self.updates else {}),
            "setup_s": self.setup_s,
            "warmup_s": self.warmup_s,
        }


class Side:
    """One side of a loop benchmark: ``__call__`` runs one iteration, records it in ``result`` and
    returns its frames."""

    result: SideResult

    def __call__(self) -> int:
        raise NotImplementedError

    def warmup(self, iterations: int = 1) -> None:
        """``iterations`` untimed iterations (collector construction, compilation, allocator warm-up)."""
        t0 = time.perf_counter()
        for _ in range(iterations):
            self()
            self.result.drop_last()
        self.result.warmup_s += time.perf_counter() - t0

    def close(self) -> None:
        """Release the side's env and workers."""


class FloorSide(Side):
    """The arithmetic any implementation of a matched update must do, as a side of its own in the
    interleaved rounds: ``passes()`` runs one iteration's forward and backward passes of plain MLPs
    of the trained networks' sizes (no distributions, loss terms, optimiser or replay around them);
    its one part is ``update``. Its time per iteration is a case's ``update_floor_ms`` and
    ``ratio_bound`` = SB3's iteration / (codriver's env + the floor) is the highest ratio a codriver
    loop stepping the same env could reach with a free collection and an update at the floor
    (``add_floor``)."""

    def __init__(self, frames_per_iteration: int):
        self.result = SideResult(frames_per_iteration)

    def passes(self) -> None:
        raise NotImplementedError

    def warmup(self, iterations: int = 1) -> None:
        """One untimed iteration at most: a loop side's warm-up may also fill a replay buffer."""
        super().warmup(min(iterations, 1))

    def __call__(self) -> int:
        t0 = time.perf_counter()
        self.passes()
        self.result.add(update=time.perf_counter() - t0)
        return self.result.frames_per_iteration

    def breakdown_ms(self) -> dict[str, float]:
        update = 1e3 * self.result.mean_s()["update"]
        return {"update": update, "total": update}


def floor_mlp(net, in_features: int, out_features: int, cells: list[int], device: str) -> torch.nn.Module:
    """A plain MLP ``in -> cells -> out`` with ``net``'s (a ``network`` config) activation."""
    from codriver.networks import NetworkSpec

    spec = NetworkSpec(activation=net.activation, orthogonal_init=False)
    return spec.mlp(in_features, out_features, list(cells), 1.0).to(device)


def add_floor(case: dict, floor: str = "floor") -> None:
    """A case's ``update_floor_ms`` and ``ratio_bound`` from its sides' summaries (``floor``: the
    ``FloorSide``'s name)."""
    floor_ms = case[floor]["ms_per_iteration"]["update"]
    env_ms = case["codriver"]["ms_per_iteration"]["torch_env"]
    case["update_floor_ms"] = round(floor_ms, 1)
    case["ratio_bound"] = round(case["sb3"]["ms_per_iteration"]["total"] / (env_ms + floor_ms), 2)


def floor_line(num_envs: int, summary: dict) -> str:
    return f"B={num_envs:>5}    floor: the networks' forward and backward passes {summary['fps']:>9.0f} frames/s"


def print_floors(report: dict) -> None:
    for case in report["cases"].values():
        print(
            f"B={case['num_envs']}: update floor {case['update_floor_ms']:.0f} ms per iteration (the networks' "
            f"forward and backward passes alone); ratio bound {case['ratio_bound']:.2f} (SB3's iteration / "
            "codriver's env + floor)"
        )


class TrainerSide(Side):
    """codriver's loop of ``cfg``: its ``Trainer``, its ``batches()`` and a timer on its env's step."""

    def __init__(self, cfg: DictConfig, run_dir: str):
        from codriver.training import trainer_class

        t0 = time.perf_counter()
        self.trainer = trainer_class(cfg.algo.family)(cfg, run_dir)
        self.env_timer = CallTimer(self.trainer.env, "step_and_maybe_reset")
        self.batches = self.trainer.batches()
        self.result = SideResult(cfg.collector.num_envs * cfg.collector.steps_per_env, setup_s=time.perf_counter() - t0)

    def collect(self):
        """The next batch, counted as ``Trainer.run`` counts it (the schedules read the frames)."""
        batch = next(self.batches)
        self.trainer.iteration += 1
        self.trainer.frames += self.trainer.frames_in(batch)
        return batch

    def close(self) -> None:
        self.batches.close()


class SB3LoopSide(Side):
    """Stable-Baselines3 ``algorithm("MlpPolicy", ...)`` on ``cfg``'s env through ``DrivingVectorEnv``
    and ``SB3VecEnv`` (timers on both steps), one rollout and one ``train()`` per ``learn_iteration``
    (``learn(B x T, reset_num_timesteps=False)``); ``kwargs_of(env)`` gives the algorithm's arguments."""

    def __init__(self, cfg: DictConfig, algorithm, kwargs_of: Callable[[EnvBase], dict]):
        from stable_baselines3.common.callbacks import BaseCallback
        from stable_baselines3.common.logger import Logger
        from stable_baselines3.common.vec_env import VecMonitor

        from codriver.envs.gym import DrivingVectorEnv
        from codriver.envs.sb3 import SB3VecEnv

        t0 = time.perf_counter()
        env = instantiate(cfg.env)
        self.torch_env_timer = CallTimer(env, "step_and_maybe_reset")
        adapter = SB3VecEnv(DrivingVectorEnv(env))
        self.adapter_timer = CallTimer(adapter, "step_wait")
        self.model = algorithm(
            "MlpPolicy", VecMonitor(adapter), seed=cfg.seed, device=str(env.device), verbose=0, **kwargs_of(env)
        )
        self.model.set_logger(Logger(folder=None, output_formats=[]))  # SB3's default makes a folder in the temp dir
        self.result = SideResult(cfg.collector.num_envs * cfg.collector.steps_per_env, setup_s=time.perf_counter() - t0)
        self.marks: list[float] = []
        marks = self.marks

        class Marks(BaseCallback):
            def _on_rollout_start(self) -> None:
                marks[:] = [time.perf_counter()]

            def _on_rollout_end(self) -> None:
                marks.append(time.perf_counter())

            def _on_step(self) -> bool:
                return True

        self.callback = Marks()

    def learn_iteration(self) -> tuple[float, float]:
        """One rollout and its update: (seconds to the rollout's end, seconds of the update)."""
        t0 = time.perf_counter()
        self.model.learn(
            total_timesteps=self.result.frames_per_iteration, callback=self.callback, reset_num_timesteps=False
        )
        t_end = time.perf_counter()
        _, end = self.marks
        return end - t0, t_end - end

    def close(self) -> None:
        self.model.env.close()


def run_sides(
    make_sides: Callable[[str], dict[str, Side]], warmup: int, rounds: int, slice_s: float
) -> tuple[dict[str, Side], list[Slice]]:
    """Build the sides (in a temporary run directory), warm each up, run the interleaved rounds."""
    with tempfile.TemporaryDirectory() as run_dir:
        sides = make_sides(run_dir)
        try:
            for side in sides.values():
                side.warmup(warmup)
            slices = interleave(sides, rounds, slice_s)
        finally:
            for side in sides.values():
                side.close()
    return sides, slices


def run_cases(
    args: argparse.Namespace,
    config_of: Callable[[int], DictConfig],
    sides_of: Callable[[DictConfig, str], dict[str, Side]],
    breakdown_ms: Callable[[Side], dict[str, float]],
    line: Callable[[str, int, dict], str],
    case_of: Callable[[DictConfig], dict],
    warmup_of: Callable[[DictConfig], int] | None = None,
) -> dict:
    """Every batch size of ``args.num_envs``: its config, its sides (warmed up for ``warmup_of(cfg)``
    iterations, by default ``args.warmup``) in interleaved rounds, a printed ``line`` per side; the
    report holds per case ``case_of(cfg)``, the sides' summaries and the median ratio, and with a
    ``floor`` side (``FloorSide``) its ``update_floor_ms`` and ``ratio_bound``."""
    torch.set_num_threads(args.threads)
    report = base_report(args)
    for num_envs in args.num_envs:
        cfg = config_of(num_envs)
        warmup = args.warmup if warmup_of is None else warmup_of(cfg)
        sides, slices = run_sides(lambda run_dir, cfg=cfg: sides_of(cfg, run_dir), warmup, args.rounds, args.slice_s)
        floors = {name for name, side in sides.items() if isinstance(side, FloorSide)}
        summaries = {
            name: side.result.summary(slices, name, side.breakdown_ms() if name in floors else breakdown_ms(side))
            for name, side in sides.items()
        }
        for name, summary in summaries.items():
            print(floor_line(num_envs, summary) if name in floors else line(name, num_envs, summary), flush=True)
        report["cases"][str(num_envs)] = {
            "num_envs": num_envs,
            "frames_per_iteration": num_envs * args.steps,
            **case_of(cfg),
            **summaries,
            "ratio": ratio(slices),
        }
        for name in floors:
            add_floor(report["cases"][str(num_envs)], name)
    return report


def line_of(side: str, num_envs: int, summary: dict, parts: str) -> str:
    """One side's printed figures: frames/s, the ``parts`` of an iteration, setup, warm-up and load."""
    return (
        f"B={num_envs:>5} {side:>8}: {summary['fps']:>9.0f} frames/s (median slice); per iteration "
        f"{summary['ms_per_iteration']['total']:.0f} ms = {parts}; setup {summary['setup_s']:.1f} s, warm-up "
        f"{summary['warmup_s']:.1f} s; foreign load {summary['foreign_cores']} cores"
    )


def base_report(args: argparse.Namespace) -> dict:
    """The versions, machine and options every loop benchmark's JSON starts with."""
    import stable_baselines3

    return {
        "torch": torch.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "python": platform.python_version(),
        "nproc": os.cpu_count(),
        "threads": args.threads,
        "device": args.device,
        "compile": args.compile,
        "steps_per_env": args.steps,
        "rounds": args.rounds,
        "slice_s": args.slice_s,
        "warmup": args.warmup,
        "overrides": args.overrides,
        "cases": {},
    }


def ratio(slices: list[Slice]) -> float:
    """Median over rounds of codriver frames/s / SB3 frames/s."""
    return round(median_ratio(slices, "codriver", "sb3"), 2)


def print_tables(report: dict, columns: dict[str, Callable[[dict], str]], parts: tuple[str, ...], note: str) -> None:
    """The frames/s table (B, T, the bench's ``columns`` of a case, both sides' frames/s, the ratio),
    then the milliseconds per iteration of ``parts`` for every case and side with the foreign load."""
    columns = {
        "B": lambda case: str(case["num_envs"]),
        "T": lambda case: str(report["steps_per_env"]),
        **columns,
        "codriver frames/s": lambda case: f"{case['codriver']['fps']:,.0f}",
        "SB3 frames/s": lambda case: f"{case['sb3']['fps']:,.0f}",
        "ratio": lambda case: f"{case['ratio']:.2f}",
    }
    rows = [[cell(case) for cell in columns.values()] for case in report["cases"].values()]
    widths = [max(len(name), *(len(row[i]) for row in rows)) for i, name in enumerate(columns)]
    head = " | ".join(f"{name:>{w}}" for name, w in zip(columns, widths))
    print("\n" + head + "\n" + "-" * len(head))
    for row in rows:
        print(" | ".join(f"{cell:>{w}}" for cell, w in zip(row, widths)))
    head = f"{'B':>5} {'side':>8} | " + " ".join(f"{p:>7}" for p in parts) + " | foreign cores"
    print("\nms per iteration\n" + head + "\n" + "-" * len(head))
    for case in report["cases"].values():
        for side in ("codriver", "sb3"):
            ms = case[side]["ms_per_iteration"]
            print(
                f"{case['num_envs']:>5} {side:>8} | "
                + " ".join(f"{ms[p]:>{max(len(p), 7)}.1f}" for p in parts)
                + f" | {case[side]['foreign_cores']}"
            )
    print(
        f"threads={report['threads']} device={report['device']} compile={report['compile']} (both sides step "
        f"the same env{note}); ratio = median over {report['rounds']} interleaved rounds of codriver frames/s / "
        "SB3 frames/s"
    )


def positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def non_negative(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def num_envs_list(text: str) -> list[int]:
    return [positive(b) for b in text.split(",")]


def add_common_arguments(parser: argparse.ArgumentParser, num_envs: int, steps: int) -> None:
    """The options both loop benchmarks take (B and T defaults differ)."""
    parser.add_argument("--num-envs", type=num_envs_list, default=[num_envs], help="B, comma-separated for several")
    parser.add_argument("--steps", type=positive, default=steps, help="T: steps per env per rollout")
    parser.add_argument("--rounds", type=positive, default=5, help="interleaved rounds (one slice per side each)")
    parser.add_argument(
        "--slice-s", type=float, default=2.0, help="seconds per slice (at least one iteration per slice)"
    )
    parser.add_argument("--warmup", type=non_negative, default=1, help="untimed iterations first")
    parser.add_argument("--threads", type=positive, default=2, help="torch CPU threads, both sides")
    parser.add_argument("--device", default="cpu")
    parser.add_argument(
        "--compile",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="torch.compile the env's step (both sides step the same env)",
    )
    parser.add_argument("--json", default=None, help="also write every figure to this JSON file")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides of conf/train.yaml, e.g. network=lane_change")


def write_json(report: dict, path: str | None) -> None:
    if path:
        with open(path, "w") as f:
            json.dump(report, f, indent=2)
        print(f"wrote {path}")


def cli(prog: str, description: str, add_arguments, run, argv=None) -> None:
    """A benchmark's own command line (``python -m codriver.bench.<name>``)."""
    parser = argparse.ArgumentParser(prog=prog, description=description)
    add_arguments(parser)
    run(parser.parse_args(argv))
