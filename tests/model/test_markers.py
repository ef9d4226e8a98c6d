"""The visual-only markers (`model.markers`): drawn into the cameras' images as user geoms of the
scene, never in the model; `SceneState` carries them beside the 3-tuple every reader unpacks."""

import pickle

import mujoco
import numpy as np
import pytest

from roboscope_gym.model import markers as mk
from roboscope_gym.model.cameras import make_renderer, render_cameras
from roboscope_gym.model.scene import build_model, reset_home


@pytest.fixture(scope="module")
def home():
    m = build_model()
    d = mujoco.MjData(m)
    reset_home(m, d)
    return m, d


def test_scene_state_unpacks_as_before_and_keeps_its_markers_through_pickle():
    ring = mk.ring((0, 0, 0.001), 0.01, (1, 0, 0, 1))
    st = mk.SceneState(np.zeros(2), np.zeros((1, 3)), np.zeros((1, 4)), [ring])
    qpos, mocap_pos, mocap_quat = st
    assert len(st) == 3 and st.markers == (ring,)
    back = pickle.loads(pickle.dumps(st))
    assert back.markers == (ring,) and np.array_equal(back[0], qpos)


def test_bad_markers_are_refused_with_what_is_wrong():
    with pytest.raises(ValueError, match="kind"):
        mk.Marker("torus")
    with pytest.raises(ValueError, match="to="):
        mk.Marker("arrow")
    with pytest.raises(ValueError, match="tool"):
        mk.Marker("sphere", tool=2)


def test_markers_are_drawn_as_scene_geoms_and_the_model_is_untouched(home):
    m, d = home
    ngeom = m.ngeom
    r = make_renderer(m, 120, 160)
    data = mujoco.MjData(m)
    state = (d.qpos.copy(), d.mocap_pos.copy(), d.mocap_quat.copy())
    plain = render_cameras(r, m, data, state, ("endoscope",))["endoscope"]
    n_plain = r.scene.ngeom
    ring = mk.ring((0.0, 0.03, 0.001), 0.02, (0.1, 0.5, 1.0, 1.0), width=0.002)
    marked = render_cameras(r, m, data, mk.SceneState(*state, [ring, mk.pointer((0.0, 0.03, 0.0), (1, 1, 0, 1))]),
                            ("endoscope",))["endoscope"]
    assert r.scene.ngeom == n_plain + mk.RING_SEGMENTS + 1  # the ring's capsules and the arrow
    assert m.ngeom == ngeom  # nothing added to the model
    changed = np.abs(marked.astype(int) - plain).max(axis=-1) > 30
    assert changed.sum() > 40
    ys, xs = np.nonzero(changed)
    blue = marked[ys, xs]
    assert (blue[:, 2] > blue[:, 0]).mean() > 0.5  # drawn in its colour
    r.close()


def test_a_tool_marker_sits_on_that_tool_tip_as_rendered(home):
    m, d = home
    r = make_renderer(m, 120, 160)
    data = mujoco.MjData(m)
    state = (d.qpos.copy(), d.mocap_pos.copy(), d.mocap_quat.copy())
    tip = d.site_xpos[m.site("left/tool_tip").id].copy()
    at_tool = render_cameras(r, m, data, mk.SceneState(*state, [mk.sphere((0, 0, 0), 0.004, (1, 0, 1, 1), tool=0)]),
                             ("endoscope",))["endoscope"]
    at_tip = render_cameras(r, m, data, mk.SceneState(*state, [mk.sphere(tip, 0.004, (1, 0, 1, 1))]),
                            ("endoscope",))["endoscope"]
    plain = render_cameras(r, m, data, state, ("endoscope",))["endoscope"]
    np.testing.assert_array_equal(at_tool, at_tip)
    assert not np.array_equal(at_tool, plain)
    r.close()
