"""codriver-bench ppo: PPO frames per second, collection and updates together, of codriver-train's
on-policy loop against Stable-Baselines3 PPO on the same batched env, in the same run.

    codriver-bench ppo                                  # B = 256, T = 32, 5 interleaved rounds
    codriver-bench ppo --num-envs 64,256 --json ppo.json
    codriver-bench ppo --compile network=lane_change    # Hydra overrides reach both sides

Both sides read one composed ``conf/train.yaml`` (``collector.num_envs`` = B,
``collector.steps_per_env`` = T and any overrides given):

- codriver: ``OnPolicyTrainer`` built from that config, stepped through its own loop
  (``Trainer.batches()``: TorchRL ``Collector`` over the env with ``ObservationNorm`` and
  ``RewardSum``; ``update``: GAE, ``epochs`` passes of minibatches of ``PPOLoss``), without the
  evaluations and checkpoints of ``Trainer.run``.
- SB3: ``PPO("MlpPolicy")`` on ``VecMonitor(SB3VecEnv(DrivingVectorEnv(env)))``, the same
  ``make_env`` env from the same config and seed, through the Gymnasium vector adapter; NumPy
  at every step is how SB3 talks to any env, so it is part of the peer's cost.
  ``n_steps`` = T, ``batch_size`` = minibatch, ``n_epochs``, gamma, lambda, clip range, value
  clip range, entropy and value coefficients, gradient-norm clip, advantage normalisation and the
  linear learning-rate decay come from ``algo``; ``net_arch`` = dict(pi=network.actor,
  vf=network.critic), activation, orthogonal init and initial log-std from ``network``.

Differences that remain: codriver's actor is a tanh-squashed Gaussian (SB3's PPO offers only an
unsquashed Gaussian with clipped actions), codriver's critic runs in the update (once per
observation, plus the next observations of done and last steps; SB3's runs at every collection
step), and codriver normalises observations with a frozen ``ObservationNorm`` (SB3 gets raw
observations, which is cheaper for SB3).

Each side runs ``--warmup`` untimed iterations (collector construction, compilation, allocator
warm-up); then ``--rounds`` rounds each run both sides for ``--slice-s`` seconds (at least one
iteration), in alternating order (``codriver.bench.interleave``), so a load that other processes
put on the machine falls on both alike. A side's frames/s is its median slice rate, the ratio the
median over rounds of the per-round ratios. Per iteration the time splits into the env
(``step_and_maybe_reset`` of the torch env; for SB3 also the adapter's NumPy conversion), the rest
of the collection (policy, collector or rollout buffer, GAE for SB3) and the update (GAE for
codriver, the epochs of minibatches); ``gae`` and ``optimizer_step`` report those two wherever the
side spends them. Both sides use ``--threads``
torch threads; where other processes share the cores, take ``--threads 1`` (two spinning OpenMP
threads on a shared 2-core machine slowed both sides several-fold and unevenly). The printed
"foreign cores" is the median load other processes put on the machine during a side's slices.
``--json FILE`` writes every figure.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from dataclasses import asdict, dataclass, field

import torch
from hydra import compose, initialize_config_module
from hydra.utils import instantiate
from omegaconf import DictConfig

from codriver.bench.interleave import Slice, interleave, median_ratio, side_summary
from codriver.config import register
from codriver.networks import ACTIVATIONS


def train_config(
    num_envs: int,
    steps: int,
    frames: int,
    *,
    compile_env: bool,
    device: str,
    minibatch_size: int | None,
    epochs: int | None,
    overrides: list[str],
) -> DictConfig:
    """``conf/train.yaml`` composed for a benchmark of ``frames`` frames of B x T batches.

    ``minibatch_size`` None keeps ``algo.minibatch_size`` unless one batch is smaller, then takes a
    quarter of the batch (four minibatches per epoch).
    """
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
    if epochs is not None:
        base.append(f"algo.epochs={epochs}")
    with initialize_config_module("codriver.conf", version_base="1.3"):
        cfg = compose("train", overrides=base + list(overrides))
        if cfg.algo.family != "on_policy":
            raise ValueError(f"codriver-bench ppo benchmarks PPO; algo={cfg.algo.name} is {cfg.algo.family}")
        batch = num_envs * steps
        if minibatch_size is None and cfg.algo.minibatch_size > batch:
            minibatch_size = max(batch // 4, 1)
        if minibatch_size is not None:
            cfg = compose("train", overrides=base + list(overrides) + [f"algo.minibatch_size={minibatch_size}"])
    if batch % cfg.algo.minibatch_size:
        raise ValueError(
            f"algo.minibatch_size={cfg.algo.minibatch_size} must divide the batch of "
            f"{num_envs} x {steps} = {batch} frames (SB3 would otherwise train on a short last minibatch)"
        )
    return cfg


def sb3_ppo_kwargs(cfg: DictConfig) -> dict:
    """Stable-Baselines3 ``PPO`` arguments matching ``cfg``'s algo, network and collector."""
    from stable_baselines3.common.utils import LinearSchedule

    algo, loss, net = cfg.algo, cfg.algo.loss, cfg.network
    if net.shared:
        raise ValueError(
            f"network.shared={list(net.shared)}: SB3's MlpPolicy has no shared trunk layers "
            "(net_arch sets separate pi and vf MLPs); benchmark a network without shared layers"
        )
    return {
        "n_steps": cfg.collector.steps_per_env,
        "batch_size": algo.minibatch_size,
        "n_epochs": algo.epochs,
        "gamma": algo.gamma,
        "gae_lambda": algo.gae_lambda,
        "clip_range": loss.clip_epsilon,
        "clip_range_vf": loss.clip_value,
        "ent_coef": loss.entropy_coeff,
        "vf_coef": loss.critic_coeff,
        "max_grad_norm": algo.max_grad_norm,
        "normalize_advantage": loss.normalize_advantage,
        "learning_rate": LinearSchedule(algo.lr, algo.lr_end, end_fraction=1.0),
        "policy_kwargs": {
            "net_arch": {"pi": list(net.actor), "vf": list(net.critic)},
            "activation_fn": ACTIVATIONS[net.activation],
            "ortho_init": net.orthogonal_init,
            "log_std_init": net.log_std_init,
        },
    }


class CallTimer:
    """Wall seconds spent in ``obj.<name>(...)`` (wrapped on the instance) since the last ``take()``."""

    def __init__(self, obj, name: str):
        self.seconds = 0.0
        inner = getattr(obj, name)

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


@dataclass
class SideResult:
    """Per timed iteration: seconds of collection (with its env share) and of the update, and the
    seconds of GAE and of the optimiser steps wherever the side spends them."""

    frames_per_iteration: int
    collect_s: list[float] = field(default_factory=list)
    env_s: list[float] = field(default_factory=list)
    torch_env_s: list[float] = field(default_factory=list)
    update_s: list[float] = field(default_factory=list)
    gae_s: list[float] = field(default_factory=list)
    optimizer_s: list[float] = field(default_factory=list)
    setup_s: float = 0.0
    warmup_s: float = 0.0

    def add(
        self, collect_s: float, env_s: float, torch_env_s: float, update_s: float, gae_s: float, optimizer_s: float
    ) -> None:
        self.collect_s.append(collect_s)
        self.env_s.append(env_s)
        self.torch_env_s.append(torch_env_s)
        self.update_s.append(update_s)
        self.gae_s.append(gae_s)
        self.optimizer_s.append(optimizer_s)

    def breakdown_ms(self) -> dict[str, float]:
        """Mean milliseconds per iteration of each part (``gae`` and ``optimizer_step`` lie inside
        ``update`` for codriver; SB3's GAE lies inside ``policy_and_collection``)."""
        n = len(self.collect_s)
        env, torch_env = sum(self.env_s) / n, sum(self.torch_env_s) / n
        collect, update = sum(self.collect_s) / n, sum(self.update_s) / n
        return {
            "torch_env": 1e3 * torch_env,
            "env_adapter": 1e3 * (env - torch_env),
            "policy_and_collection": 1e3 * (collect - env),
            "update": 1e3 * update,
            "total": 1e3 * (collect + update),
            "gae": 1e3 * sum(self.gae_s) / n,
            "optimizer_step": 1e3 * sum(self.optimizer_s) / n,
        }

    def summary(self, slices: list[Slice], side: str) -> dict:
        interleaved = side_summary(slices, side)
        return {
            "fps": interleaved["median_rate"],
            "ms_per_iteration": {k: round(v, 1) for k, v in self.breakdown_ms().items()},
            "foreign_cores": interleaved["median_foreign_cores"],
            "slices": interleaved,
            **asdict(self),
        }


class _Side:
    """One side of the benchmark: ``__call__`` runs one iteration, records it in ``result`` and
    returns its frames."""

    result: SideResult

    def warmup(self) -> None:
        """One untimed iteration (collector construction, compilation, allocator warm-up)."""
        t0 = time.perf_counter()
        self()
        for name in ("collect_s", "env_s", "torch_env_s", "update_s", "gae_s", "optimizer_s"):
            getattr(self.result, name).pop()
        self.result.warmup_s += time.perf_counter() - t0


class CodriverSide(_Side):
    """codriver's on-policy loop, one iteration per call: ``Trainer.batches()`` and ``Trainer.update``
    (as ``Trainer.run``, without its evaluations and checkpoints)."""

    def __init__(self, cfg: DictConfig, run_dir: str):
        from codriver.training import trainer_class

        t0 = time.perf_counter()
        self.trainer = trainer_class(cfg.algo.family)(cfg, run_dir)
        self.env_timer = CallTimer(self.trainer.env, "step_and_maybe_reset")
        self.gae_timer = CallTimer(self.trainer.loss, "estimate_advantage")
        self.optimizer_timer = CallTimer(self.trainer.optimizer, "step")
        self.batches = self.trainer.batches()
        self.result = SideResult(cfg.collector.num_envs * cfg.collector.steps_per_env, setup_s=time.perf_counter() - t0)

    def __call__(self) -> int:
        t0 = time.perf_counter()
        batch = next(self.batches)
        t_batch = time.perf_counter()
        self.trainer.update(batch)
        self.trainer.episode_stats(batch)
        t_done = time.perf_counter()
        env_s = self.env_timer.take()
        self.result.add(
            t_batch - t0, env_s, env_s, t_done - t_batch, self.gae_timer.take(), self.optimizer_timer.take()
        )
        return self.result.frames_per_iteration

    def close(self) -> None:
        self.batches.close()


class SB3Side(_Side):
    """SB3 ``PPO`` on the same env through ``DrivingVectorEnv`` and ``SB3VecEnv``, one rollout and
    one ``train()`` per call (``learn(n_steps x B, reset_num_timesteps=False)``)."""

    def __init__(self, cfg: DictConfig):
        from stable_baselines3 import PPO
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
        self.model = PPO(
            "MlpPolicy", VecMonitor(adapter), seed=cfg.seed, device=str(env.device), verbose=0, **sb3_ppo_kwargs(cfg)
        )
        self.model.set_logger(Logger(folder=None, output_formats=[]))  # SB3's default makes a folder in the temp dir
        self.gae_timer = CallTimer(self.model.rollout_buffer, "compute_returns_and_advantage")
        self.optimizer_timer = CallTimer(self.model.policy.optimizer, "step")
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

    def __call__(self) -> int:
        frames = self.result.frames_per_iteration
        t0 = time.perf_counter()
        self.model.learn(total_timesteps=frames, callback=self.callback, reset_num_timesteps=False)
        t_end = time.perf_counter()
        start, end = self.marks
        gae_s = self.gae_timer.take()  # at the rollout's end, before _on_rollout_end
        self.result.add(
            end - t0,
            self.adapter_timer.take(),
            self.torch_env_timer.take(),
            t_end - end,
            gae_s,
            self.optimizer_timer.take(),
        )
        return frames

    def close(self) -> None:
        self.model.env.close()


def run_ppo_bench(args) -> dict:
    torch.set_num_threads(args.threads)
    import stable_baselines3

    report: dict = {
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
    for num_envs in args.num_envs:
        cfg = train_config(
            num_envs,
            args.steps,
            COLLECTOR_FRAMES,
            compile_env=args.compile,
            device=args.device,
            minibatch_size=args.minibatch_size,
            epochs=args.epochs,
            overrides=args.overrides,
        )
        with tempfile.TemporaryDirectory() as run_dir:
            sides = {"codriver": CodriverSide(cfg, run_dir), "sb3": SB3Side(cfg)}
            try:
                for side in sides.values():
                    for _ in range(args.warmup):
                        side.warmup()
                slices = interleave(sides, args.rounds, args.slice_s)
            finally:
                for side in sides.values():
                    side.close()
        summaries = {name: side.result.summary(slices, name) for name, side in sides.items()}
        for name in sides:
            print(_line(name, num_envs, summaries[name], sides[name].result), flush=True)
        report["cases"][str(num_envs)] = {
            "num_envs": num_envs,
            "frames_per_iteration": num_envs * args.steps,
            "minibatch_size": cfg.algo.minibatch_size,
            "epochs": cfg.algo.epochs,
            "network": {
                "actor": list(cfg.network.actor),
                "critic": list(cfg.network.critic),
                "activation": cfg.network.activation,
            },
            **summaries,
            "ratio": round(median_ratio(slices, "codriver", "sb3"), 2),
        }
    print_table(report)
    return report


COLLECTOR_FRAMES = 10**12
"""``total_frames`` of the benchmarked config: the interleaved rounds, not the collector, end the run
(it enters only the learning-rate decay, which then stays near ``algo.lr``)."""


def _line(side: str, num_envs: int, summary: dict, r: SideResult) -> str:
    ms = r.breakdown_ms()
    return (
        f"B={num_envs:>5} {side:>8}: {summary['fps']:>9.0f} frames/s (median slice); per iteration "
        f"{ms['total']:.0f} ms = env {ms['torch_env'] + ms['env_adapter']:.0f} + policy/collection "
        f"{ms['policy_and_collection']:.0f} + update {ms['update']:.0f} (GAE {ms['gae']:.0f}, optimiser "
        f"{ms['optimizer_step']:.0f}); setup {r.setup_s:.1f} s, warm-up {r.warmup_s:.1f} s; "
        f"foreign load {summary['foreign_cores']} cores"
    )


def print_table(report: dict) -> None:
    head = (
        f"{'B':>5} {'T':>3} {'minibatch':>9} {'epochs':>6} | {'codriver frames/s':>17} | {'SB3 frames/s':>12} "
        f"| {'ratio':>6}"
    )
    print("\n" + head + "\n" + "-" * len(head))
    for case in report["cases"].values():
        print(
            f"{case['num_envs']:>5} {report['steps_per_env']:>3} {case['minibatch_size']:>9} {case['epochs']:>6} | "
            f"{case['codriver']['fps']:>17,.0f} | {case['sb3']['fps']:>12,.0f} | {case['ratio']:>6.2f}"
        )
    parts = ("torch_env", "env_adapter", "policy_and_collection", "update", "gae", "optimizer_step", "total")
    head = f"{'B':>5} {'side':>8} | " + " ".join(f"{p:>21}" for p in parts) + " | foreign cores"
    print("\nms per iteration\n" + head + "\n" + "-" * len(head))
    for case in report["cases"].values():
        for side in ("codriver", "sb3"):
            ms = case[side]["ms_per_iteration"]
            print(
                f"{case['num_envs']:>5} {side:>8} | "
                + " ".join(f"{ms[p]:>21.1f}" for p in parts)
                + f" | {case[side]['foreign_cores']}"
            )
    print(
        f"threads={report['threads']} device={report['device']} compile={report['compile']} (both sides step "
        f"the same env); ratio = median over {report['rounds']} interleaved rounds of codriver frames/s / SB3 "
        f"frames/s"
    )


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _non_negative(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def _num_envs(text: str) -> list[int]:
    return [_positive(b) for b in text.split(",")]


HELP = "PPO frames/s (collection + updates) of codriver-train vs Stable-Baselines3 PPO on the same env"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``codriver-bench ppo`` (also used by ``codriver.bench``'s dispatcher)."""
    parser.add_argument("--num-envs", type=_num_envs, default=[256], help="B, comma-separated for several cases")
    parser.add_argument("--steps", type=_positive, default=32, help="T: steps per env per rollout")
    parser.add_argument("--rounds", type=_positive, default=5, help="interleaved rounds (one slice per side each)")
    parser.add_argument(
        "--slice-s", type=float, default=2.0, help="seconds per slice (at least one iteration per slice)"
    )
    parser.add_argument("--warmup", type=_non_negative, default=1, help="untimed iterations first")
    parser.add_argument(
        "--minibatch-size",
        type=_positive,
        default=None,
        help="default: algo.minibatch_size, or B x T / 4 if a batch is smaller",
    )
    parser.add_argument("--epochs", type=_positive, default=None, help="default: algo.epochs")
    parser.add_argument("--threads", type=_positive, default=2, help="torch CPU threads, both sides")
    parser.add_argument("--device", default="cpu")
    parser.add_argument(
        "--compile",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="torch.compile the env's step (both sides step the same env)",
    )
    parser.add_argument("--json", default=None, help="also write every figure to this JSON file")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides of conf/train.yaml, e.g. network=lane_change")


def run(args: argparse.Namespace) -> dict:
    """Run the benchmark of parsed ``args``, print the tables, write ``--json``; returns the report."""
    report = run_ppo_bench(args)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=2)
        print(f"wrote {args.json}")
    return report


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="codriver-bench ppo", description=HELP)
    add_arguments(parser)
    run(parser.parse_args(argv))


if __name__ == "__main__":
    main()
