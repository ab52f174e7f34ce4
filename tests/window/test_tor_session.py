"""codriver-drive tor-study headless: the reading task before the request, the red heads-up after it,
and a key pressed n ticks after the alert was shown gives a reaction time of n control steps, in a
record the study's loader and the folds' demonstration loader read."""

from __future__ import annotations

import pygame
import pytest
import torch

from codriver.envs import REACTION_METHODS
from codriver.eval.tor_pipeline import load_participants
from codriver.training.demonstrations import fold_demonstrations
from codriver.window.tor_session import TorDriveArgs, main, participant_index, study_session
from codriver.window.tor_window import ALERT_BACK, READING_BACK
from codriver.window.window import HUD_PX

DELAY_TICKS = (5, 12)
"""Ticks between the alert's first frame and the key press, one per situation."""


def _key(kind, key):
    pygame.event.post(pygame.event.Event(kind, key=key, mod=0, unicode="", scancode=0))


class Person:
    """Reads until the alert, steers left ``delay`` ticks after it (off the road soon after), lets go
    once the next situation begins; notes what the window showed before and after the request."""

    def __init__(self, window):
        self.window, self.situation, self.holding = window, -1, False
        self.before, self.after = set(), set()

    def __call__(self, deadline_s: float) -> None:
        window = self.window
        if window.alert_step is None:
            self.before.add(tuple(window.screen.get_at((4, HUD_PX + 4)))[:3])
            if self.holding:
                _key(pygame.KEYUP, pygame.K_LEFT)
                self.holding = False
            return
        self.after.add(tuple(window.screen.get_at((2, 2)))[:3])
        if not self.holding and window.steps - window.alert_step == DELAY_TICKS[self.situation + 1]:
            _key(pygame.KEYDOWN, pygame.K_LEFT)
            self.holding, self.situation = True, self.situation + 1


def test_a_live_participant_is_timed_from_the_alert_and_recorded(tmp_path):
    args = TorDriveArgs(
        participant="P02",
        record=str(tmp_path),
        participants_count=2,
        situations=[2, 2],
        road_length_m=[80, 120],
        pause_s=0.0,
        size_px=96,
    )
    session = study_session(args)
    window = session.window
    window.rate.period_s = 1e-4  # the test's clock, not real time
    person = Person(window)
    window.idle = person
    records = session.run()
    window.close()

    dt_s = getattr(session.env, "base_env", session.env).scenario.cfg.dt_s
    assert session.slots == [2, 3] and len(records) == 2
    for record, ticks in zip(records, DELAY_TICKS, strict=True):
        assert record["reaction_time"] == pytest.approx(ticks * dt_s, abs=dt_s)
        assert REACTION_METHODS[record["reaction_method"]] == "steering"
    assert person.before == {READING_BACK} and person.after == {ALERT_BACK}

    situations, human, live = load_participants(tmp_path)
    assert situations == args.study_situations() and live == {"P02"}
    assert human["P02"]["slot"].tolist() == [2, 3]
    torch.testing.assert_close(
        torch.as_tensor(human["P02"]["reaction_time"]), torch.tensor([r["reaction_time"] for r in records])
    )
    assert human["P02"]["positive"].tolist() == [r["outcome"] == 1 for r in records]
    demos = fold_demonstrations(tmp_path, None)["P02"]
    assert demos.batch_size[0] == session.frames.rows > 0
    assert demos["observation"].shape[-1] == session.env.observation_spec["observation"].shape[-1]
    assert demos["action"][:, 0].max() > 0.1  # steering left, the person's action


def test_participant_ids_are_checked():
    assert participant_index("P12", 12) == 11
    for bad in ("P13", "P00", "p01", "12"):
        with pytest.raises(ValueError, match="expected P01 ... P12"):
            participant_index(bad, 12)


def test_the_command_line_rejects_a_participant_without_situations(tmp_path):
    with pytest.raises(ValueError, match="participant=P04"):
        main(["participant=P04", f"record={tmp_path}", "participants_count=3", "situations=[2,2]"])
