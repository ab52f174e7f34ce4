"""codriver-bench: throughput benchmarks (``env``: the batched env against highway-env; ``ppo`` / ``td3``:
the PPO / TD3 loop against Stable-Baselines3 on the same env; ``render``: the scene renderers and the live
window's frame rate and input latency; ``gpu``: env and PPO at GPU sizes, one JSON)."""

from __future__ import annotations

import argparse
import json

from codriver.bench import env as env_bench
from codriver.bench import gpu as gpu_bench
from codriver.bench import ppo as ppo_bench
from codriver.bench import render as render_bench
from codriver.bench import td3 as td3_bench


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="codriver-bench", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    env_bench.add_arguments(sub.add_parser("env", help=env_bench.HELP))
    ppo_bench.add_arguments(sub.add_parser("ppo", help=ppo_bench.HELP))
    td3_bench.add_arguments(sub.add_parser("td3", help=td3_bench.HELP))
    render_bench.add_arguments(sub.add_parser("render", help=render_bench.HELP))
    gpu_bench.add_arguments(sub.add_parser("gpu", help=gpu_bench.HELP))
    args = parser.parse_args(argv)
    if args.command in ("ppo", "td3"):
        (ppo_bench if args.command == "ppo" else td3_bench).run(args)
        return
    if args.command == "render":
        render_bench.run(args)
        return
    report = env_bench.run_env_bench(args) if args.command == "env" else gpu_bench.run_gpu_bench(args)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=2)
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
