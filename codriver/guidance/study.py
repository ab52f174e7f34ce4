"""Guided driving (``GuidedController`` + ``SimulatedGesturer``) against manual driving (``LaneExpert`` as a
population of noisy, lagging human drivers) over the same overtaking situations, measured as the
gesture-guidance paper's Table I measures vehicle performance: jerk, lateral acceleration and risk (the
risk field Rc + Rb at the car's true position among the true traffic, without the driver's intention),
per episode, with paired tests (scipy.stats); the controller's speed; and ``alone``: the outcome rates
of the controller without any hint (``mode="controller"``) on each layout.

    python -m codriver.guidance.study compare --episodes 8 --layouts test1 test3 --figures gesture_study
    python -m codriver.guidance.study speed --batch 1 64 1024
    python -m codriver.guidance.study alone --layouts test1 test2 test3 test4 test5 --episodes 16

``--figures DIR`` writes the per-episode comparison and the first situation's vehicle traces in both
modes (``codriver.guidance.study_plots``) and the numbers as ``comparison.json``.

Jerk is |d a / dt| and lateral acceleration |a . n| of the car's world-frame acceleration a (from its
velocity each control step; n the body's left normal), averaged over the episode's steps; the paper's
units are not stated, so its numbers stand beside ours for the direction of the differences only.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import torch
from scipy import stats

from codriver.envs import make_env
from codriver.envs.lane_expert import LaneExpert
from codriver.envs.scenarios.multi_lane import OUTCOMES
from codriver.guidance.mpc import GuidedController, MpcConfig
from codriver.guidance.prediction import ManeuverGRU, ManeuverPredictor
from codriver.guidance.risk import traffic_risk
from codriver.guidance.simulated import SimulatedGesturer

PAPER_TABLE_I = {"jerk": (15.8949, 19.9156), "lateral_acceleration": (0.1441, 0.2441), "risk": (5.5152, 5.4034)}
"""The paper's vehicle-performance results (guided / high-level mode, manual mode)."""
METRICS = tuple(PAPER_TABLE_I)
TRACE_FIELDS = ("time_s", "s_m", "d_m", "speed_mps", "lateral_acceleration", "jerk", "risk")
"""Per control step of one situation (``run_mode``'s ``trace``): time, Frenet position (m), speed (m/s),
|lateral acceleration| (m/s^2), |jerk| (m/s^3) and the risk at the car."""


@dataclass(frozen=True)
class ManualDriverConfig:
    """The simulated manual drivers: each slot draws a reaction lag and steering / pedal noise levels."""

    lag_steps: tuple = (1, 3)
    """[min, max] control steps between what the driver decides and what reaches the car."""
    steer_noise: tuple = (0.01, 0.05)
    pedal_noise: tuple = (0.02, 0.08)
    noise_correlation: float = 0.95
    """AR(1) correlation of the noise per control step (slow human wobble rather than white noise)."""


class ManualDriver:
    """``LaneExpert`` through a lagged, noisy human channel (``ManualDriverConfig``), one driver per slot."""

    def __init__(self, env, cfg: ManualDriverConfig = ManualDriverConfig(), seed: int = 0) -> None:
        self.expert, self.cfg = LaneExpert(env), cfg
        base = self.expert.env
        n, device = base.batch_size[0], base.device
        self.gen = torch.Generator(device=device).manual_seed(seed)

        def draw(lo_hi):
            lo, hi = lo_hi
            return lo + (hi - lo) * torch.rand(n, generator=self.gen, device=device)

        self.lag = torch.randint(cfg.lag_steps[0], cfg.lag_steps[1] + 1, (n,), generator=self.gen, device=device)
        self.sigma = torch.stack([draw(cfg.steer_noise), draw(cfg.pedal_noise)], -1)
        self.noise = torch.zeros(n, 2, device=device)
        self.queue = torch.zeros(cfg.lag_steps[1] + 1, n, 2, device=device)
        self.scenario = base.scenario

    def __call__(self, td) -> torch.Tensor:
        steer, throttle, brake = self.expert.controls()
        rho = self.cfg.noise_correlation
        white = torch.randn(self.noise.shape, generator=self.gen, device=self.noise.device)
        self.noise = rho * self.noise + (1 - rho**2) ** 0.5 * white * self.sigma
        command = torch.stack([steer, throttle - brake], -1) + self.noise
        self.queue = torch.cat([command[None], self.queue[:-1]])
        late = self.queue.gather(0, self.lag[None, :, None].expand(1, -1, 2))[0]
        steer, pedal = late[:, 0].clamp(-1, 1), late[:, 1].clamp(-1, 1)
        return self.scenario.layout_action(steer, pedal.clamp(min=0.0), (-pedal).clamp(min=0.0))


def run_mode(
    mode: str, layout: str, episodes: int, seed: int, max_time_s: float, mpc: MpcConfig, gru=None, **env_kw
) -> dict:
    """Per-episode means [episodes] of ``METRICS``, the outcome codes of one batch of first episodes, and
    ``trace``: slot 0's ``TRACE_FIELDS`` per control step until its episode ends; ``gru`` (a
    ``ManeuverGRU``) forecasts the traffic for the controller, constant velocity without it."""
    env = make_env("overtake", batch_size=episodes, seed=seed, heldout=True, layout=layout, **env_kw)
    sc = env.scenario
    if mode in ("guided", "controller"):
        predictor = ManeuverPredictor(gru, env) if gru is not None else None
        ctl = GuidedController(env, mpc, predictor=predictor, seed=seed)
        gesturer = SimulatedGesturer(env, ctl, seed=seed) if mode == "guided" else None
    elif mode == "manual":
        driver = ManualDriver(env, seed=seed)
    else:
        raise ValueError(f"mode must be 'guided', 'controller' or 'manual', got {mode!r}")
    td = env.reset()
    dt = sc.cfg.dt_s
    n = episodes
    sums = {m: torch.zeros(n) for m in METRICS}
    counts = torch.zeros(n)
    alive = torch.ones(n, dtype=torch.bool)
    outcome = torch.zeros(n, dtype=torch.int64)
    prev_vel = prev_acc = None
    trace = {name: [] for name in TRACE_FIELDS}
    for step in range(int(round(max_time_s / dt))):
        if mode != "manual":
            ctl.restart_fresh_slots()
            if gesturer is not None:
                gesturer()
            action = ctl(td)["action"]
        else:
            action = driver(td)
        td = env.step(td.set("action", action))["next"]
        drive, traffic = env.drive_state, env.task_state.traffic
        car = drive.vehicle
        c, s = torch.cos(car.yaw_rad), torch.sin(car.yaw_rad)
        vel = torch.stack([c * car.vx_mps - s * car.vy_mps, s * car.vx_mps + c * car.vy_mps], -1)
        risk = traffic_risk(drive.s_m[:, None], drive.d_m[:, None], traffic, sc.half_width_m)[:, 0]
        done = td["done"][:, 0]
        if prev_vel is not None:
            acc = (vel - prev_vel) / dt
            if prev_acc is not None:
                count = alive.float()
                jerk = torch.linalg.vector_norm(acc - prev_acc, dim=-1) / dt
                lateral = (acc[:, 1] * c - acc[:, 0] * s).abs()
                for name, value in (("jerk", jerk), ("lateral_acceleration", lateral), ("risk", risk)):
                    sums[name] += torch.where(alive, value, 0.0)
                counts += count
                if alive[0]:
                    speed = torch.linalg.vector_norm(vel[0])
                    for name, value in zip(
                        TRACE_FIELDS,
                        ((step + 1) * dt, drive.s_m[0], drive.d_m[0], speed, lateral[0], jerk[0], risk[0]),
                    ):
                        trace[name].append(float(value))
            prev_acc = acc
        prev_vel = vel
        outcome = torch.where(alive & done, td["info", "outcome"][:, 0], outcome)
        alive = alive & ~done
        if not alive.any():
            break
    outcome = torch.where(alive, OUTCOMES.index("time_limit"), outcome)
    result = {m: sums[m] / counts.clamp(min=1) for m in METRICS}
    result["outcome"] = outcome
    result["trace"] = trace
    if mode == "guided":
        result["gestures"] = dict(gesturer.counts)
    return result


def paired_report(guided: dict, manual: dict) -> list[str]:
    """Lines of the comparison beside Table I, with paired t and Wilcoxon signed-rank p-values."""
    lines = [f"{'metric':22s} {'guided':>9s} {'manual':>9s} {'t-test p':>9s} {'wilcoxon p':>10s}   paper HL / manual"]
    for m in METRICS:
        g, h = guided[m].double().numpy(), manual[m].double().numpy()
        t_p = stats.ttest_rel(g, h).pvalue
        w_p = stats.wilcoxon(g, h).pvalue if (g != h).any() else 1.0
        paper = PAPER_TABLE_I[m]
        lines.append(f"{m:22s} {g.mean():9.3f} {h.mean():9.3f} {t_p:9.3g} {w_p:10.3g}   {paper[0]} / {paper[1]}")
    for name, res in (("guided", guided), ("manual", manual)):
        counts = torch.bincount(res["outcome"], minlength=len(OUTCOMES)).tolist()
        lines.append(f"outcomes {name}: " + ", ".join(f"{o} {c}" for o, c in zip(OUTCOMES, counts) if c))
    return lines


def compare(
    layouts, episodes: int, seed: int, max_time_s: float, mpc: MpcConfig, gru=None, **env_kw
) -> tuple[dict, dict]:
    """Both modes over every layout; per-episode results concatenated in the same (paired) order, and
    ``trace`` the first layout's slot-0 situation."""
    runs = {"guided": [], "manual": []}
    for layout in layouts:
        for mode in runs:
            runs[mode].append(run_mode(mode, layout, episodes, seed, max_time_s, mpc, gru, **env_kw))
    joined = {}
    for mode, parts in runs.items():
        joined[mode] = {k: torch.cat([p[k] for p in parts]) for k in (*METRICS, "outcome")}
        joined[mode]["trace"] = parts[0]["trace"]
        if mode == "guided":
            joined[mode]["gestures"] = [p["gestures"] for p in parts]
    return joined["guided"], joined["manual"]


def outcome_rates(outcome: torch.Tensor) -> dict[str, float]:
    """Share of the episodes [N] per outcome name (``OUTCOMES``) that occurred."""
    counts = torch.bincount(outcome, minlength=len(OUTCOMES))
    return {name: int(c) / outcome.numel() for name, c in zip(OUTCOMES, counts.tolist()) if c}


def controller_speed(batches, solves: int, mpc: MpcConfig, seed: int = 0) -> list[tuple[int, float]]:
    """(B, control steps per second of the whole batch) of the controller alone on an overtake env."""
    out = []
    for b in batches:
        env = make_env("overtake", batch_size=b, seed=seed, road_bank_size=4, layout="train")
        env.reset()
        ctl = GuidedController(env, mpc, seed=seed)
        ctl.solve()
        start = time.perf_counter()
        for _ in range(solves):
            ctl.solve()
        out.append((b, solves / (time.perf_counter() - start)))
    return out


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    cmp_ = sub.add_parser("compare", help="guided vs manual driving over the same situations")
    cmp_.add_argument("--layouts", nargs="+", default=["test1", "test2", "test3", "test5"])
    cmp_.add_argument("--episodes", type=int, default=8, help="episodes per layout (paired across modes)")
    cmp_.add_argument("--figures", default=None, help="directory for the figures and comparison.json")
    alone = sub.add_parser("alone", help="outcome rates of the controller without hints, per layout")
    alone.add_argument("--layouts", nargs="+", default=["test1", "test2", "test3", "test4", "test5"])
    alone.add_argument("--episodes", type=int, default=16)
    spd = sub.add_parser("speed", help="controller control steps per second")
    spd.add_argument("--batch", type=int, nargs="+", default=[1, 64, 1024])
    spd.add_argument("--solves", type=int, default=5)
    for p in (cmp_, alone):
        p.add_argument("--max-time", type=float, default=40.0, help="seconds per episode at most")
        p.add_argument("--road-length", type=float, nargs=2, default=[300.0, 350.0])
        p.add_argument("--gru", default=None, help="a ManeuverGRU state_dict: the controller's traffic forecast")
    for p in (cmp_, alone, spd):
        p.add_argument("--samples", type=int, default=MpcConfig.samples, help="MPPI samples per car")
        p.add_argument("--horizon", type=int, default=MpcConfig.horizon, help="H_p, model steps")
        p.add_argument("--seed", type=int, default=1000)
        p.add_argument("--threads", type=int, default=None, help="torch.set_num_threads")
    args = parser.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    mpc = MpcConfig(samples=args.samples, horizon=args.horizon)
    if args.command == "speed":
        for b, rate in controller_speed(args.batch, args.solves, mpc, args.seed):
            print(
                f"B={b:5d}: {rate:8.2f} control steps/s of the batch = {rate * b:9.1f} car-steps/s, "
                f"{rate * b / 20.0:8.1f} cars at 20 Hz"
            )
        return
    gru = ManeuverGRU.load(args.gru) if args.gru else None
    if args.command == "alone":
        for layout in args.layouts:
            res = run_mode(
                "controller",
                layout,
                args.episodes,
                args.seed,
                args.max_time,
                mpc,
                gru,
                road_length_m=list(args.road_length),
            )
            rates = ", ".join(f"{name} {rate:.3f}" for name, rate in outcome_rates(res["outcome"]).items())
            print(f"{layout}: {args.episodes} episodes: {rates}", flush=True)
        return
    guided, manual = compare(
        args.layouts, args.episodes, args.seed, args.max_time, mpc, gru, road_length_m=list(args.road_length)
    )
    forecast = "GRU maneuvers" if gru is not None else "constant velocity"
    print(
        f"layouts {args.layouts}, {args.episodes} episodes each, seed {args.seed}, MPPI {args.samples} samples, "
        f"H_p {args.horizon}, forecast {forecast}"
    )
    print("\n".join(paired_report(guided, manual)))
    print("gestures fired (guided):", guided["gestures"])
    if args.figures:
        from codriver.guidance.study_plots import write_comparison

        for path in write_comparison(guided, manual, args.figures, title=f"layouts {' '.join(args.layouts)}"):
            print(f"wrote {path}")


if __name__ == "__main__":
    main()
