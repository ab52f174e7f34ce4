"""Memory an env slot takes: the bytes of the state an env carries per slot between steps (drive
and task state, observation, facts) and the peak resident memory of a process that builds and
steps B slots, measured in a fresh subprocess so that nothing else run before sets its peak.

``peak_bytes_per_slot`` is (peak RSS after the steps - peak RSS before the env was built) / B:
the state plus the step's intermediates at their largest, per slot. On CUDA the peak of
``torch.cuda.max_memory_allocated`` is reported beside it.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys

import torch

STEPS = 2
"""Steps (``step_and_maybe_reset``) taken after the first reset before the peak is read."""


def _peak_rss_bytes() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux reports KiB


def state_bytes(env) -> int:
    """Bytes of the tensors an env holds for its slots between steps: drive and task state,
    observation and facts."""
    return (
        env.drive_state.bytes() + env.task_state.bytes() + env._obs.nbytes + sum(v.nbytes for v in env._info.values())
    )


def measure(scenario: str, batch: int, device: str = "cpu", **overrides) -> dict:
    """Build an eager ``scenario`` env of ``batch`` slots, take ``STEPS`` steps, report its memory."""
    from codriver.bench.env import DrivingCase

    before = _peak_rss_bytes()
    if str(device).startswith("cuda"):
        torch.cuda.reset_peak_memory_stats()
    case = DrivingCase(scenario, batch, False, device, warmup=0, **overrides)
    for _ in range(STEPS):
        case.step()
    peak = _peak_rss_bytes()
    report = {
        "scenario": scenario,
        "batch": batch,
        "device": str(device),
        "state_bytes_per_slot": round(state_bytes(case.env) / batch, 1),
        "peak_bytes_per_slot": round((peak - before) / batch, 1),
        "peak_rss_mib": round(peak / 2**20, 1),
        "rss_before_env_mib": round(before / 2**20, 1),
    }
    if str(device).startswith("cuda"):
        report["cuda_peak_bytes_per_slot"] = round(torch.cuda.max_memory_allocated() / batch, 1)
    return report


def measure_in_subprocess(
    scenario: str, batch: int, device: str, threads: int, traffic_vehicles: int, occupancy_grid: str = ""
) -> dict:
    """``measure`` in a fresh Python process (``python -m codriver.bench.memory``)."""
    cmd = [sys.executable, "-m", "codriver.bench.memory", scenario, str(batch), "--device", device]
    cmd += ["--threads", str(threads), "--traffic-vehicles", str(traffic_vehicles), "--occupancy-grid", occupancy_grid]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"memory benchmark {' '.join(cmd[2:])} failed:\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv=None) -> None:
    from codriver.bench.env import scenario_overrides

    parser = argparse.ArgumentParser(prog="python -m codriver.bench.memory", description=__doc__.split("\n\n")[0])
    parser.add_argument("scenario")
    parser.add_argument("batch", type=int)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--traffic-vehicles", type=int, default=20)
    parser.add_argument("--occupancy-grid", default="")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    overrides = scenario_overrides(args.scenario, args.traffic_vehicles, args.occupancy_grid)
    print(json.dumps(measure(args.scenario, args.batch, args.device, **overrides)))


if __name__ == "__main__":
    main()
