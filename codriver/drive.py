"""codriver-drive: drive a scenario yourself in a live window, alone or guiding a policy.

    codriver-drive env=overtake                           # you drive (keyboard: arrows / WASD, space toggles)
    codriver-drive env=overtake policy=expert            # the scenario's expert drives; take over at will
    codriver-drive env=overtake policy=outputs/<run>      # a trained policy (run dir, .pt file or pretrained)
    codriver-drive env=overtake policy=guided            # the gesture-guided MPC drives; you point (mouse)
    codriver-drive env=race human=wheel                   # a steering wheel with pedals (or human=gamepad)
    codriver-drive tor-study participant=P01             # the take-over study's protocol (window/tor_session.py)

Whoever drives, holding a driving key (or moving the wheel, pressing a pedal) hands control to the
person (Hug-DRL eq. 2); the heads-up line says who drives. Every step of the person's slot is
written as it happens to ``record`` (a demonstration stream, see
``codriver.collectors.demonstration_stream``). Escape or closing the window ends the session.

With ``policy=guided`` the gesture-guidance paper's controller drives and you give it hints: with the
mouse (``guidance=mouse``: click a vehicle to avoid it, click the road to go there, drag a path to
follow) or your hand before a webcam (``guidance=hands``, the ``gesture`` extra). Each hint is shown
on the road while the controller holds it and written as it happens to ``hints.jsonl`` in the
session's stream directory.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from typing import Any, Dict, Optional

import torch
from omegaconf import OmegaConf
from torchrl.envs import ExplorationType, set_exploration_type

from codriver.collectors.guidance import HumanGuidance, NeutralPolicy
from codriver.eval.cli import parse_command_line
from codriver.keys import DONE, NEXT

PROG = "codriver-drive"
EXAMPLE = "codriver-drive env=overtake policy=expert"


@dataclass
class DriveArgs:
    """``codriver-drive`` keys: ``env`` the scenario (its ``preset``, ``env_overrides`` for any field;
    with a trained ``policy`` the run's own env), ``policy`` none (you drive alone), ``expert`` (the
    scenario's scripted expert: the autopilot on race and tor, ``LaneExpert`` in traffic) or a
    checkpoint as ``codriver-eval`` takes it (``which`` best or last), ``human`` the input,
    ``episodes`` / ``max_steps`` when to stop (0: when the window closes), ``record`` the directory
    of the demonstration streams (null: none). ``policy=guided`` is the gesture-guided MPC
    (``GuidedController``, traffic scenarios), guided by ``guidance``: ``mouse`` or ``hands`` (a
    webcam ``camera`` through MediaPipe's hand landmarker, ``hand_model`` its ``.task`` file)."""

    env: str = "overtake"
    policy: Optional[str] = None
    which: str = "best"
    human: str = "keyboard"
    preset: Optional[str] = "train"
    env_overrides: Dict[str, Any] = field(default_factory=dict)
    seed: int = 0
    episodes: int = 0
    max_steps: int = 0
    size_px: int = 640
    view_m: float = 120.0
    record: Optional[str] = "demonstrations"
    driver: str = "person"
    guidance: str = "mouse"
    hand_model: Optional[str] = None
    camera: int = 0


GUIDANCE = ("mouse", "hands")


def session_env_and_policy(args: DriveArgs):
    """(env with one slot, the TensorDict policy that drives it, and its name) for ``args``."""
    from codriver.collectors.humans.experts import ExpertPolicy, scenario_expert
    from codriver.envs import make_env

    if args.policy not in (None, "expert", "guided"):
        from codriver.eval.evaluate import build_policy, evaluation_env, load_run

        run_cfg, state = load_run(args.policy, args.which)
        if run_cfg.env.scenario != args.env:
            raise ValueError(f"policy={args.policy}: trained on env={run_cfg.env.scenario}, not env={args.env}")
        cfg = OmegaConf.create(
            {
                "env": None,
                "episodes": 1,
                "seed": args.seed,
                "heldout": True,
                "track": None,
                "env_overrides": {"compile": False, **args.env_overrides},
            }
        )
        env = evaluation_env(cfg, run_cfg, state, torch.device("cpu"))
        obs_dim = int(env.observation_spec["observation"].shape[-1])
        policy = build_policy(run_cfg, state, obs_dim, env.action_spec_unbatched, torch.device("cpu"))
        return env, policy, f"policy {args.policy}", state["obs_norm"]
    fields = {"compile": False, **args.env_overrides}  # env_overrides.compile=true compiles the step
    env = make_env(args.env, batch_size=1, seed=args.seed, preset=args.preset, **fields)
    if args.policy == "expert":
        return env, ExpertPolicy(scenario_expert(env)), "expert", None
    if args.policy == "guided":
        from codriver.envs.scenarios.multi_lane import MultiLaneScenario
        from codriver.guidance.mpc import GuidedController

        if not isinstance(env.scenario, MultiLaneScenario):
            raise ValueError(f"policy=guided drives the traffic scenarios (overtake, lane_change), not env={args.env}")
        return env, GuidedController(env, seed=args.seed), "guided", None
    return env, NeutralPolicy(env.action_spec_unbatched), "nobody", None


def attach_guidance(args: DriveArgs, human, controller):
    """The pointing interface of ``args.guidance`` on ``human``'s window, giving hints to ``controller``
    and writing them to ``hints.jsonl`` in ``human``'s stream directory (when it records) and to the run's
    MCAP (``/human/hint``, when ``human.attach_run`` gave it a logger)."""
    from codriver.guidance.hint_log import HINT_FILE, HintLog

    log = HintLog(None if human.record is None else human.record.path / HINT_FILE, experiment=human.experiment)
    if args.guidance == "mouse":
        from codriver.window.pointing import PointingInterface

        return PointingInterface(human.window, controller, log=log)
    from codriver.window.webcam import WebcamGuidance

    return WebcamGuidance(human.window, controller, args.hand_model, camera=args.camera, log=log)


def drive(env, policy, human, *, episodes: int = 0, max_steps: int = 0) -> dict:
    """Step ``policy`` guided by ``human`` (a ``LiveHuman``) in the one-slot ``env`` until the window
    closes, ``episodes`` episodes ended or ``max_steps`` steps ran (0: no limit); the session's
    counts."""
    guided = HumanGuidance(policy, human, action_spec=env.action_spec_unbatched)
    window = human.window
    td = env.reset()
    steps = ended = human_steps = 0
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        while not window.closed:
            step, td = env.step_and_maybe_reset(guided(td))
            window.applied()
            steps += 1
            human_steps += int(step.get(("human", "intervene"))[0, 0])
            ended += int(step.get((NEXT, DONE))[0, 0])
            if (episodes and ended >= episodes) or (max_steps and steps >= max_steps):
                break
    return {"steps": steps, "episodes": ended, "human_steps": human_steps, "interventions": window.interventions}


def main(argv=None) -> int:
    from codriver.window.humans import live_human

    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["tor-study"]:
        from codriver.window.tor_session import main as tor_study_main

        return tor_study_main(argv[1:])
    args = parse_command_line(
        argv, DriveArgs, prog=PROG, positional="env", usage=__doc__ + "\n" + DriveArgs.__doc__, example=EXAMPLE
    )
    if args.guidance not in GUIDANCE:
        raise ValueError(f"guidance={args.guidance!r}: choose one of {GUIDANCE}")
    torch.set_num_threads(1)
    env, policy, driver_name, obs_norm = session_env_and_policy(args)
    human = live_human(
        args.human,
        env,
        demonstrations_dir=args.record,
        driver=args.driver,
        size_px=args.size_px,
        view_m=args.view_m,
        title=f"{PROG}: {args.env}, {driver_name} drives, {args.human}",
    )
    human.attach_run(obs_norm=obs_norm)
    pointing = attach_guidance(args, human, policy) if args.policy == "guided" else None
    try:
        result = drive(env, policy, human, episodes=args.episodes, max_steps=args.max_steps)
    finally:
        if pointing is not None:
            pointing.close()
        human.window.close()
    where = f"; recorded {human.record.rows} steps in {human.record.path}" if human.record is not None else ""
    if pointing is not None:
        where += f"; {len(pointing.given)} hints"
    print(
        f"{PROG}: {result['steps']} steps, {result['episodes']} episodes, you drove {result['human_steps']} "
        f"steps ({result['interventions']} interventions), {human.window.rate.overruns} late ticks{where}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
