"""codriver-bench td3: TD3 frames per second, collection and updates together, of codriver-train's
off-policy loop against Stable-Baselines3 TD3 on the same batched env, in the same run, at the same
update-to-data ratio.

    codriver-bench td3                                  # algo=td3, B = 64, T = 16, 5 interleaved rounds
    codriver-bench td3 --num-envs 64,256 --json td3.json
    codriver-bench td3 algo.updates_per_batch=16 env=overtake   # Hydra overrides reach both sides

Both sides read one composed ``conf/train.yaml`` with ``algo=td3`` unless an override picks another
off-policy algorithm without a human (``collector.num_envs`` = B, ``collector.steps_per_env`` = T):

- codriver: ``OffPolicyTrainer`` built from that config, stepped through its own loop
  (``Trainer.batches()``: TorchRL ``Collector`` over the env with ``ObservationNorm`` and
  ``RewardSum``, the actor with annealed Gaussian noise; ``update``: the batch into the replay
  buffer, ``algo.updates_per_batch`` gradient steps on minibatches drawn in one sample, each a
  ``TD3Loss`` critic step and every ``policy_delay``-th an actor step and a Polyak target update),
  without the evaluations and checkpoints of ``Trainer.run``.
- SB3: ``TD3("MlpPolicy")`` on ``VecMonitor(SB3VecEnv(DrivingVectorEnv(env)))``, the same
  ``make_env`` env from the same config and seed. ``n_envs`` = B and ``train_freq`` = (T, "step"),
  so one rollout collects the same B x T frames, followed by ``gradient_steps`` =
  ``algo.updates_per_batch`` updates: the same update-to-data ratio. ``batch_size``,
  ``buffer_size``, ``learning_starts`` (``algo.init_random_frames``), gamma, tau, ``policy_delay``,
  the target smoothing noise and its clip, the two critics and the learning rate come from
  ``algo``; ``net_arch`` = dict(pi=network.shared + actor, qf=network.shared + critic) and the
  activation from ``network``. The exploration noise is ``NormalActionNoise`` with sigma annealed
  per frame as ``algo.exploration`` anneals codriver's (``LinearlyAnnealedNormalNoise``).

Differences that remain: SB3's TD3 has one learning rate for actor and critics (the benchmark
refuses ``algo.lr_actor`` != ``algo.lr_critic``) and no gradient clipping (it refuses
``algo.max_grad_norm``); codriver's Adam is the fused kernel, SB3's PyTorch's default; SB3 adds the
exploration noise in its [-1, 1] action scale, codriver in the env's action box (the same for the
race and overtake boxes, [-1, 1]^2); SB3 initialises its layers with PyTorch's defaults, codriver
orthogonally (no cost per iteration); codriver normalises observations with a frozen
``ObservationNorm`` (SB3 gets raw observations); SB3 draws each update's minibatch from its NumPy
buffer at the update, codriver all of a batch's minibatches from its torch buffer in one call, and
SB3's buffer splits ``buffer_size`` over the B slots. Both sample uniformly with replacement,
bootstrap through time limits, train the actor on the first critic only and run the two critics
one after the other.

Each side first collects its ``init_random_frames`` (and at least ``batch_size`` frames) untimed,
then runs ``--warmup`` untimed training iterations; then ``--rounds`` rounds each run both sides
for ``--slice-s`` seconds (at least one iteration), in alternating order
(``codriver.bench.interleave``). A side's frames/s is its median slice rate, the ratio the median
over rounds of the per-round ratios. Per iteration the time splits into the env (``step_and_maybe_reset``
of the torch env; for SB3 also the adapter's NumPy conversion), the rest of the collection, the
replay buffer's add (SB3's at every step of the collection, codriver's at the update) and sample,
the backward passes (``torch.autograd.backward``), the optimiser steps, the target updates, and
the rest of the gradient steps (the losses' forward passes: for codriver also ``critic_loss`` and
``actor_loss`` apart). Options ``--threads`` and the printed foreign load as in ``codriver-bench ppo``;
``--json FILE`` writes every figure. A third side, ``floor`` (``TD3FloorSide``, a ``loop.FloorSide``),
times in the same rounds only the networks' forward and backward passes of the gradient steps, for
the case's ``update_floor_ms`` and ``ratio_bound``.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
import torch
from omegaconf import DictConfig

from codriver.bench.loop import (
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
    print_floors,
    print_tables,
    run_cases,
    write_json,
)
from codriver.networks import ACTIVATIONS


def train_config(num_envs: int, steps: int, *, compile_env: bool, device: str, overrides: list[str]) -> DictConfig:
    """``conf/train.yaml`` with ``algo=td3`` (unless ``overrides`` choose an algo) for B x T batches."""
    overrides = list(overrides)
    if not any(o.split("=")[0].lstrip("+~") == "algo" for o in overrides):
        overrides.insert(0, "algo=td3")
    cfg = compose_train(num_envs, steps, compile_env=compile_env, device=device, overrides=overrides)
    algo = cfg.algo
    if algo.family != "off_policy" or algo.requires_human:
        raise ValueError(
            f"codriver-bench td3 benchmarks TD3 without a human; algo={algo.name} is {algo.family}"
            + (" and learns from human guidance" if algo.get("requires_human") else "")
        )
    if cfg.collector.kind != "sync":
        raise ValueError(f"collector={cfg.collector.kind}: the benchmark steps one batched env (collector=sync)")
    return cfg


def sb3_td3_kwargs(cfg: DictConfig, action_dim: int) -> dict:
    """Stable-Baselines3 ``TD3`` arguments matching ``cfg``'s algo, network and collector."""
    from codriver.bench.sb3_noise import LinearlyAnnealedNormalNoise

    algo, loss, net, explore = cfg.algo, cfg.algo.loss, cfg.network, cfg.algo.exploration
    if algo.lr_actor != algo.lr_critic:
        raise ValueError(
            f"algo.lr_actor={algo.lr_actor} and algo.lr_critic={algo.lr_critic}: SB3's TD3 takes one "
            "learning_rate for both; benchmark with equal rates"
        )
    if algo.max_grad_norm is not None:
        raise ValueError(f"algo.max_grad_norm={algo.max_grad_norm}: SB3's TD3 does not clip gradients; set it null")
    if loss.loss_function != "l2":
        raise ValueError(f"algo.loss.loss_function={loss.loss_function}: SB3's TD3 critic loss is the squared error")
    num_envs = cfg.collector.num_envs
    decrement = num_envs * (explore.sigma_init - explore.sigma_end) / max(int(explore.annealing_frames), 1)
    return {
        "buffer_size": algo.buffer_size,
        "learning_starts": algo.init_random_frames,
        "batch_size": algo.batch_size,
        "tau": algo.tau,
        "gamma": algo.gamma,
        "train_freq": (cfg.collector.steps_per_env, "step"),
        "gradient_steps": algo.updates_per_batch,
        "policy_delay": algo.policy_delay,
        "target_policy_noise": loss.policy_noise,
        "target_noise_clip": loss.noise_clip,
        "learning_rate": algo.lr_actor,
        "action_noise": LinearlyAnnealedNormalNoise(
            np.zeros(action_dim, dtype=np.float32), explore.sigma_init, explore.sigma_end, decrement
        ),
        "policy_kwargs": {
            "net_arch": {"pi": list(net.shared) + list(net.actor), "qf": list(net.shared) + list(net.critic)},
            "activation_fn": ACTIVATIONS[net.activation],
            "n_critics": loss.num_qvalue_nets,
        },
    }


def random_iterations(cfg: DictConfig) -> int:
    """Batches before both sides train: ``init_random_frames``, and at least ``batch_size`` frames."""
    frames = cfg.collector.num_envs * cfg.collector.steps_per_env
    return math.ceil(max(cfg.algo.init_random_frames, cfg.algo.batch_size) / frames)


PARTS = (
    "torch_env",
    "env_adapter",
    "policy_and_collection",
    "replay_add",
    "replay_sample",
    "losses_and_rest",
    "backward",
    "optimizer_step",
    "target_update",
    "gradient_steps",
    "total",
)


def breakdown_ms(result: SideResult, replay_add_in_update: bool) -> dict[str, float]:
    """Mean milliseconds per iteration of each part (module docstring); ``gradient_steps`` is the
    update without the replay add: sample, losses, backward, optimiser and target updates."""
    s = {part: 1e3 * value for part, value in result.mean_s().items()}
    add_in_update = s["replay_add"] if replay_add_in_update else 0.0
    collection = s["collect"] - s["env"] - (s["replay_add"] - add_in_update)
    gradient = s["update"] - add_in_update
    rest = gradient - s["replay_sample"] - s["backward"] - s["optimizer"] - s["target_update"]
    ms = {
        "torch_env": s["torch_env"],
        "env_adapter": s["env"] - s["torch_env"],
        "policy_and_collection": collection,
        "replay_add": s["replay_add"],
        "replay_sample": s["replay_sample"],
        "losses_and_rest": rest,
        "backward": s["backward"],
        "optimizer_step": s["optimizer"],
        "target_update": s["target_update"],
        "gradient_steps": gradient,
        "total": s["collect"] + s["update"],
    }
    if "critic_loss" in s:
        ms.update(critic_loss=s["critic_loss"], actor_loss=s["actor_loss"])
    return ms


class CodriverSide(TrainerSide):
    """codriver's off-policy loop, one iteration per call: ``Trainer.batches()`` and ``Trainer.update``
    (as ``Trainer.run``, without its evaluations and checkpoints)."""

    replay_add_in_update = True

    def __init__(self, cfg: DictConfig, run_dir: str):
        super().__init__(cfg, run_dir)
        trainer = self.trainer
        self.add_timer = CallTimer(trainer.buffer, "extend")
        self.sample_timer = CallTimer(trainer.buffer, "sample")
        self.critic_timer = CallTimer(trainer, "critic_loss")  # the loss forward, compiled or not
        self.actor_timer = CallTimer(trainer, "actor_loss")
        self.target_timer = CallTimer(trainer.loss.target_updater, "step")
        self.optimizer_timers = [CallTimer(opt, "step") for opt in trainer.optim.values()]

    def __call__(self) -> int:
        updates_before = self.trainer.value_updates
        with CallTimer(torch.autograd, "backward") as backward:
            t0 = time.perf_counter()
            batch = self.collect()
            t_batch = time.perf_counter()
            self.trainer.update(batch)
            self.trainer.episode_stats(batch)
            t_done = time.perf_counter()
        env_s, add_s = self.env_timer.take(), self.add_timer.take()
        self.result.add(
            updates=self.trainer.value_updates - updates_before,
            collect=t_batch - t0,
            env=env_s,
            torch_env=env_s,
            update=t_done - t_batch,
            replay_add=add_s,
            replay_sample=self.sample_timer.take(),
            critic_loss=self.critic_timer.take(),
            actor_loss=self.actor_timer.take(),
            backward=backward.take(),
            optimizer=sum(timer.take() for timer in self.optimizer_timers),
            target_update=self.target_timer.take(),
        )
        return self.result.frames_per_iteration


class SB3Side(SB3LoopSide):
    """SB3 ``TD3`` on the same env, one rollout of T vector steps and its ``gradient_steps`` per call."""

    replay_add_in_update = False

    def __init__(self, cfg: DictConfig):
        from stable_baselines3 import TD3
        from stable_baselines3.td3 import td3

        super().__init__(cfg, TD3, lambda env: sb3_td3_kwargs(cfg, env.action_spec_unbatched.shape[-1]))
        self.td3_module = td3  # its polyak_update is timed during each iteration
        buffer = self.model.replay_buffer
        self.add_timer = CallTimer(buffer, "add")
        self.sample_timer = CallTimer(buffer, "sample")
        self.optimizer_timers = [
            CallTimer(self.model.critic.optimizer, "step"),
            CallTimer(self.model.actor.optimizer, "step"),
        ]

    def __call__(self) -> int:
        updates_before = self.model._n_updates
        with CallTimer(torch.autograd, "backward") as backward, CallTimer(self.td3_module, "polyak_update") as target:
            collect_s, update_s = self.learn_iteration()
        self.result.add(
            updates=self.model._n_updates - updates_before,
            collect=collect_s,
            env=self.adapter_timer.take(),
            torch_env=self.torch_env_timer.take(),
            update=update_s,
            replay_add=self.add_timer.take(),
            replay_sample=self.sample_timer.take(),
            backward=backward.take(),
            optimizer=sum(timer.take() for timer in self.optimizer_timers),
            target_update=target.take(),
        )
        return self.result.frames_per_iteration


class TD3FloorSide(FloorSide):
    """TD3's floor: per gradient step (``algo.updates_per_batch`` of them) the target action and the
    two target critics on the next observations without gradients, both critics' forward and
    backward passes, and every ``policy_delay``-th step the actor's through the first critic: plain
    MLPs of ``cfg.network``'s sizes on a minibatch of ``algo.batch_size`` random rows."""

    def __init__(self, cfg: DictConfig, obs_dim: int, action_dim: int):
        super().__init__(cfg.collector.num_envs * cfg.collector.steps_per_env)
        net, algo = cfg.network, cfg.algo
        actor_cells, critic_cells = list(net.shared) + list(net.actor), list(net.shared) + list(net.critic)
        self.actor = floor_mlp(net, obs_dim, action_dim, actor_cells, cfg.device)
        self.actor_target = floor_mlp(net, obs_dim, action_dim, actor_cells, cfg.device)
        self.critics = [floor_mlp(net, obs_dim + action_dim, 1, critic_cells, cfg.device) for _ in range(4)]
        self.observations = torch.randn(algo.batch_size, obs_dim, device=cfg.device)
        self.next_observations = torch.randn(algo.batch_size, obs_dim, device=cfg.device)
        self.actions = torch.rand(algo.batch_size, action_dim, device=cfg.device) * 2 - 1
        self.updates, self.policy_delay = algo.updates_per_batch, algo.policy_delay

    def passes(self) -> None:
        q1, q2, q1_target, q2_target = self.critics
        for step in range(self.updates):
            with torch.no_grad():
                after = torch.cat([self.next_observations, torch.tanh(self.actor_target(self.next_observations))], -1)
                torch.minimum(q1_target(after), q2_target(after))
            taken = torch.cat([self.observations, self.actions], -1)
            (q1(taken).sum() + q2(taken).sum()).backward()
            if step % self.policy_delay == 0:
                q1(torch.cat([self.observations, torch.tanh(self.actor(self.observations))], -1)).sum().backward()


def run(args: argparse.Namespace) -> dict:
    """Run the benchmark of parsed ``args``, print the tables, write ``--json``; returns the report."""

    def case_of(cfg: DictConfig) -> dict:
        algo, net = cfg.algo, cfg.network
        return {
            "algo": algo.name,
            "batch_size": algo.batch_size,
            "updates_per_batch": algo.updates_per_batch,
            "update_to_data": algo.updates_per_batch / (cfg.collector.num_envs * cfg.collector.steps_per_env),
            "init_random_frames": algo.init_random_frames,
            "random_iterations": random_iterations(cfg),
            "network": {
                "shared": list(net.shared),
                "actor": list(net.actor),
                "critic": list(net.critic),
                "activation": net.activation,
                "precision": net.precision,
            },
            "compile_update": algo.compile_update,
        }

    def sides_of(cfg: DictConfig, run_dir: str) -> dict:
        codriver = CodriverSide(cfg, run_dir)
        floor = TD3FloorSide(cfg, codriver.trainer.obs_dim, codriver.trainer.action_spec.shape[-1])
        return {"codriver": codriver, "sb3": SB3Side(cfg), "floor": floor}

    report = run_cases(
        args,
        lambda num_envs: train_config(
            num_envs, args.steps, compile_env=args.compile, device=args.device, overrides=args.overrides
        ),
        sides_of,
        lambda side: breakdown_ms(side.result, side.replay_add_in_update),
        _line,
        case_of,
        warmup_of=lambda cfg: random_iterations(cfg) + args.warmup,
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
        f"replay add {ms['replay_add']:.0f} + gradient steps {ms['gradient_steps']:.0f} (sample "
        f"{ms['replay_sample']:.0f}, backward {ms['backward']:.0f}, optimiser {ms['optimizer_step']:.0f}, targets "
        f"{ms['target_update']:.0f})",
    )


def print_table(report: dict) -> None:
    columns = {
        "batch": lambda case: str(case["batch_size"]),
        "updates": lambda case: str(case["updates_per_batch"]),
        "UTD": lambda case: f"{case['update_to_data']:.4f}",
    }
    print_tables(report, columns, PARTS, ", at the same update-to-data ratio")
    print_floors(report)


HELP = "TD3 frames/s (collection + updates) of codriver-train vs Stable-Baselines3 TD3 on the same env, same UTD"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``codriver-bench td3`` (also used by ``codriver.bench``'s dispatcher)."""
    add_common_arguments(parser, num_envs=64, steps=16)


def main(argv=None) -> None:
    cli("codriver-bench td3", HELP, add_arguments, run, argv)


if __name__ == "__main__":
    main()
