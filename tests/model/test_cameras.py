"""What the cameras see: the box opaque from inside and see-through from outside, the tasks'
markers, the fisheye endoscope, and `roboscope model render`."""

import math

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import roboscope_gym  # noqa: F401  (registers the envs)
from roboscope_gym.config import DEFAULT
from roboscope_gym.model.cameras import CAMERAS, make_renderer, render_cameras
from roboscope_gym.model import mjcf
from roboscope_gym.model.cameras import IN_BOX, LENS_SOURCE, FisheyeLens, camera_groups
from roboscope_gym.model.scene import build_model, reset_home
from roboscope_gym.tasks import make_task

TOOL_PARTS = ("shaft", "jaw_a", "jaw_b")  # the parts of a tool that reach into the box


@pytest.fixture(scope="module")
def home():
    m = build_model(objects=make_task("peg_transfer").objects_xml())
    d = mujoco.MjData(m)
    reset_home(m, d)
    return m, d


def _state(d):
    return d.qpos.copy(), d.mocap_pos.copy(), d.mocap_quat.copy()


def _groups(camera):
    g = np.zeros(mujoco.mjNGROUP, np.uint8)
    g[list(camera_groups(camera))] = 1
    return g


def test_box_walls_collide_unseen_and_are_drawn_opaque_inside_and_see_through_outside(home):
    m, d = home
    walls = [i for i in range(m.ngeom) if m.geom(i).name.startswith(("box/wall_", "box/top_"))]
    assert len(walls) > 4
    for g in walls:
        name = m.geom(g).name.split("/", 1)[1]
        assert m.geom_group[g] == mjcf.COLLISION_GROUP and m.geom_contype[g] == mjcf.STATIC_BIT
        for look, group, opaque in (("in", mjcf.INBOX_GROUP, True), ("out", mjcf.OUTSIDE_GROUP, False)):
            v = m.geom(f"box_look/{look}/{name}").id
            assert m.geom_group[v] == group and m.geom_contype[v] == 0 and m.geom_conaffinity[v] == 0
            assert (m.geom_rgba[v, 3] == 1.0) == opaque
            np.testing.assert_array_equal(m.geom_size[v], m.geom_size[g])
            np.testing.assert_array_equal(d.geom_xpos[v], d.geom_xpos[g])
    # the look comes after everything, task objects included: no body or geom id moved
    look = m.body("box_look").id
    assert look == m.nbody - 1
    assert all(m.geom_bodyid[g] == look for g in range(m.ngeom - 2 * len(walls), m.ngeom))
    assert m.body("pegboard").id < look
    for cam in CAMERAS:
        assert mjcf.COLLISION_GROUP not in camera_groups(cam)
        assert (mjcf.INBOX_GROUP in camera_groups(cam)) == (cam in IN_BOX)


def test_rays_from_the_in_box_cameras_to_the_arms_end_on_the_opaque_box(home):
    m, d = home
    hits = 0
    for cam in IN_BOX:
        eye = d.cam_xpos[m.camera(LENS_SOURCE.get(cam, cam)).id]
        for arm in ("left", "right"):
            points = [d.xpos[m.body(f"{arm}/{b}").id] for b in ("base", "shoulder_link", "forearm_link", "wrist_2_link")]
            points += [d.xpos[m.body(f"{arm}/base").id] + [0, 0, 0.04], d.site_xpos[m.site(f"{arm}/flange").id]]
            for p in points:
                v = p - eye
                dist = np.linalg.norm(v)
                geom = np.array([-1], np.int32)
                x = mujoco.mj_ray(m, d, eye, v / dist, _groups(cam), 1, -1, geom)
                g = int(geom[0])
                assert 0 < x < dist - 0.05, (cam, arm, p)
                assert m.geom_group[g] == mjcf.INBOX_GROUP and m.geom_rgba[g, 3] == 1.0, (cam, m.geom(g).name)
                hits += 1
                # the overview's groups: the same ray meets the see-through acrylic first
                x2 = mujoco.mj_ray(m, d, eye, v / dist, _groups("overview"), 1, -1, geom)
                assert x2 == pytest.approx(x) and m.geom_rgba[geom[0], 3] < 1.0
    assert hits == len(IN_BOX) * 12


def test_in_box_images_show_nothing_of_the_arms_outside(home):
    """Render with and without the arms (links and tool housings, all outside the box): the
    in-box cameras' images are the same pixel for pixel, the overview's are not."""
    m, d = home
    m = build_model(objects=make_task("peg_transfer").objects_xml())  # a private copy to change
    outside = [g for g in range(m.ngeom) if m.geom(g).name.split("/")[0] in ("left", "right")
               and m.geom(g).name.split("/", 1)[1] not in TOOL_PARTS]
    assert len(outside) == 20
    r = make_renderer(m, 120, 160)
    try:
        data = mujoco.MjData(m)
        with_arms = render_cameras(r, m, data, _state(d), CAMERAS)
        m.geom_group[outside] = mjcf.COLLISION_GROUP
        without = render_cameras(r, m, data, _state(d), CAMERAS)
    finally:
        r.close()
    for cam in IN_BOX:
        assert with_arms[cam].std() > 10
        np.testing.assert_array_equal(with_arms[cam], without[cam], err_msg=cam)
    assert np.any(with_arms["overview"] != without["overview"], axis=-1).mean() > 0.02


def test_the_overview_sees_the_box_as_the_collision_geoms_drawn_would(home):
    """The see-through look is the collision geoms' own colours: the overview's image is the one it
    had when the collision geoms were what the cameras drew."""
    m, d = home
    groups = camera_groups("overview")
    as_collision = mujoco.MjvOption()
    for g in range(mujoco.mjNGROUP):
        as_collision.geomgroup[g] = g in groups and g != mjcf.OUTSIDE_GROUP or g == mjcf.COLLISION_GROUP
    r = make_renderer(m, 120, 160)
    try:
        look = render_cameras(r, m, mujoco.MjData(m), _state(d), ("overview",))["overview"]
        r.update_scene(d, camera="overview", scene_option=as_collision)
        drawn = r.render()
        r.update_scene(d, camera="overview", scene_option=mujoco.MjvOption())  # no walls at all
        bare = r.render()
    finally:
        r.close()
    np.testing.assert_array_equal(look, drawn)
    assert np.any(look != bare, axis=-1).mean() > 0.01


def test_the_viewer_draws_the_see_through_box(monkeypatch):
    import mujoco.viewer

    import roboscope_gym.envs.base as base

    class FakeViewer:
        def __init__(self):
            self.opt = mujoco.MjvOption()
            self.synced = 0

        def lock(self):
            import contextlib

            return contextlib.nullcontext()

        def sync(self):
            self.synced += 1

        def close(self):
            pass

    fake = FakeViewer()
    monkeypatch.setattr(base, "display_available", lambda: True)
    monkeypatch.setattr(mujoco.viewer, "launch_passive", lambda model, data: fake)
    env = gym.make("RoboScope/TissuePress-v1", render_mode="human")
    env.reset(seed=0)
    env.render()
    assert fake.synced == 1
    assert list(fake.opt.geomgroup) == [1, 1, 1, 0, 0, 1]
    env.close()


# --- task markers ----------------------------------------------------------------------------------


def _marker_pixels(u, body, camera="endoscope"):
    """Pixels of `camera` that change when the mocap `body` is moved out of sight."""
    st = u.scene_state()
    shown = u.render_scene(st)[camera]
    hidden = (st[0], st[1].copy(), st[2])
    hidden[1][u.model.body(body).mocapid[0]] = [0.0, 0.0, -1.0]
    return int(np.any(u.render_scene(hidden)[camera] != shown, axis=-1).sum())


def test_trajectory_target_and_path_markers(monkeypatch):
    from roboscope_gym.tasks import make_expert
    from roboscope_gym.tasks.trajectory_tracking import task as tt

    env = gym.make("RoboScope/TrajectoryTracking-v1", obs_type="pixels_agent_pos", cameras=("endoscope",))
    u = env.unwrapped
    task, m, d = u.task, u.model, u.data
    for g in range(m.ngeom):
        if m.body(m.geom_bodyid[g]).name in ("target", "path_cone", "path_pyramid"):
            assert m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0
    expert = make_expert("trajectory_tracking")
    shapes = set()
    for seed in (0, 1, 2, 3):
        obs, _ = env.reset(seed=seed)
        expert.reset(u.view, task)
        shapes.add(task.spec.shape)
        for s in tt.SHAPES:
            pos = d.mocap_pos[m.body(f"path_{s}").mocapid[0]]
            if s == task.spec.shape:
                # the drawn path goes through every target of the path (within the 16-gon's sagitta)
                path = task.targets[task.begin:] - pos
                seg = [(p, q) for p, q in tt.path_lines(task.spec)]
                dist = [min(_to_segment(x, p, q) for p, q in seg) for x in path[::10]]
                assert max(dist) < task.spec.bottom * (1 - math.cos(math.pi / 16)) + 1e-9
            else:
                np.testing.assert_array_equal(pos, tt.HIDDEN)
    assert shapes == {"cone", "pyramid"}
    target = m.body("target").mocapid[0]
    for _ in range(30):
        obs, *_ = env.step(expert(u.view, task, obs))
        np.testing.assert_array_equal(d.mocap_pos[target], task.target)
    # visible in the endoscope: the target (away from the tip, at the path's start) and the path
    d.mocap_pos[target] = task.targets[task.begin]
    assert _marker_pixels(u, "target") > 5
    assert _marker_pixels(u, f"path_{task.spec.shape}") > 100
    env.close()


def _to_segment(x, p, q):
    t = np.clip(np.dot(x - p, q - p) / np.dot(q - p, q - p), 0.0, 1.0)
    return float(np.linalg.norm(x - (p + t * (q - p))))


def test_moving_markers_leave_the_physics_alone(monkeypatch):
    """The same episode with the markers moving and with them left where reset put them: the
    same joints, bit for bit."""
    from roboscope_gym.tasks import make_expert
    from roboscope_gym.tasks.tissue_press.task import TissuePress
    from roboscope_gym.tasks.trajectory_tracking.task import TrajectoryTracking

    def run(task_id):
        env = gym.make(task_id, obs_type="state")
        u = env.unwrapped
        expert = make_expert(u.task_name)
        obs, _ = env.reset(seed=4)
        expert.reset(u.view, u.task)
        out = []
        for _ in range(120):
            obs, *_ = env.step(expert(u.view, u.task, obs))
            out.append(np.concatenate([u.data.qpos, u.data.qvel]))
        mocap = u.data.mocap_pos.copy()
        env.close()
        return np.array(out), mocap

    for task_id, cls in (("RoboScope/TrajectoryTracking-v1", TrajectoryTracking),
                         ("RoboScope/TissuePress-v1", TissuePress)):
        moving, mocap_a = run(task_id)
        with monkeypatch.context() as mp:
            show = cls._show
            mp.setattr(cls, "_show", lambda self, view: None)
            mp.setattr(cls, "reset", _then(cls.reset, show))  # shown once at reset, then left there
            still, mocap_b = run(task_id)
        assert not np.array_equal(mocap_a, mocap_b)  # the markers did move in the first run
        np.testing.assert_array_equal(moving, still)


def _then(reset, show):
    def wrapped(self, view, rng):
        reset(self, view, rng)
        show(self, view)
    return wrapped


def test_tissue_press_depth_band_marks_each_pending_depth():
    from roboscope_gym.tasks import make_expert
    from roboscope_gym.tasks.tissue_press import task as tp

    env = gym.make("RoboScope/TissuePress-v1", obs_type="pixels_agent_pos", cameras=("endoscope", "stereo_left"))
    u = env.unwrapped
    task, m, d = u.task, u.model, u.data
    band = m.geom("depth_band").id
    assert m.geom_contype[band] == 0 and m.geom_conaffinity[band] == 0
    assert m.geom_size[band][2] == tp.TOLERANCE  # 2 x TOLERANCE thick: the depths that count
    assert np.all(m.geom_size[band][:2] > m.geom_size[m.geom("foam").id][:2])
    mid = m.body("depth_band").mocapid[0]
    obs, _ = env.reset(seed=2)
    expert = make_expert("tissue_press")
    expert.reset(u.view, task)

    def expected():
        k = task.done_presses
        return [*task.centre[:2], task.surface - task.depths[k]] if k < task.n else list(tp.HIDDEN)

    np.testing.assert_allclose(d.mocap_pos[mid], expected())
    assert _marker_pixels(u, "depth_band") > 30
    assert _marker_pixels(u, "depth_band", "stereo_left") > 30
    seen = {0}
    for _ in range(int(task.cutoff_time / u.dt)):
        obs, _, term, trunc, _ = env.step(expert(u.view, task, obs))
        np.testing.assert_allclose(d.mocap_pos[mid], expected())
        seen.add(task.done_presses)
        if term or trunc:
            break
    assert seen == set(range(task.n + 1))  # it moved to every depth, then out of sight
    env.close()


# --- the fisheye endoscope ------------------------------------------------------------------------


def test_fisheye_lens_puts_a_ray_theta_off_axis_at_radius_f_theta():
    lens = FisheyeLens(240, 320)
    assert lens.f == pytest.approx(200 / math.radians(80))  # half diagonal / half field of view
    sh, sw = lens.source_size
    fs = (sh / 2) / lens.source_tan
    yy, xx = np.mgrid[0:sh, 0:sw]
    for theta_deg, phi_deg in ((10, 30), (40, 200), (60, 10), (75, 216.87), (70, 323.13)):  # inside the frame
        th, ph = math.radians(theta_deg), math.radians(phi_deg)
        # a bright dot where the pinhole sees the ray
        px, py = (sw - 1) / 2 + fs * math.tan(th) * math.cos(ph), (sh - 1) / 2 + fs * math.tan(th) * math.sin(ph)
        src = np.zeros((sh, sw, 3), np.uint8)
        src[..., 0] = (255 * np.exp(-((xx - px) ** 2 + (yy - py) ** 2) / (2 * 3.0**2))).astype(np.uint8)
        out = lens.apply(src)
        assert out.shape == (240, 320, 3) and out.dtype == np.uint8
        w = out[..., 0].astype(float)
        v, u = np.mgrid[0:240, 0:320]
        cu, cv = (w * u).sum() / w.sum() - 159.5, (w * v).sum() / w.sum() - 119.5
        assert math.hypot(cu, cv) == pytest.approx(lens.f * th, abs=0.5), theta_deg
        assert math.atan2(cv, cu) % (2 * math.pi) == pytest.approx(ph, abs=0.02)
    with pytest.raises(ValueError, match="field of view"):
        FisheyeLens(240, 320, fov_deg=180)


def test_fisheye_endoscope_renders_through_the_env_and_the_render_thread():
    from roboscope_gym.recording.render_thread import RenderThread

    env = gym.make("RoboScope/TrajectoryTracking-v1", obs_type="pixels", cameras=("endoscope_fisheye", "endoscope"),
                   image_size=(240, 320))
    obs, _ = env.reset(seed=1)
    u = env.unwrapped
    img = obs["pixels"]["endoscope_fisheye"]
    assert img.shape == (240, 320, 3) and img.dtype == np.uint8 and img.std() > 10
    assert not np.array_equal(img, obs["pixels"]["endoscope"])
    # the target sphere, opaque, at rays theta off the endoscope's axis: its image at r = f theta
    m, d = u.model, u.data
    m.geom_rgba[m.geom("target").id] = [0.0, 0.0, 1.0, 1.0]
    cam = m.camera("endoscope").id
    eye, R = d.cam_xpos[cam].copy(), d.cam_xmat[cam].reshape(3, 3).copy()
    lens = FisheyeLens(240, 320)
    for theta_deg, phi_deg, dist in ((0, 0, 0.12), (30, 0, 0.12), (45, 180, 0.1), (55, 200, 0.09)):
        th, ph = math.radians(theta_deg), math.radians(phi_deg)
        ray = R @ np.array([math.sin(th) * math.cos(ph), math.sin(th) * math.sin(ph), -math.cos(th)])
        st = u.scene_state()
        st[1][m.body("target").mocapid[0]] = eye + dist * ray
        pix = u.render_scene(st)["endoscope_fisheye"].astype(int)
        blue = (pix[..., 2] - pix[..., 0] > 120) & (pix[..., 2] - pix[..., 1] > 120)
        assert blue.sum() > 10, theta_deg
        v, w = np.nonzero(blue)
        cu, cv = w.mean() - 159.5, -(v.mean() - 119.5)  # camera y is up, image rows go down
        assert math.hypot(cu, cv) == pytest.approx(lens.f * th, abs=2.0), theta_deg
        if theta_deg:
            assert math.atan2(cv, cu) % (2 * math.pi) == pytest.approx(ph, abs=0.05)
    # the render thread draws the same images
    states = [u.scene_state()]
    rt = RenderThread(u.model, u.cameras, u.image_size)
    try:
        rt.submit(0, states[0])
        got, ref = rt.result(0, timeout=30.0), u.render_scene(states[0])
        for c in u.cameras:
            np.testing.assert_array_equal(got[c], ref[c])
    finally:
        rt.close()
    # a plain mujoco.Renderer cannot draw the lens camera
    r = mujoco.Renderer(m, 120, 160)
    with pytest.raises(TypeError, match="make_renderer"):
        render_cameras(r, m, mujoco.MjData(m), states[0], ("endoscope_fisheye",))
    r.close()
    env.close()


def test_fisheye_bends_straight_edges():
    """The box floor's far edge is a straight line: straight in the wide camera's pinhole image,
    bowed in the fisheye image made from it (the arms, tools and sites left out: the edge is whole)."""
    m = build_model()
    d = mujoco.MjData(m)
    reset_home(m, d)
    opt = mujoco.MjvOption()
    for g in range(mujoco.mjNGROUP):
        opt.geomgroup[g] = g in camera_groups("endoscope_fisheye") and g != mjcf.ARM_GROUP
        opt.sitegroup[g] = 0  # the tool-tip sites too
    r = make_renderer(m, 480, 640)
    try:
        lens, wide = r.lens("endoscope_fisheye")
        wide.update_scene(d, camera="endoscope_wide", scene_option=opt)
        lens.set_frustum(wide.scene)
        pin = wide.render()
        fish = lens.apply(pin)
    finally:
        r.close()

    # the floor's far corners, in camera coordinates (x right, y up, z forward)
    cam = m.camera("endoscope_wide").id
    X, Y = DEFAULT.box.interior[:2]
    corners = [d.cam_xmat[cam].reshape(3, 3).T @ (np.array([sx * X / 2, Y / 2, 0.0]) - d.cam_xpos[cam]) for sx in (-1, 1)]
    fs = (lens.source_size[0] / 2) / lens.source_tan
    pin_u = [(lens.source_size[1] - 1) / 2 + fs * c[0] / -c[2] for c in corners]
    fish_u = [319.5 + lens.f * math.atan2(math.hypot(c[0], c[1]), -c[2]) * c[0] / math.hypot(c[0], c[1]) for c in corners]

    def bow(img, u0, u1):
        """Largest distance of the floor's far edge from the straight line through its ends (in
        image heights), between the far corners at columns u0 and u1."""
        cols = np.linspace(u0 + 0.1 * (u1 - u0), u1 - 0.1 * (u1 - u0), 11).round().astype(int)
        red = img[..., 0].astype(int) - img[..., 2] > 40  # the floor
        rows = np.array([np.argmax(red[:, c]) for c in cols], float)  # its far edge, per column
        assert np.all(rows > 0)
        line = np.interp(cols, [cols[0], cols[-1]], [rows[0], rows[-1]])
        return float(np.max(np.abs(rows - line))) / img.shape[0]

    assert bow(pin, *pin_u) < 1.5 / pin.shape[0]  # straight: within a pixel
    assert bow(fish, *fish_u) > 3 / fish.shape[0]  # bowed: by 4.6 px in theory


# --- roboscope model render ---------------------------------------------------------------------


@pytest.mark.parametrize("width,height", [(160, 120), (256, 96)])
def test_model_render_png_follows_width_and_height(tmp_path, width, height):
    import matplotlib.image
    from typer.testing import CliRunner

    from roboscope_gym.cli import app

    out = tmp_path / "twin.png"
    result = CliRunner().invoke(app, ["model", "render", "-o", str(out), "--width", str(width), "--height", str(height)])
    assert result.exit_code == 0, result.output
    png = matplotlib.image.imread(out)
    rows = -(-len(CAMERAS) // 3)
    assert png.shape[:2] == (rows * (height + 28), 3 * width)
    for k in range(len(CAMERAS)):
        r, c = divmod(k, 3)
        panel = png[r * (height + 28) + 28:(r + 1) * (height + 28), c * width:(c + 1) * width, :3]
        assert panel.std() > 0.03, CAMERAS[k]  # an image in every panel


# --- the endoscope's light -------------------------------------------------------------------------


def test_the_endoscope_light_casts_the_tools_shadows_on_the_floor():
    """The endoscope's light casts shadows: with its shadow off, floor pixels near the tools are
    lighter (the tools' shadows are the depth cue of the view)."""
    env = gym.make("RoboScope/TargetTouch-v1", obs_type="pixels_agent_pos", cameras=("endoscope",))
    u = env.unwrapped
    env.reset(seed=5)
    m = u.model
    light = m.light("endoscope").id
    assert m.light_castshadow[light] and m.vis.quality.shadowsize > 0
    lit = u.render_scene(u.scene_state())["endoscope"].astype(int)
    m.light_castshadow[light] = 0
    try:
        flat = u.render_scene(u.scene_state())["endoscope"].astype(int)
    finally:
        m.light_castshadow[light] = 1
    floor = (flat[..., 0] > flat[..., 1] + 40) & (flat[..., 0] > flat[..., 2] + 40)  # the red floor
    darker = (flat.sum(axis=-1) - lit.sum(axis=-1)) > 60
    assert (floor & darker).sum() > 150, (floor & darker).sum()
    env.close()


def test_roboscope_shadows_0_turns_the_shadow_off(monkeypatch):
    """A slow machine sets ROBOSCOPE_SHADOWS=0: the same image as with the light's shadow off."""
    env = gym.make("RoboScope/TargetTouch-v1", obs_type="pixels_agent_pos", cameras=("endoscope",))
    u = env.unwrapped
    env.reset(seed=5)
    lit = u.render_scene(u.scene_state())["endoscope"]
    monkeypatch.setenv("ROBOSCOPE_SHADOWS", "0")
    off = u.render_scene(u.scene_state())["endoscope"]
    u.model.light_castshadow[u.model.light("endoscope").id] = 0
    try:
        flat = u.render_scene(u.scene_state())["endoscope"]
    finally:
        u.model.light_castshadow[u.model.light("endoscope").id] = 1
    assert not np.array_equal(lit, off)
    np.testing.assert_array_equal(off, flat)
    env.close()
