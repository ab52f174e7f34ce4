"""``codriver-bench render``: how fast the bird's-eye scene draws, and how the live window keeps up.

For each scenario: milliseconds per frame of the NumPy rasteriser (``render_rgb``, the eval
videos) and of the pygame scene (``SceneRenderer``, the window) while the scenario's expert drives; then
``codriver-drive``'s loop itself (SDL's dummy video driver unless a display is set) for
``--seconds``, the expert driving and a thread pressing and releasing a key at random moments
(``pygame.event.post``, as a keyboard would): frames shown per second, the share of late ticks, and
the latency from each key event to the env step that applied it and to the frame that showed it.
"""

from __future__ import annotations

import json
import os
import random
import threading
import time
from functools import partial

import numpy as np
import torch

HELP = "frames/s of the scene renderers and codriver-drive's loop; key-event-to-action latency"


def add_arguments(parser) -> None:
    parser.add_argument("--scenarios", default="overtake,race")
    parser.add_argument("--size-px", type=int, default=640)
    parser.add_argument("--frames", type=int, default=40, help="frames timed per renderer")
    parser.add_argument("--seconds", type=float, default=10.0, help="seconds of the live loop per scenario")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    parser.add_argument("--json", default=None, help="also write every figure to this JSON file")


def _frame_ms(draw, env, policy, frames: int) -> float:
    """Median ms of ``draw()`` over ``frames`` frames of ``policy`` driving ``env``."""
    td = env.reset()
    times = []
    with torch.no_grad():
        for _ in range(frames):
            _, td = env.step_and_maybe_reset(policy(td))
            t0 = time.perf_counter()
            draw()
            times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def _press_keys(stop: threading.Event, posted: list[float], seed: int) -> None:
    import pygame

    rng = random.Random(seed)
    down = False
    while not stop.wait(rng.uniform(0.1, 0.4)):
        kind = pygame.KEYUP if down else pygame.KEYDOWN
        posted.append(time.monotonic())
        pygame.event.post(pygame.event.Event(kind, key=pygame.K_LEFT, mod=0, unicode="", scancode=0))
        down = not down


def live_loop(scenario: str, size_px: int, seconds: float) -> dict:
    """``codriver-drive env=<scenario> policy=expert`` for ``seconds`` with injected key events."""
    from codriver.drive import DriveArgs, drive, session_env_and_policy
    from codriver.window.humans import live_human

    env, policy, _, _ = session_env_and_policy(DriveArgs(env=scenario, policy="expert"))
    human = live_human("keyboard", env, size_px=size_px)
    window = human.window
    hz = 1.0 / window.rate.period_s
    stop, posted = threading.Event(), []
    presser = threading.Thread(target=_press_keys, args=(stop, posted, 0), daemon=True)
    drive(env, policy, human, max_steps=5)  # warm-up: tiles, first steps
    window.ticks.clear()
    steps = max(int(seconds * hz), 2)
    late_before = window.rate.overruns
    presser.start()
    t0 = time.monotonic()
    try:
        drive(env, policy, human, max_steps=steps)
    finally:
        stop.set()
        presser.join()
    wall_s = time.monotonic() - t0
    ticks = window.ticks
    consumed = [tick for tick in ticks for _ in range(tick.inputs)]
    applied_ms, shown_ms = [], []
    for post_s, tick in zip(posted, consumed):
        applied_ms.append(1e3 * (tick.applied_s - post_s))
        following = ticks.index(tick) + 1
        if following < len(ticks):
            shown_ms.append(1e3 * (ticks[following].shown_s - post_s))
    window.close()
    shown = np.array([tick.shown_s for tick in ticks])
    return {
        "control_hz": hz,
        "frames": len(ticks),
        "fps": (len(ticks) - 1) / float(shown[-1] - shown[0]),
        "wall_s": wall_s,
        "late_ticks": window.rate.overruns - late_before,
        "key_events": len(applied_ms),
        "key_to_action_ms": _quantiles(applied_ms),
        "key_to_frame_ms": _quantiles(shown_ms),
        "act_and_step_ms": _quantiles([1e3 * (t.applied_s - t.polled_s) for t in ticks if t.applied_s is not None]),
    }


def _quantiles(values: list[float]) -> dict[str, float]:
    if not values:
        return {"median": float("nan"), "p95": float("nan"), "max": float("nan")}
    return {
        "median": float(np.median(values)),
        "p95": float(np.percentile(values, 95)),
        "max": float(np.max(values)),
    }


def run(args) -> dict:
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    from codriver.collectors.humans.experts import AutopilotExpert
    from codriver.envs import make_env
    from codriver.envs.render import render_rgb
    from codriver.window.scene import SceneRenderer, import_pygame

    torch.set_num_threads(args.threads)
    pygame = import_pygame()
    report = {"size_px": args.size_px, "load_average": os.getloadavg(), "scenarios": {}}
    for scenario in args.scenarios.split(","):
        env = make_env(scenario, batch_size=1, compile=False)
        policy = AutopilotExpert(env).policy
        scene = SceneRenderer(env, size_px=args.size_px)
        surface = pygame.Surface((args.size_px, args.size_px))
        numpy_ms = _frame_ms(partial(render_rgb, env, 0, size_px=args.size_px), env, policy, max(args.frames // 4, 3))
        pygame_ms = _frame_ms(partial(scene.draw, surface), env, policy, args.frames)
        figures = {"render_rgb_ms": numpy_ms, "scene_ms": pygame_ms, "speedup": numpy_ms / pygame_ms}
        figures["live"] = live_loop(scenario, args.size_px, args.seconds)
        report["scenarios"][scenario] = figures
        live = figures["live"]
        print(
            f"{scenario}: render_rgb {numpy_ms:.1f} ms/frame, scene {pygame_ms:.1f} ms/frame "
            f"({numpy_ms / pygame_ms:.1f}x) at {args.size_px} px; codriver-drive {live['fps']:.1f} fps "
            f"of {live['control_hz']:.0f} Hz ({live['late_ticks']} late of {live['frames']}); key -> action "
            f"median {live['key_to_action_ms']['median']:.0f} ms, p95 {live['key_to_action_ms']['p95']:.0f} ms; "
            f"key -> frame median {live['key_to_frame_ms']['median']:.0f} ms ({live['key_events']} key events); "
            f"policy + env step median {live['act_and_step_ms']['median']:.0f} ms",
            flush=True,
        )
    print(f"load average during the run: {report['load_average']}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=2)
        print(f"wrote {args.json}")
    return report
