"""The take-over study's window (take-over thesis §4.8, §4.10, §5.1): while the autopilot drives, a
reading task covers the road (the thesis' participants read an article until the request); when the
take-over request fires, a tone plays (where the machine has a sound device), the road appears and
the heads-up line turns red with "TAKE OVER" beside the speedometer.

``alert_step``: the window tick at which the request was first shown (None before), so that a
reaction can be timed against what the person saw.
"""

from __future__ import annotations

import textwrap
import time

import numpy as np

from codriver.window.window import HUD_PX, DriveWindow

ALERT_BACK = (170, 20, 20)
READING_BACK, READING_TEXT = (245, 242, 232), (30, 30, 30)
ALERT_TONE_HZ, ALERT_TONE_S = 880.0, 0.4
READING_LINE_PX = 22
READING_SCROLL_S = 2.5
"""Seconds per line of the reading task's slow scroll: the text keeps moving, so the eyes stay on it."""
READING_TEXT_DEFAULT = """\
Reading task. Read this text carefully: you will be asked about it when the session ends. Keep your
eyes on the text until the screen asks you to take over; then drive the car to the end of the road.

The first lighthouses were fires kept burning on hilltops near harbours. Later towers raised the
light higher, so that ships could see it from further out to sea, and keepers climbed the stairs
every evening to trim the wicks and polish the glass. A keeper's log recorded the weather, the ships
that passed and the oil that was burnt each night. Lenses made of rings of glass prisms bent the
light of a single lamp into a beam that reached many kilometres. Each lighthouse flashed its own
pattern, so that a navigator could tell one coast from another in the dark. Foghorns sounded when
the light could not be seen. Today most lights run on their own, watched from afar, and the keepers'
cottages have become museums, holiday homes and bird observatories.
"""


def alert_sound(pygame, hz: float = ALERT_TONE_HZ, duration_s: float = ALERT_TONE_S):
    """A sine tone as a ``pygame.mixer.Sound``, or None where no audio device opens."""
    try:
        if pygame.mixer.get_init() is None:
            pygame.mixer.init(frequency=44_100, size=-16, channels=1)
        rate_hz, _, channels = pygame.mixer.get_init()
        t_s = np.arange(int(rate_hz * duration_s)) / rate_hz
        wave = (0.4 * 32767 * np.sin(2 * np.pi * hz * t_s)).astype(np.int16)
        wave = wave if channels == 1 else np.repeat(wave[:, None], channels, axis=1)
        return pygame.sndarray.make_sound(np.ascontiguousarray(wave))
    except (pygame.error, ValueError, ImportError):
        return None


class TorWindow(DriveWindow):
    """A ``DriveWindow`` on a TOR env: the reading task before the request, the road and the alert from it.

    Args (beyond ``DriveWindow``'s): ``reading``: the text of the reading task; ``sound``: play
    the alert tone (where a sound device opens).
    """

    def __init__(self, env, *, reading: str = READING_TEXT_DEFAULT, sound: bool = True, **kwargs) -> None:
        super().__init__(env, **kwargs)
        width = max(20, self.screen.get_width() // 9)
        self.reading_lines = [line for paragraph in reading.split("\n\n") for line in textwrap.wrap(paragraph, width)]
        self.reading_lines += [""] * 2
        self.sound = alert_sound(self.pygame) if sound else None
        self.alert_step: int | None = None
        self.alert_s: float | None = None
        self.situation_start_s = time.monotonic()

    def new_situation(self, label: str) -> None:
        """Back to the reading task for the next situation; ``label`` joins the heads-up line."""
        self.alert_step = self.alert_s = None
        self.situation_start_s = time.monotonic()
        self.status = label

    @property
    def tor_issued(self) -> bool:
        return bool(self.env.task_state.tor_issued[self.slot])

    def draw_view(self) -> None:
        if not self.tor_issued:
            self.draw_reading()
            return
        if self.alert_step is None:
            self.alert_step, self.alert_s = self.steps, time.monotonic()
            if self.sound is not None:
                self.sound.play()
        super().draw_view()

    def draw_reading(self) -> None:
        pg, screen = self.pygame, self.screen
        area = pg.Rect(0, HUD_PX, screen.get_width(), screen.get_height() - HUD_PX)
        pg.draw.rect(screen, READING_BACK, area)
        shown = max(1, (area.height - 16) // READING_LINE_PX)
        first = int((time.monotonic() - self.situation_start_s) / READING_SCROLL_S)
        lines = [self.reading_lines[(first + k) % len(self.reading_lines)] for k in range(shown)]
        for k, line in enumerate(lines):
            screen.blit(self.font.render(line, True, READING_TEXT), (10, area.top + 8 + k * READING_LINE_PX))

    def hud_background(self) -> tuple[int, int, int]:
        return ALERT_BACK if self.tor_issued else super().hud_background()

    def hud_line(self, label: str) -> str:
        return super().hud_line(label if self.tor_issued else "autopilot: read the text")
