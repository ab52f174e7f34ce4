"""The live window headless (SDL's dummy driver) with injected pygame events: keys and joystick
axes reach the human sources with the ramps and the motion gate of collectors/humans/real.py, the
heads-up line follows who drives, and codriver-drive's loop applies the person's action."""

from __future__ import annotations

import pygame
import pytest
import torch

from codriver.drive import DriveArgs, drive, session_env_and_policy
from codriver.envs import make_env
from codriver.keys import AGENT_ACTION, OBSERVATION
from codriver.window.humans import live_human


def _td(env):
    td = env.reset()
    td.set(AGENT_ACTION, torch.zeros(1, 2))
    return td


def _key(kind, key):
    pygame.event.post(pygame.event.Event(kind, key=key, mod=0, unicode="", scancode=0))


def _axis(axis, value):
    pygame.event.post(pygame.event.Event(pygame.JOYAXISMOTION, joy=0, instance_id=0, axis=axis, value=value))


@pytest.fixture(scope="module")
def overtake_env():
    return make_env("overtake", batch_size=1, compile=False)


def test_keys_ramp_steering_and_take_over(overtake_env):
    human = live_human("keyboard", overtake_env, size_px=128)
    human.window.rate.period_s = 1e-3  # the window's clock, not the env's, paces the test
    td = _td(overtake_env)
    action, intervene = human.act(td)
    assert not intervene.any() and (action == 0).all()
    _key(pygame.KEYDOWN, pygame.K_LEFT)
    for k in range(1, 4):  # steer_rate 2 / s at 20 Hz: +0.1 a step toward the left stop (+1)
        action, intervene = human.act(td)
        assert action[0, 0].item() == pytest.approx(0.1 * k) and intervene.all()
    _key(pygame.KEYUP, pygame.K_LEFT)
    action, intervene = human.act(td)  # released: back toward 0 at 4 / s, and control returns
    assert action[0, 0].item() == pytest.approx(0.1) and not intervene.any()
    _key(pygame.KEYDOWN, pygame.K_SPACE)  # space toggles control without a key held
    assert human.act(td)[1].all()
    assert "HUMAN" in human.window.hud_line("HUMAN") and human.window.interventions == 1
    _key(pygame.KEYDOWN, pygame.K_ESCAPE)
    human.act(td)
    assert human.window.closed


def test_wheel_motion_gate_from_axis_events(overtake_env):
    human = live_human("wheel", overtake_env, size_px=128)
    human.window.rate.period_s = 1e-3
    td = _td(overtake_env)
    action, intervene = human.act(td)
    assert not intervene.any() and action[0].tolist() == [0.0, 0.0]  # untouched pedals read as released
    _axis(0, -0.3)  # most wheels: positive to the right, so -0.3 steers left (+0.3 in codriver)
    action, intervene = human.act(td)
    assert action[0, 0].item() == pytest.approx(0.3) and intervene.all()
    still = [human.act(td)[1].item() for _ in range(5)]  # within 0.01 over 5 frames: hands back
    assert still[-1] is False and still[0] is True
    _axis(1, 0.0)  # accelerator half down (released +1, pressed -1)
    action, intervene = human.act(td)
    assert action[0, 1].item() == pytest.approx(0.5) and intervene.all()


def test_gamepad_triggers_are_the_pedals(overtake_env):
    human = live_human("gamepad", overtake_env, size_px=128)
    human.window.rate.period_s = 1e-3
    td = _td(overtake_env)
    assert human.act(td)[0][0].tolist() == [0.0, 0.0]
    _axis(4, 1.0)  # left trigger fully pressed: brake
    action, intervene = human.act(td)
    assert action[0, 1].item() == pytest.approx(-1.0) and intervene.all()


def test_drive_applies_the_persons_action_and_records_it(tmp_path):
    env, policy, _, obs_norm = session_env_and_policy(DriveArgs(env="overtake", policy="expert"))
    human = live_human("keyboard", env, size_px=128, demonstrations_dir=tmp_path)
    human.attach_run(obs_norm=obs_norm)
    human.window.rate.period_s = 1e-3
    result = drive(env, policy, human, max_steps=3)  # nobody touches a key: the autopilot drives
    assert result == {"steps": 3, "episodes": 0, "human_steps": 0, "interventions": 0}
    _key(pygame.KEYDOWN, pygame.K_DOWN)
    result = drive(env, policy, human, max_steps=4)
    assert result["human_steps"] == 4 and result["interventions"] == 1
    ticks = human.window.ticks
    assert len(ticks) == 7 and all(t.shown_s <= t.polled_s <= t.applied_s for t in ticks)
    from codriver.collectors.demonstrations import load_demonstrations

    demos, metadata = load_demonstrations(human.record.path)
    assert metadata["scenario"] == "overtake" and metadata["input"] == "keyboard" and demos.batch_size == (7,)
    assert demos["human", "intervene"].squeeze(-1).tolist() == [False] * 3 + [True] * 4
    # brake held: the longitudinal command ramps -0.1 a step (pedal_rate 2 / s at 20 Hz)
    torch.testing.assert_close(demos["action"][3:, 1], torch.tensor([-0.1, -0.2, -0.3, -0.4]))
    assert demos[OBSERVATION].shape == (7, env.observation_spec[OBSERVATION].shape[-1])
