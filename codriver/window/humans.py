"""A person at the window as a human source: keyboard, steering wheel or gamepad, each ticking the
``DriveWindow``, and every action written down as it happens.

``live_human(input, env)`` builds the window on ``env`` and the source for the input:

- ``keyboard``: ``KeyboardHuman`` (ramped steering and pedals, any driving key takes over, space
  toggles control),
- ``wheel``: ``WheelHuman`` with a wheel's axes (steering axis 0, pedals 1 and 2, released at +1),
- ``gamepad``: ``WheelHuman`` with an SDL game controller's axes (left stick, right / left
  trigger, released at -1),

both of the latter with Hug-DRL's wheel-motion gate. ``LiveHuman`` wraps the source: each step it
writes the person's action, the agent's and J for the human's slot to the run's MCAP
(``/human/action``, flushed at once) and to a ``DemonstrationStream``.

``TrainingHuman`` is what ``codriver-train human=keyboard`` (or ``human=wheel``) instantiates: the
window on the trainer's env, demonstrations under ``demonstrations_dir``.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping
from pathlib import Path

import torch
from tensordict import TensorDictBase

from codriver.collectors.demonstration_stream import DemonstrationStream
from codriver.collectors.humans.base import HumanSource
from codriver.collectors.humans.real import DEFAULT_WHEEL_AXES, KeyboardHuman, WheelHuman
from codriver.keys import AGENT_ACTION, OBSERVATION
from codriver.window.window import DriveWindow

GAMEPAD_AXES: Mapping[str, int] = {"steer": 0, "accelerate": 5, "brake": 4}
"""SDL game controller axes: left stick x, right trigger, left trigger (triggers rest at -1)."""
INPUTS = ("keyboard", "wheel", "gamepad")
HUMAN_ACTION_TOPIC = "/human/action"
HUMAN_ACTION_SCHEMA_NAME = "codriver.HumanAction"
HUMAN_ACTION_SCHEMA = json.dumps(
    {
        "title": HUMAN_ACTION_SCHEMA_NAME,
        "type": "object",
        "properties": {
            "step": {"type": "integer"},
            "slot": {"type": "integer"},
            "intervene": {"type": "boolean"},
            "action": {"type": "array", "items": {"type": "number"}},
            "agent_action": {"type": "array", "items": {"type": "number"}},
        },
        "required": ["step", "slot", "intervene", "action", "agent_action"],
    }
).encode()


class _Ticker:
    """What ``KeyboardHuman`` polls each step: the window's tick."""

    def __init__(self, window: DriveWindow) -> None:
        self.poll = window.tick


def input_source(input: str, window: DriveWindow, layout: str, *, slot: int = 0, **options) -> HumanSource:
    """The human source of ``input`` (``INPUTS``) wired to ``window``'s clock and events;
    ``options`` go to ``KeyboardHuman`` / ``WheelHuman`` (e.g. ``steer_rate``, ``axes``)."""
    if input == "keyboard":
        human = KeyboardHuman(layout, pace=False, slot=slot, window=_Ticker(window), **options)
        window.on_key = lambda name, pressed: human.press(name) if pressed else human.release(name)
        return human
    if input not in INPUTS:
        raise ValueError(f"input={input!r}: choose one of {INPUTS}")
    defaults = (
        {"axes": DEFAULT_WHEEL_AXES, "pedal_released": 1.0, "pedal_pressed": -1.0}
        if input == "wheel"
        else {"axes": GAMEPAD_AXES, "pedal_released": -1.0, "pedal_pressed": 1.0}
    )
    options = {**defaults, **options}
    axes = dict(options["axes"])
    count = max(axes.values()) + 1
    for pedal in ("accelerate", "brake"):  # an untouched pedal reads as released
        window.axes.setdefault(axes[pedal], options["pedal_released"])

    def read_axes() -> list[float]:
        window.tick()
        return window.read_axes(count)

    return WheelHuman(read_axes, layout, pace=False, slot=slot, **options)


class LiveHuman(HumanSource):
    """``source`` (a person at ``window`` using ``input``) with every step of its slot written down.

    ``record`` (a ``DemonstrationStream`` with fields observation, action, agent.action,
    human.intervene, step) gets one row per step: the raw observation (``obs_norm`` (loc, scale)
    undone when the env standardises it), the person's action, the agent's proposal and J;
    ``attach_run(logger=..., obs_norm=...)`` adds the run's MCAP logger (``/human/action``).
    """

    def __init__(
        self, source: HumanSource, window: DriveWindow, *, input: str, record: DemonstrationStream | None = None
    ) -> None:
        super().__init__(seed=None)
        self.input = input
        self.source = source
        self.window = window
        self.slot = source.slot
        self.record = record
        self.obs_norm: tuple[torch.Tensor, torch.Tensor] | None = None
        self.experiment = None
        self._channel: int | None = None
        self.steps = 0
        window.driver = lambda: ("HUMAN" if source.in_control else "agent", bool(source.in_control))

    @property
    def in_control(self) -> bool:
        return bool(self.source.in_control)

    def start_recording(self, directory: str | Path, driver: str) -> DemonstrationStream:
        """Stream every step from now on to ``<directory>/<UTC time>_<driver>``."""
        env = self.window.env
        stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
        self.record = DemonstrationStream(
            Path(directory) / f"{stamp}_{driver}",
            record_fields(int(env.observation_spec[OBSERVATION].shape[-1]), int(env.action_spec.shape[-1])),
            {"driver": driver, "scenario": env.scenario.name, "input": self.input, "slot": self.slot},
        )
        return self.record

    def attach_run(self, *, logger=None, obs_norm=None, run_dir=None) -> None:
        """Write to ``logger``'s MCAP file (an ``MCAPLogger``; others are ignored) and undo ``obs_norm``."""
        self.obs_norm = obs_norm
        experiment = getattr(logger, "experiment", None)
        if experiment is not None and hasattr(experiment, "channel"):
            self.experiment = experiment
            self._channel = experiment.channel(HUMAN_ACTION_TOPIC, HUMAN_ACTION_SCHEMA_NAME, HUMAN_ACTION_SCHEMA)

    def _reset(self, mask: torch.Tensor) -> None:
        self.source.reset(mask)

    def _act(self, td: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        action, intervene = self.source.act(td)
        self.write(td, action, intervene)
        self.steps += 1
        return action, intervene

    def write(self, td: TensorDictBase, action: torch.Tensor, intervene: torch.Tensor) -> None:
        slot = self.slot
        agent_action = td.get(AGENT_ACTION, None)
        agent_action = torch.zeros_like(action[slot]) if agent_action is None else agent_action[slot]
        if self.experiment is not None:
            message = {
                "step": self.steps,
                "slot": slot,
                "intervene": bool(intervene[slot, 0]),
                "action": action[slot].tolist(),
                "agent_action": agent_action.tolist(),
            }
            self.experiment.write(HUMAN_ACTION_TOPIC, self._channel, json.dumps(message).encode())
            self.experiment.flush()
        if self.record is not None:
            observation = td.get(OBSERVATION)[slot]
            if self.obs_norm is not None:
                loc, scale = self.obs_norm
                observation = observation * scale.to(observation.device) + loc.to(observation.device)
            self.record.append(
                {
                    "observation": observation,
                    "action": action[slot],
                    "agent.action": agent_action,
                    "human.intervene": intervene[slot],
                    "step": torch.tensor(self.steps),
                }
            )


def record_fields(obs_dim: int, action_dim: int) -> dict[str, tuple[torch.dtype, tuple[int, ...]]]:
    """The ``DemonstrationStream`` fields ``LiveHuman`` writes."""
    return {
        "observation": (torch.float32, (obs_dim,)),
        "action": (torch.float32, (action_dim,)),
        "agent.action": (torch.float32, (action_dim,)),
        "human.intervene": (torch.bool, (1,)),
        "step": (torch.int64, ()),
    }


def live_human(
    input: str,
    env,
    *,
    demonstrations_dir: str | Path | None = None,
    driver: str = "person",
    control_hz: float | None = None,
    size_px: int = 640,
    view_m: float = 120.0,
    slot: int = 0,
    title: str = "codriver",
    options: Mapping | None = None,
) -> LiveHuman:
    """A person driving slot ``slot`` of ``env`` from ``input`` in a new ``DriveWindow``; with
    ``demonstrations_dir`` every step goes to a stream there (``<dir>/<UTC time>_<driver>``)."""
    base = getattr(env, "base_env", env)
    window = DriveWindow(env, control_hz=control_hz, size_px=size_px, view_m=view_m, slot=slot, title=title)
    source = input_source(input, window, base.scenario.cfg.action_layout, slot=slot, **dict(options or {}))
    human = LiveHuman(source, window, input=input)
    if demonstrations_dir is not None:
        human.start_recording(demonstrations_dir, driver)
    return human


class TrainingHuman(LiveHuman):
    """``codriver-train human=keyboard|wheel``: a person driving slot 0 of the trainer's env (the
    env ``expert`` is bound to) in a window; with ``record`` every step is streamed to
    ``<run dir>/demonstrations`` once the run starts (``attach_run``). The trainer passes
    ``action_spec`` and ``seed``, which a person does not need."""

    def __init__(
        self,
        *,
        expert,
        action_spec=None,
        seed: int | None = None,
        input: str = "keyboard",
        record: bool = True,
        driver: str = "person",
        size_px: int = 640,
        view_m: float = 120.0,
    ) -> None:
        built = live_human(input, expert.env, size_px=size_px, view_m=view_m, title=f"codriver-train: {input}")
        super().__init__(built.source, built.window, input=input)
        self.driver, self.record_run = driver, record

    def attach_run(self, *, logger=None, obs_norm=None, run_dir=None) -> None:
        super().attach_run(logger=logger, obs_norm=obs_norm, run_dir=run_dir)
        if self.record_run and run_dir is not None and self.record is None:
            self.start_recording(Path(run_dir) / "demonstrations", self.driver)
