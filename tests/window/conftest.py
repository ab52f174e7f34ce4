import pytest

pytest.importorskip("pygame", reason="the live window needs pygame, the [human] extra: pip install codriver[human]")


@pytest.fixture(autouse=True)
def _headless(monkeypatch):
    """SDL's dummy video and audio drivers: windows open and take injected events without a screen."""
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    monkeypatch.setenv("SDL_AUDIODRIVER", "dummy")
    yield
    import pygame

    pygame.display.quit()
