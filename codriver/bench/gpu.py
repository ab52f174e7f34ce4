"""codriver-bench gpu: one prepared command for a machine with a GPU. The env benchmark
(``bench.env``) of each scenario at batch sizes up to 2^20, eager and compiled, on CUDA when
available, interleaved with its highway-env peer (which runs on the CPU), with the memory per env
slot; then the PPO benchmark (``bench.ppo``) at one batch size; all in one JSON. A peer or the
PPO side whose package (the ``bench`` extra) is missing is skipped, and the report says so.
"""

from __future__ import annotations

import argparse
import importlib.util

import torch

from codriver.bench import env as env_bench
from codriver.bench import ppo as ppo_bench

HELP = "the env benchmark at B up to 2^20 and the PPO benchmark, on CUDA when available, in one JSON"

ENV_BATCH_SIZES = "4096,65536,1048576"
PPO_NUM_ENVS = 4096
"""The PPO batch size: the largest the CPU runs measured (more envs amortise the update's fixed cost)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--device", default=None, help="default: cuda when available, else cpu")
    parser.add_argument("--scenarios", default="race,lane_change", help="comma-separated (env benchmark)")
    parser.add_argument("--batch-sizes", default=ENV_BATCH_SIZES, help="env benchmark batch sizes")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--slice-seconds", type=float, default=0.5)
    parser.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    parser.add_argument("--memory-batch", type=int, default=env_bench.MEMORY_BATCH, help="0: skip")
    parser.add_argument("--no-compile", action="store_true", help="eager only (env and PPO)")
    parser.add_argument("--ppo-num-envs", type=int, default=PPO_NUM_ENVS, help="0: skip the PPO benchmark")
    parser.add_argument("--ppo-steps", type=int, default=32, help="T: steps per env per rollout")
    parser.add_argument("--ppo-rounds", type=int, default=3, help="interleaved PPO rounds against SB3")
    parser.add_argument("--json", default=None, help="also write every figure to this JSON file")
    parser.add_argument(
        "ppo_overrides",
        nargs="*",
        help="Hydra overrides of the PPO benchmark's codriver side, e.g. network.precision=bfloat16",
    )


def _parse(add, argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add(parser)
    return parser.parse_args(argv)


def run_gpu_bench(args) -> dict:
    device = args.device or ("cuda" if torch.cuda.is_available() else "cpu")
    report: dict = {"device": device, "env": {}, "skipped": {}}
    if device.startswith("cuda"):
        report["cuda_device"] = torch.cuda.get_device_name(torch.device(device))
    common = ["--device", device, "--threads", str(args.threads)]
    env_flags = ["--no-compile"] if args.no_compile else []
    if importlib.util.find_spec("highway_env") is None:
        env_flags.append("--no-peer")
        report["skipped"]["peer"] = "highway-env is not installed (pip install codriver[bench])"
    for scenario in args.scenarios.split(","):
        env_args = _parse(
            env_bench.add_arguments,
            ["--scenario", scenario, "--batch-sizes", args.batch_sizes, "--rounds", str(args.rounds)]
            + ["--slice-seconds", str(args.slice_seconds), "--memory-batch", str(args.memory_batch)]
            + common
            + env_flags,
        )
        print(f"== env benchmark: {scenario} on {device}", flush=True)
        report["env"][scenario] = env_bench.run_env_bench(env_args)
    if args.ppo_num_envs and importlib.util.find_spec("stable_baselines3") is None:
        report["skipped"]["ppo"] = "stable-baselines3 is not installed (pip install codriver[bench])"
    elif args.ppo_num_envs:
        ppo_args = _parse(
            ppo_bench.add_arguments,
            ["--num-envs", str(args.ppo_num_envs), "--steps", str(args.ppo_steps)]
            + [
                "--rounds",
                str(args.ppo_rounds),
                "--slice-s",
                str(args.slice_seconds),
                "--no-compile" if args.no_compile else "--compile",
            ]
            + common
            + list(args.ppo_overrides),
        )
        print(f"== PPO benchmark: B = {args.ppo_num_envs} on {device}", flush=True)
        report["ppo"] = ppo_bench.run(ppo_args)
    return report
