"""The live pygame window a person drives in: the bird's-eye scene (``SceneRenderer``) above a
heads-up line (who drives, speed, step, interventions, late ticks), the control-rate clock, and the
inputs (keyboard keys, joystick axes) gathered from pygame's event queue.

The window is the clock of a human in the loop. A human source calls ``tick()`` once per control
step, before it decides its action: the frame of the state that action applies to is shown, the
remaining time of the tick goes to ``idle(deadline_s)`` (e.g. learner updates) and then to sleep,
and the events that arrived meanwhile are read last, so an input reaches the action of the very
next env step. Every tick's times are kept in ``ticks`` (``TickTimes``) for latency measurements.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from codriver.collectors.humans.real import Rate
from codriver.envs.render import GRASS
from codriver.window.scene import SceneRenderer, import_pygame

HUD_PX = 28
HUD_TEXT, HUD_BACK, HUD_HUMAN = (235, 235, 235), (25, 25, 30), (255, 200, 40)
KEY_NAMES = {"space": " "}
"""pygame key names that differ from the matplotlib names of ``KeyboardHuman``'s keymap."""
KMH_PER_MPS = 3.6


@dataclass
class TickTimes:
    """Monotonic times (s) of one control tick: frame shown, events read, and (set by the drive
    loop once the env has stepped) the action applied; ``inputs``: key and axis events read."""

    shown_s: float
    polled_s: float
    inputs: int = 0
    applied_s: float | None = None


class DriveWindow:
    """A pygame window on env slot ``slot`` of ``env``, ticking at ``control_hz``.

    Args:
        env: the ``DrivingEnv`` (or a TransformedEnv around one) being driven.
        control_hz: the tick rate (the env's control rate, 1 / dt_s, by default).
        size_px, view_m: the scene's size and the world width it shows.
        title: the window caption.
        max_ticks_kept: how many ``TickTimes`` are kept (the oldest go first).

    Hooks: ``on_key(name, pressed)`` consumes the keys; ``axes`` holds the last value of each
    joystick axis; ``driver() -> (label, in_control)`` supplies the heads-up's first field;
    ``idle(deadline_s)`` gets the rest of each tick; ``on_mouse(kind, pos_px, button)`` receives
    the mouse's ``"down"``, ``"move"`` and ``"up"`` events at window pixels (``scene_point`` maps one
    to the world: a pointing interface); ``overlays`` are drawn over the scene, each called with the
    screen surface; ``status`` is appended to the heads-up line. ``closed`` turns True when the
    window is closed or Escape is pressed.
    """

    def __init__(
        self,
        env,
        *,
        control_hz: float | None = None,
        size_px: int = 640,
        view_m: float = 120.0,
        slot: int = 0,
        title: str = "codriver",
        max_ticks_kept: int = 100_000,
    ) -> None:
        pg = self.pygame = import_pygame()
        base = getattr(env, "base_env", env)
        self.env = base
        self.slot = slot
        hz = 1.0 / float(base.scenario.cfg.dt_s) if control_hz is None else control_hz
        self.rate = Rate(hz)
        pg.display.init()
        pg.font.init()
        pg.joystick.init()
        self.screen = pg.display.set_mode((size_px, size_px + HUD_PX))
        pg.display.set_caption(title)
        self.font = pg.font.Font(None, 24)
        self.scene = SceneRenderer(base, size_px=size_px, view_m=view_m)
        self.joysticks: dict[int, object] = {}
        self.axes: dict[int, float] = {}
        self.on_key: Callable[[str, bool], None] | None = None
        self.driver: Callable[[], tuple[str, bool]] = lambda: ("agent", False)
        self.idle: Callable[[float], None] | None = None
        self.on_mouse: Callable[[str, tuple[int, int], int], None] | None = None
        self.overlays: list[Callable[[object], None]] = []
        self._mouse_kinds = {pg.MOUSEBUTTONDOWN: "down", pg.MOUSEMOTION: "move", pg.MOUSEBUTTONUP: "up"}
        self.ticks: list[TickTimes] = []
        self.max_ticks_kept = max_ticks_kept
        self.steps = 0
        self.interventions = 0
        self._was_in_control = False
        self.closed = False
        self.status = ""

    # -- one control tick ---------------------------------------------------------------------
    def tick(self) -> None:
        """Show the current state, spend the rest of the tick (``idle``, then sleep), read the inputs."""
        shown_s = self.draw()
        if self.idle is not None:
            self.idle(time.monotonic() + self.rate.remaining_s())
        self.rate.wait()
        inputs = self.poll()
        if len(self.ticks) >= self.max_ticks_kept:
            del self.ticks[: len(self.ticks) // 2]
        self.ticks.append(TickTimes(shown_s=shown_s, polled_s=time.monotonic(), inputs=inputs))
        self.steps += 1

    def applied(self) -> None:
        """Mark the last tick's action as applied (the env has stepped with it)."""
        if self.ticks and self.ticks[-1].applied_s is None:
            self.ticks[-1].applied_s = time.monotonic()

    def draw(self) -> float:
        """Draw the scene and the heads-up line, flip; returns the time the frame was shown."""
        pg = self.pygame
        self.screen.fill(GRASS)
        self.draw_view()
        for overlay in self.overlays:
            overlay(self.screen)
        label, in_control = self.driver()
        if in_control and not self._was_in_control:
            self.interventions += 1
        self._was_in_control = in_control
        pg.draw.rect(self.screen, self.hud_background(), pg.Rect(0, 0, self.screen.get_width(), HUD_PX))
        text = self.font.render(self.hud_line(label), True, HUD_HUMAN if in_control else HUD_TEXT)
        self.screen.blit(text, (8, (HUD_PX - text.get_height()) // 2))
        pg.display.flip()
        return time.monotonic()

    def draw_view(self) -> None:
        """Draw what the person sees below the heads-up line: the scene of the window's slot."""
        self.scene.draw(self.screen, self.slot, (0, HUD_PX))

    def hud_background(self) -> tuple[int, int, int]:
        return HUD_BACK

    def hud_line(self, label: str) -> str:
        car = self.env.drive_state.vehicle
        speed_mps = float(torch.hypot(car.vx_mps[self.slot], car.vy_mps[self.slot]))
        line = (
            f"{label} | {speed_mps * KMH_PER_MPS:5.1f} km/h | step {self.steps} | "
            f"interventions {self.interventions} | late {self.rate.overruns}"
        )
        return f"{line} | {self.status}" if self.status else line

    def poll(self) -> int:
        """Hand the queued key and joystick events to ``on_key`` / ``axes``, mouse events to
        ``on_mouse``; notice closing. Returns how many key and axis events were read."""
        pg = self.pygame
        inputs = 0
        for event in pg.event.get():
            if event.type == pg.QUIT or (event.type == pg.KEYDOWN and event.key == pg.K_ESCAPE):
                self.closed = True
            elif event.type in (pg.KEYDOWN, pg.KEYUP) and self.on_key is not None:
                name = pg.key.name(event.key)
                self.on_key(KEY_NAMES.get(name, name), event.type == pg.KEYDOWN)
                inputs += 1
            elif event.type == pg.JOYAXISMOTION:
                self.axes[event.axis] = float(event.value)
                inputs += 1
            elif event.type in self._mouse_kinds and self.on_mouse is not None:
                self.on_mouse(self._mouse_kinds[event.type], tuple(event.pos), getattr(event, "button", 0))
            elif event.type == pg.JOYDEVICEADDED:
                joystick = pg.joystick.Joystick(event.device_index)
                self.joysticks[joystick.get_instance_id()] = joystick

        return inputs

    def view_center_m(self) -> tuple[float, float]:
        """The world point at the scene's centre: the car of the window's slot."""
        car = self.env.drive_state.vehicle
        return float(car.x_m[self.slot]), float(car.y_m[self.slot])

    def scene_point(self, pos_px: tuple[int, int]) -> tuple[float, float]:
        """The world point (x_m, y_m) under window pixel ``pos_px`` (the scene is below the heads-up line)."""
        col_row = np.array([pos_px[0], pos_px[1] - HUD_PX], dtype=np.float64)
        x_m, y_m = self.scene.to_world(col_row, self.view_center_m())
        return float(x_m), float(y_m)

    def window_px(self, xy_m: np.ndarray) -> np.ndarray:
        """[..., 2] window pixels (col, row) of world points [..., 2] (the inverse of ``scene_point``)."""
        return self.scene.to_screen(np.asarray(xy_m, dtype=np.float64), self.view_center_m()) + (0.0, HUD_PX)

    def read_axes(self, count: int) -> list[float]:
        """The last value of axes 0..count-1 (0 for an axis that has not moved yet)."""
        return [self.axes.get(i, 0.0) for i in range(count)]

    def close(self) -> None:
        self.pygame.display.quit()
