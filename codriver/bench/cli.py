"""codriver-bench: throughput benchmarks (``env``: the batched env against highway-env; ``ppo``: the
PPO loop against Stable-Baselines3 on the same env; ``render``: the scene renderers and the live
window's frame rate and input latency)."""

from __future__ import annotations

import argparse
import json

from codriver.bench import env as env_bench
from codriver.bench import ppo as ppo_bench
from codriver.bench import render as render_bench


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="codriver-bench", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    env = sub.add_parser(
        "env",
        help="env-steps/s of a scenario vs its highway-env peer (race: racetrack-v0, lane_change: highway-fast-v0)",
    )
    env.add_argument("--scenario", choices=sorted(env_bench.PEERS), default="race")
    env.add_argument("--traffic-vehicles", type=int, default=20, help="K, traffic vehicles per env (lane_change)")
    env.add_argument("--device", default="cpu")
    env.add_argument("--batch-sizes", default="1,64,1024,4096")
    env.add_argument("--seconds", type=float, default=3.0, help="timed seconds per case")
    env.add_argument("--peer-seconds", type=float, default=10.0)
    env.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    env.add_argument("--json", default=None, help="also write every figure to this JSON file")
    env.add_argument("--no-compile", action="store_true")
    env.add_argument("--no-eager", action="store_true")
    env.add_argument("--no-peer", action="store_true", help="skip highway-env")
    ppo_bench.add_arguments(sub.add_parser("ppo", help=ppo_bench.HELP))
    render_bench.add_arguments(sub.add_parser("render", help=render_bench.HELP))
    args = parser.parse_args(argv)
    if args.command == "ppo":
        ppo_bench.run(args)
        return
    if args.command == "render":
        render_bench.run(args)
        return
    report = env_bench.run_env_bench(args)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=2)
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
