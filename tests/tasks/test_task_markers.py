"""Every task shows what to do in the cameras' images: its active target highlighted in the colour
of the tool that must reach it, that tool's tip in the same colour, the same tool named in the
window's line, and feedback when something is done (`Task.visual_markers`, `Task.guidance`)."""

import gymnasium as gym
import numpy as np
import pytest

import roboscope_gym  # noqa: F401  (registers the envs)
from roboscope_gym.model import markers as mk
from roboscope_gym.model.markers import SceneState
from roboscope_gym.tasks import REGISTRY, make_expert

PACKAGE_TASKS = [n for n, s in REGISTRY.items() if "roboscope_gym" in str(s.folder)]


@pytest.mark.parametrize("name", PACKAGE_TASKS)
def test_every_task_highlights_its_target_and_names_the_tool_that_must_reach_it(name):
    spec = REGISTRY[name]
    env = gym.make(spec.gym_id, **({} if spec.kind == "goal" else {"obs_type": "state"}))
    u = env.unwrapped
    env.reset(seed=3)
    markers = u.task_markers()
    words = u.task_guidance()
    named = [k for k, n in enumerate(mk.TOOL_NAMES) if f"the {n} tool" in words]
    assert len(named) >= 1, words
    arm = named[0]
    assert mk.TOOL_COLOUR_NAMES[arm] in words
    colour = mk.tool_rgba(arm)[:3]
    # the target's highlight (a marker of the tool's colour not on a tool) and the tool's tip
    assert any(m.tool is None and m.rgba[:3] == colour for m in markers), markers
    assert any(m.tool == arm and m.rgba[:3] == colour for m in markers), markers
    # the markers ride with the scene to the renderer
    st = u.scene_state()
    assert isinstance(st, SceneState) and len(st.markers) == len(markers)
    env.close()


def _blue(img):
    """Pixels in the left tool's marker colour (blue, brighter than red and green)."""
    img = img.astype(int)
    return (img[..., 2] > 150) & (img[..., 2] - img[..., 0] > 90) & (img[..., 2] - img[..., 1] > 30)


def test_the_active_target_highlight_is_in_the_image_and_moves_with_the_target():
    env = gym.make("RoboScope/TargetTouch-v1", obs_type="pixels_agent_pos", cameras=("endoscope",))
    u = env.unwrapped
    env.reset(seed=2)
    task = u.task
    st = u.scene_state()
    img = u.render_scene(st)["endoscope"]
    plain = u.render_scene(SceneState(*st))["endoscope"]  # the same scene with no markers
    assert _blue(img).sum() > 20 + _blue(plain).sum()
    # target 3 (index 2, the left tool's again): the highlight moves there
    task.active = 2
    task._show(u.view)
    img2 = u.render_scene(u.scene_state())["endoscope"]
    plain2 = u.render_scene(SceneState(*u.scene_state()))["endoscope"]
    ring1 = _blue(img) & ~_blue(plain)
    ring2 = _blue(img2) & ~_blue(plain2)
    c1 = np.array(np.nonzero(ring1)).mean(axis=1)
    c2 = np.array(np.nonzero(ring2)).mean(axis=1)
    assert np.linalg.norm(c1 - c2) > 10, (c1, c2)
    env.close()


def test_a_touched_target_flashes_and_the_window_says_so():
    env = gym.make("RoboScope/TargetTouch-v1", obs_type="state")
    u = env.unwrapped
    expert = make_expert("target_touch")
    obs, _ = env.reset(seed=5)
    expert.reset(u.view, u.task)
    assert "target 1 of 4" in u.task_guidance() and "LEFT" in u.task_guidance()
    for _ in range(600):
        obs, *_ = env.step(expert(u.view, u.task, obs))
        if u.task.active == 1:
            break
    assert u.task.active == 1
    done = [m for m in u.task_markers() if m.rgba[:3] == mk.DONE_RGB]
    assert done and np.allclose(done[0].pos, u.task.targets[0])
    words = u.task_guidance()
    assert "target 1 of 4 touched!" in words and "target 2 of 4" in words and "RIGHT" in words
    for _ in range(int(1.0 / u.dt) + 1):  # the flash is brief
        obs, *_ = env.step(expert(u.view, u.task, obs))
    assert not [m for m in u.task_markers() if m.rgba[:3] == mk.DONE_RGB]
    env.close()
