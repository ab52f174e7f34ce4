"""codriver-bench env: env-steps per second of a scenario at several batch sizes, eager and
``torch.compile``d, through the TorchRL step path that training uses (``step_and_maybe_reset``
with random actions, resets included), against the scenario's peer in highway-env (one env;
``pip install codriver[bench]``), and the memory an env slot takes (``bench.memory``).

Each case (batch size, eager or compiled) runs interleaved with the peer (``bench.interleave``):
``--rounds`` rounds of one ``--slice-seconds`` slice each, so a load that other processes put on a
shared machine falls on both sides alike. A case's env-steps/s is the median over its slices and
its ratio (``ratio_<mode>_<B>``, e.g. ``ratio_compiled_4096``) the median of the per-round ratios;
every slice's rate and the foreign load during it (CPU cores used by other processes) are in the
``--json`` report. ``kernel_sps`` times the env's pure step function alone, outside TorchRL.

Scenarios (``--scenario``) and peers (``PEERS``): "race" (17-ray lidar, grand_prix track) against
``racetrack-v0`` with continuous steering and a 20-cell lidar; "lane_change" (3 lanes, K = 20
vehicles of IDM/MOBIL traffic, ``--traffic-vehicles``) against ``highway-fast-v0`` with its default
observation (Kinematics, 5 vehicles) and actions.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
import warnings

import torch

from codriver.bench import interleave
from codriver.bench.memory import measure_in_subprocess

RACETRACK_CONFIG = {
    "action": {"type": "ContinuousAction", "lateral": True, "longitudinal": False},
    "observation": {"type": "LidarObservation", "cells": 20, "maximum_range": 60},
}
"""highway-env racetrack-v0 with continuous steering and a 20-cell lidar: the peer of the race scenario."""

PEERS = {"race": ("racetrack-v0", RACETRACK_CONFIG), "lane_change": ("highway-fast-v0", None)}
"""Scenario -> (highway-env id, config; None keeps the env's defaults)."""


def scenario_overrides(scenario: str, traffic_vehicles: int, occupancy_grid: str = "") -> dict:
    """``make_env`` overrides of a benchmarked scenario: K traffic vehicles for the traffic scenarios,
    and their occupancy grid ("ROWS,COLS"; empty: none)."""
    if scenario == "race":
        if occupancy_grid:
            raise ValueError("--occupancy-grid: only the traffic scenarios have an occupancy grid")
        return {}
    try:
        grid = [int(n) for n in occupancy_grid.split(",")] if occupancy_grid else []
    except ValueError:
        raise ValueError(f"--occupancy-grid must be ROWS,COLS (two integers), got {occupancy_grid!r}") from None
    return {"traffic": {"max_vehicles": traffic_vehicles}, **({"occupancy_grid": grid} if grid else {})}


def peer_stepper(scenario: str, seed: int = 0):
    """(step, close): ``step()`` steps the scenario's highway-env peer once with a random action,
    resetting it when done, and returns 1 (env-steps)."""
    import gymnasium
    import highway_env  # noqa: F401  (registers the ids)

    env_id, config = PEERS[scenario]
    with warnings.catch_warnings():  # "racetrack-v0 is out of date": v0 is the measured peer
        warnings.simplefilter("ignore", DeprecationWarning)
        env = gymnasium.make(env_id) if config is None else gymnasium.make(env_id, config=config)
    env.action_space.seed(seed)
    env.reset(seed=seed)

    def step() -> int:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
        return 1

    for _ in range(5):
        step()
    return step, env.close


class DrivingCase:
    """One benchmarked env: ``scenario`` at batch ``batch``, eager or compiled, stepped through
    ``step_and_maybe_reset`` with 8 fixed random action batches in turn. Building it compiles
    and warms the step (``warmup`` steps; ``setup_and_compile_s``); ``step()`` returns the env-steps
    it did (B)."""

    def __init__(
        self, scenario: str, batch: int, compiled: bool, device: str, seed: int = 0, warmup: int = 3, **overrides
    ):
        from codriver.envs import make_env

        t0 = time.perf_counter()
        self.batch = batch
        self.env = make_env(
            scenario, preset=None, batch_size=batch, device=device, seed=seed, compile=compiled, **overrides
        )
        gen = torch.Generator(device="cpu").manual_seed(seed)
        low, high = self.env.scenario.action_low.cpu(), self.env.scenario.action_high.cpu()
        self.actions = [(low + (high - low) * torch.rand(batch, len(low), generator=gen)).to(device) for _ in range(8)]
        self._sync = torch.cuda.synchronize if str(device).startswith("cuda") else (lambda: None)
        self._td, self._k, self.dones = self.env.reset(), 0, torch.zeros((), dtype=torch.int64, device=device)
        for _ in range(warmup):  # compiles the step and the (dynamic-shape) reset
            self.step()
        self.setup_and_compile_s = time.perf_counter() - t0
        self.dones.zero_()

    def step(self) -> int:
        td = self._td
        td["action"] = self.actions[self._k & 7]
        self._k += 1
        out, self._td = self.env.step_and_maybe_reset(td)
        self.dones += out["next", "done"].sum()
        self._sync()
        return self.batch

    def kernel_sps(self, seconds: float) -> float:
        """env-steps/s of the env's pure step and observation functions alone (no TorchRL, no resets)."""
        state = {"drive": self.env.drive_state, "task": self.env.task_state}

        def kernel_step() -> int:
            state["drive"], state["task"], _ = self.env.pure_step(state["drive"], state["task"], self.actions[0])
            self._sync()
            return self.batch

        kernel_step()
        items, _, elapsed, _ = interleave.run_slice(kernel_step, seconds)
        return items / elapsed


def bench_case(case: DrivingCase, peer_step, rounds: int, slice_s: float) -> dict:
    """A case interleaved with the peer (or alone when ``peer_step`` is None): its figures."""
    sides = {"ours": case.step} if peer_step is None else {"ours": case.step, "peer": peer_step}
    slices = interleave.interleave(sides, rounds, slice_s)
    ours = interleave.side_summary(slices, "ours")
    result = {
        "sps": ours["median_rate"],
        "ms_per_step": round(1e3 * case.batch / ours["median_rate"], 3),
        "kernel_sps": round(case.kernel_sps(slice_s), 1),
        "resets": int(case.dones),
        "setup_and_compile_s": round(case.setup_and_compile_s, 1),
        "ours": ours,
    }
    if peer_step is not None:
        result["peer"] = interleave.side_summary(slices, "peer")
        result["ratio"] = round(interleave.median_ratio(slices, "ours", "peer"), 1)
    return result


HELP = "env-steps/s of a scenario vs its highway-env peer (race: racetrack-v0, lane_change: highway-fast-v0)"

MEMORY_BATCH = 65_536
"""B at which ``--memory-batch`` measures the memory per env slot by default."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``codriver-bench env`` (also parsed by ``codriver-bench gpu``)."""
    parser.add_argument("--scenario", choices=sorted(PEERS), default="race")
    parser.add_argument("--traffic-vehicles", type=int, default=20, help="K, traffic vehicles per env (lane_change)")
    parser.add_argument(
        "--occupancy-grid", default="", help="ROWS,COLS: observe the traffic occupancy grid too (lane_change)"
    )
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--batch-sizes", default="1,64,1024,4096")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved rounds (ours, peer) per case")
    parser.add_argument("--slice-seconds", type=float, default=0.6, help="timed seconds per side and round")
    parser.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    parser.add_argument(
        "--memory-batch", type=int, default=MEMORY_BATCH, help="B of the memory measurement on CPU (0: skip)"
    )
    parser.add_argument("--json", default=None, help="also write every figure to this JSON file")
    parser.add_argument("--no-compile", action="store_true")
    parser.add_argument("--no-eager", action="store_true")
    parser.add_argument("--no-peer", action="store_true", help="skip highway-env")


def run_env_bench(args) -> dict:
    torch.set_num_threads(args.threads)
    batches = [int(b) for b in args.batch_sizes.split(",")]
    modes = [m for m, off in (("eager", args.no_eager), ("compiled", args.no_compile)) if not off]
    overrides = scenario_overrides(args.scenario, args.traffic_vehicles, args.occupancy_grid)
    grid = f", a {args.occupancy_grid.replace(',', ' x ')} occupancy grid" if args.occupancy_grid else ""
    described = {
        "race": "race, 17-ray lidar, grand_prix track, random actions",
        "lane_change": f"lane_change, {args.traffic_vehicles} traffic vehicles{grid}, random actions",
    }
    peer_id = PEERS[args.scenario][0]
    report = {
        "torch": torch.__version__,
        "python": platform.python_version(),
        "device": args.device,
        "threads": args.threads,
        "nproc": os.cpu_count(),
        "rounds": args.rounds,
        "slice_seconds": args.slice_seconds,
        "scenario": described[args.scenario],
        "peer": None if args.no_peer else peer_id,
    }
    peer_step, close_peer = peer_stepper(args.scenario) if not args.no_peer else (None, lambda: None)
    peer_rates = []
    for batch in batches:
        for mode in modes:
            case = DrivingCase(args.scenario, batch, mode == "compiled", args.device, **overrides)
            r = bench_case(case, peer_step, args.rounds, args.slice_seconds)
            del case
            report[f"{mode}_{batch}"] = r
            report[f"sps_{mode}_{batch}"] = r["sps"]
            line = (
                f"B={batch:>7} {mode:>8}: {r['sps']:>12.0f} env-steps/s (raw step {r['kernel_sps']:.0f}; "
                f"{r['ms_per_step']} ms/step; setup+compile {r['setup_and_compile_s']} s; "
                f"foreign load {r['ours']['median_foreign_cores']} cores)"
            )
            if "ratio" in r:
                report[f"ratio_{mode}_{batch}"] = r["ratio"]
                peer_rates += r["peer"]["slice_rates"]
                line += f"; peer {r['peer']['median_rate']:.1f} steps/s, ratio {r['ratio']}"
            print(line, flush=True)
    close_peer()
    if peer_rates:
        report["peer_sps"] = round(sorted(peer_rates)[len(peer_rates) // 2], 1)
    if args.memory_batch:
        report["memory"] = measure_in_subprocess(
            args.scenario, args.memory_batch, args.device, args.threads, args.traffic_vehicles, args.occupancy_grid
        )
        m = report["memory"]
        print(
            f"memory at B={m['batch']} ({m['device']}, eager): {m['state_bytes_per_slot']} B of state per slot, "
            f"{m['peak_bytes_per_slot']} B peak per slot, peak RSS {m['peak_rss_mib']} MiB",
            flush=True,
        )
    print_table(report, batches, modes)
    return report


def print_table(report: dict, batches, modes) -> None:
    peer = report.get("peer_sps")
    head = f"{'B':>8} | " + " | ".join(
        f"{m + ' env-steps/s':>22}" + (f" | {'x peer':>8}" if peer else "") for m in modes
    )
    print("\n" + head + "\n" + "-" * len(head))
    for batch in batches:
        cells = []
        for m in modes:
            cells.append(f"{report[f'sps_{m}_{batch}']:>22,.0f}")
            if peer:
                cells.append(f"{report[f'ratio_{m}_{batch}']:>8.1f}")
        print(f"{batch:>8} | " + " | ".join(cells))
    if peer:
        print(
            f"peer: highway-env {report['peer']}, 1 env, median {peer:,.1f} steps/s over its slices, interleaved with "
            f"each case ({report['rounds']} rounds of {report['slice_seconds']} s); x peer: median per-round ratio"
        )
