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

A third side, ``floor`` (``NetworkFloorSide``, a ``loop.FloorSide``), times in the same rounds only
the forward and backward passes of the actor's and critic's MLPs over one iteration's minibatches;
its ``update_floor_ms`` and ``ratio_bound`` say how far any loop around those networks could go.
"""

from __future__ import annotations

import argparse
import time

import torch
from omegaconf import DictConfig

from codriver.bench.loop import (
    COLLECTOR_FRAMES,
    CallTimer,
    FloorSide,
    SB3LoopSide,
    SideResult,
    TrainerSide,
    add_common_arguments,
    cli,
    compose_train,
    floor_mlp,
    line_of,
    positive,
    print_floors,
    print_tables,
    run_cases,
    write_json,
)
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
    overrides = ([] if epochs is None else [f"algo.epochs={epochs}"]) + list(overrides)

    def composed(extra: list[str]) -> DictConfig:
        return compose_train(
            num_envs, steps, frames=frames, compile_env=compile_env, device=device, overrides=overrides + extra
        )

    cfg = composed([])
    if cfg.algo.family != "on_policy":
        raise ValueError(f"codriver-bench ppo benchmarks PPO; algo={cfg.algo.name} is {cfg.algo.family}")
    batch = num_envs * steps
    if minibatch_size is None and cfg.algo.minibatch_size > batch:
        minibatch_size = max(batch // 4, 1)
    if minibatch_size is not None:
        cfg = composed([f"algo.minibatch_size={minibatch_size}"])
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


PARTS = ("torch_env", "env_adapter", "policy_and_collection", "update", "gae", "optimizer_step", "total")


def breakdown_ms(result: SideResult) -> dict[str, float]:
    """Mean milliseconds per iteration of each part (``gae`` and ``optimizer_step`` lie inside
    ``update`` for codriver; SB3's GAE lies inside ``policy_and_collection``)."""
    s = result.mean_s()
    return {
        "torch_env": 1e3 * s["torch_env"],
        "env_adapter": 1e3 * (s["env"] - s["torch_env"]),
        "policy_and_collection": 1e3 * (s["collect"] - s["env"]),
        "update": 1e3 * s["update"],
        "total": 1e3 * (s["collect"] + s["update"]),
        "gae": 1e3 * s["gae"],
        "optimizer_step": 1e3 * s["optimizer"],
    }


class CodriverSide(TrainerSide):
    """codriver's on-policy loop, one iteration per call: ``Trainer.batches()`` and ``Trainer.update``
    (as ``Trainer.run``, without its evaluations and checkpoints)."""

    def __init__(self, cfg: DictConfig, run_dir: str):
        super().__init__(cfg, run_dir)
        self.gae_timer = CallTimer(self.trainer.loss, "estimate_advantage")
        self.optimizer_timer = CallTimer(self.trainer.optimizer, "step")

    def __call__(self) -> int:
        t0 = time.perf_counter()
        batch = self.collect()
        t_batch = time.perf_counter()
        self.trainer.update(batch)
        self.trainer.episode_stats(batch)
        t_done = time.perf_counter()
        env_s = self.env_timer.take()
        self.result.add(
            collect=t_batch - t0,
            env=env_s,
            torch_env=env_s,
            update=t_done - t_batch,
            gae=self.gae_timer.take(),
            optimizer=self.optimizer_timer.take(),
        )
        return self.result.frames_per_iteration


class SB3Side(SB3LoopSide):
    """SB3 ``PPO`` on the same env, one rollout and one ``train()`` per call."""

    def __init__(self, cfg: DictConfig):
        from stable_baselines3 import PPO

        super().__init__(cfg, PPO, lambda env: sb3_ppo_kwargs(cfg))
        self.gae_timer = CallTimer(self.model.rollout_buffer, "compute_returns_and_advantage")
        self.optimizer_timer = CallTimer(self.model.policy.optimizer, "step")

    def __call__(self) -> int:
        collect_s, update_s = self.learn_iteration()
        self.result.add(
            collect=collect_s,
            env=self.adapter_timer.take(),
            torch_env=self.torch_env_timer.take(),
            update=update_s,
            gae=self.gae_timer.take(),  # at the rollout's end, before _on_rollout_end
            optimizer=self.optimizer_timer.take(),
        )
        return self.result.frames_per_iteration


class NetworkFloorSide(FloorSide):
    """PPO's floor: ``algo.epochs`` x (B x T / ``algo.minibatch_size``) forward and backward passes of
    MLPs of ``cfg.network``'s actor (out: loc and scale) and critic (out: one value) sizes on a
    minibatch of ``obs_dim`` random observations."""

    def __init__(self, cfg: DictConfig, obs_dim: int, action_dim: int):
        frames = cfg.collector.num_envs * cfg.collector.steps_per_env
        super().__init__(frames)
        net = cfg.network
        self.actor = floor_mlp(net, obs_dim, 2 * action_dim, list(net.actor), cfg.device)
        self.critic = floor_mlp(net, obs_dim, 1, list(net.critic), cfg.device)
        self.observations = torch.randn(cfg.algo.minibatch_size, obs_dim, device=cfg.device)
        self.passes_per_iteration = cfg.algo.epochs * (frames // cfg.algo.minibatch_size)

    def passes(self) -> None:
        for _ in range(self.passes_per_iteration):
            (self.actor(self.observations).sum() + self.critic(self.observations).sum()).backward()


def run(args: argparse.Namespace) -> dict:
    """Run the benchmark of parsed ``args``, print the tables, write ``--json``; returns the report."""

    def config_of(num_envs: int) -> DictConfig:
        return train_config(
            num_envs,
            args.steps,
            COLLECTOR_FRAMES,
            compile_env=args.compile,
            device=args.device,
            minibatch_size=args.minibatch_size,
            epochs=args.epochs,
            overrides=args.overrides,
        )

    def case_of(cfg: DictConfig) -> dict:
        net = cfg.network
        return {
            "minibatch_size": cfg.algo.minibatch_size,
            "epochs": cfg.algo.epochs,
            "network": {
                "actor": list(net.actor),
                "critic": list(net.critic),
                "activation": net.activation,
                "precision": net.precision,
            },
            "compile_update": cfg.algo.compile_update,
        }

    def sides_of(cfg: DictConfig, run_dir: str) -> dict:
        codriver = CodriverSide(cfg, run_dir)
        floor = NetworkFloorSide(cfg, codriver.trainer.obs_dim, codriver.trainer.action_spec.shape[-1])
        return {"codriver": codriver, "sb3": SB3Side(cfg), "floor": floor}

    report = run_cases(
        args,
        config_of,
        sides_of,
        lambda side: breakdown_ms(side.result),
        _line,
        case_of,
    )
    print_table(report)
    write_json(report, args.json)
    return report


def _line(side: str, num_envs: int, summary: dict) -> str:
    ms = summary["ms_per_iteration"]
    return line_of(
        side,
        num_envs,
        summary,
        f"env {ms['torch_env'] + ms['env_adapter']:.0f} + policy/collection {ms['policy_and_collection']:.0f} + "
        f"update {ms['update']:.0f} (GAE {ms['gae']:.0f}, optimiser {ms['optimizer_step']:.0f})",
    )


def print_table(report: dict) -> None:
    columns = {"minibatch": lambda case: str(case["minibatch_size"]), "epochs": lambda case: str(case["epochs"])}
    print_tables(report, columns, PARTS, "")
    print_floors(report)


HELP = "PPO frames/s (collection + updates) of codriver-train vs Stable-Baselines3 PPO on the same env"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``codriver-bench ppo`` (also used by ``codriver.bench``'s dispatcher)."""
    add_common_arguments(parser, num_envs=256, steps=32)
    parser.add_argument(
        "--minibatch-size",
        type=positive,
        default=None,
        help="default: algo.minibatch_size, or B x T / 4 if a batch is smaller",
    )
    parser.add_argument("--epochs", type=positive, default=None, help="default: algo.epochs")


def main(argv=None) -> None:
    cli("codriver-bench ppo", HELP, add_arguments, run, argv)


if __name__ == "__main__":
    main()
