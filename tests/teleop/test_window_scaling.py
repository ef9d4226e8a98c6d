"""The window scales the endoscope image smoothly (no nearest-neighbour blocks) and shows the
task's guidance line in the colour of the tool it names."""

import numpy as np
import pytest

from roboscope_gym.teleop import window as win


@pytest.fixture
def dummy_video(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    import pygame

    yield pygame
    pygame.display.quit()
    win._open_windows = win._event_claims = 0


def test_the_image_is_scaled_smoothly_to_the_window(dummy_video):
    pygame = dummy_video
    img = np.zeros((240, 320, 3), np.uint8)
    img[:, ::2] = 255  # one-pixel stripes: nearest neighbour gives 3-px blocks of 0 and 255 only
    w = win.OnsiteWindow(size=(960, 720))
    w.open()
    try:
        w.show({"endoscope": img})
        shown = pygame.surfarray.array3d(w.surface).transpose(1, 0, 2)[300:420, 100:860, 0].astype(int)
    finally:
        w.close()
    between = ((shown > 20) & (shown < 235)).mean()
    assert between > 0.3, between  # smooth: most pixels lie between the stripes' two values
    assert np.abs(np.diff(shown, axis=1)).max() < 255  # and no hard 0 -> 255 step


def test_the_guidance_line_is_in_the_colour_of_the_tool_it_names():
    lines = dict(win.overlay_lines({"guidance": "target 1 of 4: touch the ringed target with the LEFT tool (blue)"}))
    assert list(lines.values()) == [win.TOOL_COLOR["LEFT"]]
    lines = dict(win.overlay_lines({"guidance": "lift the ringed object with the RIGHT tool (yellow), hand it to the "
                                                "LEFT tool"}))
    assert list(lines.values()) == [win.TOOL_COLOR["RIGHT"]]  # the tool that acts now, named first
    lines = dict(win.overlay_lines({"guidance": "target 1 of 4 touched!   target 2 of 4: ... the RIGHT tool"}))
    assert list(lines.values()) == [win.DONE_COLOR]
    assert win.overlay_lines({"guidance": ""}) == []
