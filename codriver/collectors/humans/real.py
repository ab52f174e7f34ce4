"""A real human at the keyboard or at a steering wheel / gamepad, at the control rate.

Keys ramp the steering and the pedals the way the PHIL-TD3 and MetaDrive keyboard interfaces do:
while a steering or pedal key is held the command moves toward its end stop at a fixed rate, and
back toward zero once released; holding any driving key means the human has control (HACO's "any key
implies takeover"), and the takeover key toggles control without a key held. ``act`` paces the loop
to the control rate, so the human never drives a faster-than-real-time simulation.

The window is optional and imported lazily: ``KeyboardWindow`` (matplotlib's event loop, which
codriver depends on anyway) feeds key events into ``KeyboardHuman.press`` / ``release``; any other
front end (pygame, a test) can call those two methods directly.

``WheelHuman`` reads the axes of a steering wheel or gamepad (``PygameJoystick``, or any injected
reader) and decides who drives with Hug-DRL's motion gate (its released code): the human takes
over when the wheel moves by more than 0.02 between frames, or a pedal is pressed, and hands back
once the wheel has stayed within 0.01 over the last 5 frames with the pedals released.
"""

from __future__ import annotations

import os
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence

import torch
from tensordict import TensorDictBase

from codriver.collectors.humans.base import HumanSource
from codriver.envs.actions import action_names, compose_action

DEFAULT_KEYMAP: Mapping[str, str] = {
    "left": "steer_left",
    "a": "steer_left",
    "right": "steer_right",
    "d": "steer_right",
    "up": "accelerate",
    "w": "accelerate",
    "down": "brake",
    "s": "brake",
    " ": "takeover",
}
"""matplotlib key names -> commands."""

COMMANDS = ("steer_left", "steer_right", "accelerate", "brake", "takeover")


class Rate:
    """Keeps a loop at ``hz`` ticks per second: ``wait()`` sleeps until the next tick.

    A tick that comes late (the loop body took longer than the period) is counted in ``overruns``
    and the schedule restarts from now instead of trying to catch up.
    """

    def __init__(
        self,
        hz: float,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        if not hz > 0.0:
            raise ValueError(f"Rate: hz must be > 0, got {hz}")
        self.period_s = 1.0 / hz
        self.clock = clock
        self.sleep = sleep
        self.overruns = 0
        self._deadline: float | None = None

    def remaining_s(self) -> float:
        """Seconds left until the next tick (0 before the first ``wait`` and once it is due)."""
        return 0.0 if self._deadline is None else max(self._deadline - self.clock(), 0.0)

    def wait(self) -> None:
        now = self.clock()
        if self._deadline is None:
            self._deadline = now + self.period_s
            return
        if now > self._deadline:
            self.overruns += 1
            self._deadline = now + self.period_s
            return
        self.sleep(self._deadline - now)
        self._deadline += self.period_s


def ramp(value: torch.Tensor, up: bool, down: bool, rate: float, return_rate: float, dt: float) -> torch.Tensor:
    """One step of a key-driven command in [-1, 1]: toward +1 while ``up`` is held, toward -1
    while ``down`` is held (both or neither: back toward 0 at ``return_rate``)."""
    if up != down:
        target = 1.0 if up else -1.0
        return (value + target * rate * dt).clamp(-1.0, 1.0)
    step = return_rate * dt
    return torch.where(value.abs() <= step, torch.zeros_like(value), value - step * value.sign())


class KeyboardHuman(HumanSource):
    """A human driving one env slot from the keyboard.

    Args:
        layout: the env's action layout, ``"throttle_brake"`` or ``"accelerate_brake"``.
        control_hz: the env's control rate; ``act`` waits for the next tick when ``pace``.
        steer_rate, steer_return_rate: steering ramp while a key is held / after release, in
            full-scale units per second.
        pedal_rate, pedal_return_rate: the same for the longitudinal command.
        slot: the env slot the human drives; the others get J = 0.
        keymap: key name -> command (``COMMANDS``), matplotlib key names by default.
        clock, sleep: injected for tests; real time by default.
        window: an optional front end with ``poll()`` (``KeyboardWindow``), polled each step.
    """

    def __init__(
        self,
        layout: str = "throttle_brake",
        *,
        control_hz: float = 20.0,
        steer_rate: float = 2.0,
        steer_return_rate: float = 4.0,
        pedal_rate: float = 2.0,
        pedal_return_rate: float = 4.0,
        slot: int = 0,
        keymap: Mapping[str, str] = DEFAULT_KEYMAP,
        pace: bool = True,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        window=None,
    ) -> None:
        super().__init__(seed=None)
        action_names(layout)  # validates the layout name
        unknown = sorted(set(keymap.values()) - set(COMMANDS))
        if unknown:
            raise ValueError(f"KeyboardHuman: unknown commands {unknown} in keymap; known: {COMMANDS}")
        self.layout = layout
        self.dt_s = 1.0 / control_hz
        self.steer_rate, self.steer_return_rate = steer_rate, steer_return_rate
        self.pedal_rate, self.pedal_return_rate = pedal_rate, pedal_return_rate
        self.slot = slot
        self.keymap = dict(keymap)
        self.rate = Rate(control_hz, clock, sleep) if pace else None
        self.window = window
        self.held: set[str] = set()
        self.takeover = False
        self.steer = torch.zeros(())
        self.longitudinal = torch.zeros(())

    def press(self, key: str) -> None:
        command = self.keymap.get(key)
        if command == "takeover":
            self.takeover = not self.takeover
        elif command is not None:
            self.held.add(command)

    def release(self, key: str) -> None:
        self.held.discard(self.keymap.get(key, ""))

    @property
    def in_control(self) -> bool:
        return self.takeover or bool(self.held)

    def _init_state(self, batch_size: int, device: torch.device) -> dict[str, torch.Tensor]:
        if not 0 <= self.slot < batch_size:
            raise ValueError(f"KeyboardHuman: slot {self.slot} is outside the env's {batch_size} slots")
        return {}

    def _act(self, td: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        if self.rate is not None:
            self.rate.wait()
        if self.window is not None:
            self.window.poll()
        held = self.held
        self.steer = ramp(
            self.steer,
            "steer_left" in held,
            "steer_right" in held,
            self.steer_rate,
            self.steer_return_rate,
            self.dt_s,
        )
        self.longitudinal = ramp(
            self.longitudinal,
            "accelerate" in held,
            "brake" in held,
            self.pedal_rate,
            self.pedal_return_rate,
            self.dt_s,
        )
        slot_action = compose_action(self.steer.reshape(1), self.longitudinal.reshape(1), self.layout)
        action = torch.zeros(self.batch_size, slot_action.shape[-1], device=self.device)
        action[self.slot] = slot_action[0].to(self.device)
        intervene = torch.zeros(self.batch_size, 1, dtype=torch.bool, device=self.device)
        intervene[self.slot] = self.in_control
        return action, intervene


class KeyboardWindow:
    """A live matplotlib window that feeds its key events into a ``KeyboardHuman``.

    It shows a heads-up line (who drives, steering and pedal commands, step count, late ticks) and,
    when given, the latest RGB frame (``show(frame)``, e.g. the env's bird's-eye render).
    ``figure`` is injected for tests; by default a new pyplot figure opens in interactive mode.
    """

    def __init__(self, human: KeyboardHuman, *, title: str = "codriver: keyboard", figure=None) -> None:
        if figure is None:
            import matplotlib.pyplot as plt

            plt.ion()
            figure = plt.figure(title)
            figure.show()
        self.human = human
        self.figure = figure
        self.axes = figure.add_subplot(1, 1, 1)
        self.axes.set_axis_off()
        self.hud = self.axes.set_title("")
        self.image = None
        self.steps = 0
        figure.canvas.mpl_connect("key_press_event", lambda event: human.press(event.key))
        figure.canvas.mpl_connect("key_release_event", lambda event: human.release(event.key))
        human.window = self

    def show(self, frame) -> None:
        """Display an RGB frame [H, W, 3] (uint8 tensor or array)."""
        frame = frame.cpu().numpy() if isinstance(frame, torch.Tensor) else frame
        if self.image is None:
            self.image = self.axes.imshow(frame)
        else:
            self.image.set_data(frame)

    def poll(self) -> None:
        """Update the heads-up line and let the GUI deliver pending key events."""
        human = self.human
        self.steps += 1
        overruns = human.rate.overruns if human.rate is not None else 0
        self.hud.set_text(
            f"{'HUMAN' if human.in_control else 'agent'} | steer {float(human.steer):+.2f} "
            f"| pedal {float(human.longitudinal):+.2f} | step {self.steps} | late {overruns}"
        )
        self.figure.canvas.draw_idle()
        self.figure.canvas.flush_events()


DEFAULT_WHEEL_AXES: Mapping[str, int] = {"steer": 0, "accelerate": 1, "brake": 2}
"""Axis index per input; wheels differ, so check yours (e.g. with ``PygameJoystick().read()``)."""


class PygameJoystick:
    """Reads the axes of joystick ``index`` (a steering wheel, pedals, a gamepad) through pygame,
    imported on construction; ``read()`` -> the axis values in [-1, 1]."""

    def __init__(self, index: int = 0) -> None:
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        try:
            import pygame
        except ImportError as error:
            raise ImportError("PygameJoystick needs pygame: pip install 'codriver[human]'") from error

        pygame.joystick.init()
        count = pygame.joystick.get_count()
        if index >= count:
            raise RuntimeError(f"PygameJoystick: joystick {index} not found ({count} connected)")
        pygame.display.init()
        self.pygame = pygame
        self.joystick = pygame.joystick.Joystick(index)

    def read(self) -> list[float]:
        self.pygame.event.pump()
        return [self.joystick.get_axis(i) for i in range(self.joystick.get_numaxes())]


class WheelHuman(HumanSource):
    """A human at a steering wheel with pedals (or a gamepad) driving one env slot.

    Args:
        read_axes: ``read_axes() -> sequence of raw axis values``, e.g. ``PygameJoystick().read``.
        layout: the env's action layout, ``"throttle_brake"`` or ``"accelerate_brake"``.
        axes: axis index of ``steer``, ``accelerate`` and ``brake``.
        steer_sign: +1 if the wheel axis is positive to the left (codriver's convention), -1 if
            positive to the right (most wheels).
        pedal_released, pedal_pressed: raw pedal axis values at rest and fully pressed.
        engage_delta: wheel motion between two frames that hands control to the human.
        release_delta, release_frames: control returns once the wheel has moved less than
            release_delta over the last release_frames frames with both pedals released.
        pedal_deadzone: a pedal beyond this (0..1) holds control with the human.
        control_hz, slot, pace, clock, sleep: as for ``KeyboardHuman``.
    """

    def __init__(
        self,
        read_axes: Callable[[], Sequence[float]],
        layout: str = "throttle_brake",
        *,
        axes: Mapping[str, int] = DEFAULT_WHEEL_AXES,
        steer_sign: float = -1.0,
        pedal_released: float = 1.0,
        pedal_pressed: float = -1.0,
        engage_delta: float = 0.02,
        release_delta: float = 0.01,
        release_frames: int = 5,
        pedal_deadzone: float = 0.05,
        control_hz: float = 20.0,
        slot: int = 0,
        pace: bool = True,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        super().__init__(seed=None)
        action_names(layout)  # validates the layout name
        missing = sorted({"steer", "accelerate", "brake"} - set(axes))
        if missing:
            raise ValueError(f"WheelHuman: axes lacks {missing}")
        if pedal_released == pedal_pressed:
            raise ValueError("WheelHuman: pedal_released and pedal_pressed must differ")
        if release_frames < 2:
            raise ValueError(f"WheelHuman: release_frames must be >= 2, got {release_frames}")
        self.read_axes = read_axes
        self.layout = layout
        self.axes = dict(axes)
        self.steer_sign = steer_sign
        self.pedal_released, self.pedal_pressed = pedal_released, pedal_pressed
        self.engage_delta, self.release_delta = engage_delta, release_delta
        self.pedal_deadzone = pedal_deadzone
        self.slot = slot
        self.rate = Rate(control_hz, clock, sleep) if pace else None
        self.wheel_history: deque[float] = deque(maxlen=release_frames)
        self.in_control = False

    def _init_state(self, batch_size: int, device: torch.device) -> dict[str, torch.Tensor]:
        if not 0 <= self.slot < batch_size:
            raise ValueError(f"WheelHuman: slot {self.slot} is outside the env's {batch_size} slots")
        return {}

    def pedal(self, raw: float) -> float:
        """A raw pedal axis value -> pedal position in [0, 1] (0 released)."""
        position = (raw - self.pedal_released) / (self.pedal_pressed - self.pedal_released)
        return min(max(position, 0.0), 1.0)

    def _act(self, td: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        if self.rate is not None:
            self.rate.wait()
        raw = self.read_axes()
        wheel = float(raw[self.axes["steer"]])
        accelerate, brake = self.pedal(raw[self.axes["accelerate"]]), self.pedal(raw[self.axes["brake"]])
        history = self.wheel_history
        history.append(wheel)
        moved = len(history) >= 2 and abs(history[-1] - history[-2]) > self.engage_delta
        pressed = max(accelerate, brake) > self.pedal_deadzone
        still = len(history) == history.maxlen and max(history) - min(history) < self.release_delta
        self.in_control = moved or pressed or (self.in_control and not still)

        steer = min(max(self.steer_sign * wheel, -1.0), 1.0)
        if self.layout == "accelerate_brake":
            slot_action = torch.tensor([steer, accelerate, brake])
        else:
            slot_action = torch.tensor([steer, accelerate - brake])
        action = torch.zeros(self.batch_size, slot_action.shape[-1], device=self.device)
        action[self.slot] = slot_action.to(self.device)
        intervene = torch.zeros(self.batch_size, 1, dtype=torch.bool, device=self.device)
        intervene[self.slot] = self.in_control
        return action, intervene
