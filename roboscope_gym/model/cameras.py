"""What each camera of the twin draws, and the fisheye endoscope's lens.

Every camera draws the task objects, the arms and tools and the static scene (geom groups 0-2 of
`roboscope_gym.model.mjcf`). The box walls and top plate are drawn twice over their collision
geoms, which no camera draws: opaque for the cameras inside the box (`IN_BOX`; a real training box
is opaque from the inside, so the arms outside never show through its walls) and see-through for
the overview camera and MuJoCo's viewer. `scene_option(camera)` is the
`mujoco.MjvOption` that picks a camera's groups; pass it to `mujoco.Renderer.update_scene`.

``endoscope_fisheye`` is the endoscope with a fisheye lens, as the paper's 2-D view: MuJoCo renders
only pinhole cameras, so `FisheyeLens` renders the wide pinhole ``endoscope_wide`` (the endoscope's
pose) and remaps it through an equidistant lens with OpenCV. `SceneRenderer` is the renderer that
can draw it: a `mujoco.Renderer` that keeps the lens's source renderer and remap tables.
"""

from __future__ import annotations

import functools
import math
import os
import threading

import mujoco
import numpy as np

from roboscope_gym.model.markers import add_markers
from roboscope_gym.model.mjcf import (
    ARM_GROUP,
    INBOX_GROUP,
    OBJECT_GROUP,
    OUTSIDE_GROUP,
    STATIC_GROUP,
)

#: the twin's cameras (what ``cameras=`` of an environment may name)
CAMERAS = ("endoscope", "stereo_left", "stereo_right", "overview", "endoscope_fisheye")
#: cameras inside the box: they see its walls and top plate opaque
IN_BOX = ("endoscope", "stereo_left", "stereo_right", "endoscope_fisheye")
#: a lens camera -> the MJCF (pinhole) camera it is rendered from
LENS_SOURCE = {"endoscope_fisheye": "endoscope_wide"}


def camera_groups(camera: str) -> tuple[int, ...]:
    """The geom groups `camera` draws (any camera outside the box: the see-through look)."""
    look = INBOX_GROUP if camera in IN_BOX else OUTSIDE_GROUP
    return (OBJECT_GROUP, ARM_GROUP, STATIC_GROUP, look)


def set_groups(opt: mujoco.MjvOption, groups: tuple[int, ...]) -> None:
    """Draw exactly `groups` with `opt` (MuJoCo's viewer keeps its own option: set it there too)."""
    for g in range(mujoco.mjNGROUP):
        opt.geomgroup[g] = g in groups


@functools.cache
def _option(camera: str) -> mujoco.MjvOption:
    opt = mujoco.MjvOption()
    set_groups(opt, camera_groups(camera))
    return opt


def scene_option(camera: str) -> mujoco.MjvOption:
    """The `mujoco.MjvOption` for `camera`: MuJoCo's defaults, drawing `camera_groups(camera)`
    (one shared object per camera, read by `update_scene`: do not change it)."""
    return _option(camera)


class FisheyeLens:
    """An equidistant fisheye (image radius r = f theta for a ray theta off the optical axis) with
    a `fov_deg` diagonal field of view (default 160 deg: the image corners are 80 deg off axis),
    for images of `height` x `width` px: f = (half the image diagonal) / (half the field of view),
    px per rad.

    It is made from a pinhole image of the same pose and aspect whose corners are also 80 deg off
    axis (`source_tan`: tan of the pinhole's vertical half field of view), `supersample` times
    the output size in each direction: a pinhole this wide has few pixels per degree on its axis,
    so the lens magnifies the middle of the image. At the default 160 deg and 2x the middle is
    sampled at about half the output's resolution (softer), from about 45 deg off axis outward at
    the output's resolution or finer. The remap tables are
    built once, with OpenCV's fisheye model (`cv2.fisheye.undistortPoints` with zero distortion
    coefficients is the equidistant projection): output pixel -> its ray -> the pinhole pixel of
    that ray; `apply` is one `cv2.remap` (bilinear)."""

    def __init__(self, height: int, width: int, fov_deg: float = 160.0, supersample: int = 2):
        # deferred: OpenCV (~25 ms, and a thread of its own OpenBLAS in every process that loads it) is for the
        # fisheye lens only: the pinhole cameras of every env need none
        import cv2

        if not 0.0 < fov_deg < 180.0:
            raise ValueError(f"fisheye field of view must be in (0, 180) deg, got {fov_deg}")
        self.size = (int(height), int(width))
        self.fov_deg = float(fov_deg)
        self.supersample = int(supersample)
        half_diag = math.hypot(width, height) / 2
        theta_max = math.radians(fov_deg) / 2
        #: focal length of the fisheye (px per rad)
        self.f = half_diag / theta_max
        #: tan of the source pinhole's vertical half field of view
        self.source_tan = math.tan(theta_max) * (height / 2) / half_diag
        sh, sw = self.source_size = (height * self.supersample, width * self.supersample)
        fs = (sh / 2) / self.source_tan  # px of the source per unit of the image plane
        K_fish = np.array([[self.f, 0, (width - 1) / 2], [0, self.f, (height - 1) / 2], [0, 0, 1]])
        K_src = np.array([[fs, 0, (sw - 1) / 2], [0, fs, (sh - 1) / 2], [0, 0, 1]])
        v, u = np.mgrid[0:height, 0:width].astype(np.float64)
        pts = np.stack([u.ravel(), v.ravel()], axis=-1)[None]
        src = cv2.fisheye.undistortPoints(pts, K_fish, np.zeros(4), R=np.eye(3), P=K_src)[0]
        mx = src[:, 0].reshape(height, width).astype(np.float32)
        my = src[:, 1].reshape(height, width).astype(np.float32)
        # fixed-point tables: remap runs about twice as fast as with float ones
        map1, map2 = cv2.convertMaps(mx, my, cv2.CV_16SC2)
        self._maps = (map1, map2)

    #: near clipping distance (m) of the source camera: MuJoCo's default (1 % of the model's extent,
    #: 9 mm) cuts off the top plate and the front wall in the corners of a view this wide
    NEAR = 0.002

    def set_frustum(self, scene: mujoco.MjvScene) -> None:
        """Give the scene's camera (after `update_scene`) the source pinhole's field of view and a
        near plane close enough for it; MuJoCo sets the width from the image's aspect."""
        for cam in scene.camera:
            half = self.NEAR * self.source_tan
            cam.frustum_near, cam.frustum_bottom, cam.frustum_top, cam.frustum_center = self.NEAR, -half, half, 0.0

    def apply(self, source: np.ndarray) -> np.ndarray:
        """The fisheye image (height x width x 3 uint8) of a source pinhole image."""
        import cv2  # deferred: OpenCV, as in __init__ (loaded there already)

        map1, map2 = self._maps
        return cv2.remap(source, map1, map2, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


#: Largest source image a lens renders (px, height x width): the model's offscreen framebuffer.
MAX_SOURCE = (960, 1280)
#: renderers are made in several threads (the env's, the recorder's render thread), each setting
#: the shared model's framebuffer size for a moment
_SIZE_LOCK = threading.Lock()


class SceneRenderer(mujoco.Renderer):
    """A `mujoco.Renderer` whose offscreen framebuffer is just its image size (the model asks for
    1280 x 960 so that any camera size fits): Mesa then clears and keeps less memory per frame,
    6-10 % faster at 240 x 320 here. The model's own setting is left as it was.

    It also draws the lens cameras: `lens(camera)` is that camera's `FisheyeLens` for this image
    size and the renderer of its source image, both made on first use (in the thread that renders,
    which owns the OpenGL context) and kept until `close`."""

    def __init__(self, model: mujoco.MjModel, height: int, width: int):
        g = model.vis.global_
        with _SIZE_LOCK:
            size = g.offwidth, g.offheight
            g.offwidth, g.offheight = width, height
            try:
                super().__init__(model, height, width)
            finally:
                g.offwidth, g.offheight = size
        self._lenses: dict[str, tuple[FisheyeLens, SceneRenderer]] = {}

    def lens(self, camera: str) -> tuple[FisheyeLens, SceneRenderer]:
        if camera not in self._lenses:
            h, w = self.height, self.width
            ss = max(1, min(2, MAX_SOURCE[0] // h, MAX_SOURCE[1] // w))
            lens = FisheyeLens(h, w, supersample=ss)
            self._lenses[camera] = (lens, SceneRenderer(self.model, *lens.source_size))
        return self._lenses[camera]

    def close(self) -> None:
        for _, source in getattr(self, "_lenses", {}).values():
            source.close()
        self._lenses = {}
        super().close()


def pose_scene(model: mujoco.MjModel, data: mujoco.MjData, state: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
    """Pose `data` as a scene state (qpos, mocap_pos, mocap_quat; `RoboScopeEnv.scene_state()`) for
    rendering: what the cameras see follows from qpos and the mocap bodies by kinematics."""
    qpos, mocap_pos, mocap_quat = state
    data.qpos[:], data.mocap_pos[:], data.mocap_quat[:] = qpos, mocap_pos, mocap_quat
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)


def shadows_on() -> bool:
    """Whether the renderers draw the endoscope light's shadows: yes unless ``ROBOSCOPE_SHADOWS=0``
    (a slow machine: the shadow makes a 240 x 320 frame several times dearer on Mesa's CPU
    rasterizer, docs/twin.md). Read at each render, so a test or a session may set it."""
    return os.environ.get("ROBOSCOPE_SHADOWS", "1").strip() not in ("0", "false", "no", "off")


def _scene_flags(scene: mujoco.MjvScene) -> None:
    if not shadows_on():
        scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0


def make_renderer(model: mujoco.MjModel, height: int, width: int) -> SceneRenderer:
    """A renderer for `render_cameras` whose offscreen framebuffer is just its image size
    (`SceneRenderer`: faster on Mesa; it also draws the fisheye)."""
    return SceneRenderer(model, height, width)


def render_cameras(renderer: mujoco.Renderer, model: mujoco.MjModel, data: mujoco.MjData, state: tuple,
                   cameras: tuple[str, ...]) -> dict[str, np.ndarray]:
    """The `cameras`' images (uint8 H x W x 3) of a scene state, posed into `data` and drawn by
    `renderer` (both owned by the caller's thread). Each camera draws its own geom groups
    (`scene_option`: the box is opaque from the cameras inside it and see-through from the
    overview). A lens camera (``endoscope_fisheye``) renders its wide source pinhole with the
    renderer's lens renderer and remaps it; that needs a `make_renderer` renderer.

    A `markers.SceneState` carries the task's markers of that moment (`Task.visual_markers`): each
    camera draws them over the scene (user geoms of its `mjvScene`, not in the model)."""
    pose_scene(model, data, state)
    markers = getattr(state, "markers", ())
    images = {}
    for cam in cameras:
        source = LENS_SOURCE.get(cam)
        if source is None:
            renderer.update_scene(data, camera=cam, scene_option=scene_option(cam))
            _scene_flags(renderer.scene)
            add_markers(renderer.scene, markers, model, data)
            images[cam] = renderer.render().copy()
            continue
        if not isinstance(renderer, SceneRenderer):
            raise TypeError(f"camera {cam!r} needs a renderer from make_renderer, got {type(renderer).__name__}")
        lens, wide = renderer.lens(cam)
        wide.update_scene(data, camera=source, scene_option=scene_option(cam))
        _scene_flags(wide.scene)
        add_markers(wide.scene, markers, model, data)
        lens.set_frustum(wide.scene)
        images[cam] = lens.apply(wide.render())
    return images


#: the segmentation's fixed labels (ids 0..6); a task's objects follow, one id per object body
SEGMENTATION_BASE = ("background", "table", "box", "left_arm", "right_arm", "left_tool", "right_tool")
#: the bodies of an arm that are its tool (the forceps: housing and shaft, and its jaws)
_TOOL_BODIES = ("forceps", "jaw_a", "jaw_b")
#: cameras whose depth and segmentation `render_depth_segmentation` draws (the pinhole ones: a
#: lens camera's source has its own near plane, which MuJoCo's depth conversion does not know)
DEPTH_CAMERAS = tuple(c for c in CAMERAS if c not in LENS_SOURCE)


def segmentation_labels(model: mujoco.MjModel) -> tuple[tuple[str, ...], np.ndarray]:
    """The segmentation's label names (id -> name: `SEGMENTATION_BASE`, then each task object
    body's name, in body order) and each geom's label id (ngeom,). The box is its walls, floor,
    top plate and ports (both looks); an arm is its links and base; a tool is its forceps and
    jaws; anything else in the world body is the table."""
    names = list(SEGMENTATION_BASE)
    body_label = np.zeros(model.nbody, dtype=np.int64)
    for b in range(model.nbody):
        rid = int(model.body_rootid[b])
        name, root = model.body(b).name, model.body(rid).name
        arm = next((a for a in ("left", "right") if root == f"{a}/base"), None)
        if b == 0:
            body_label[b] = names.index("table")
        elif arm is not None:
            tool = name.split("/", 1)[1] in _TOOL_BODIES
            body_label[b] = names.index(f"{arm}_{'tool' if tool else 'arm'}")
        elif root in ("box", "box_top", "box_look") or root.startswith("port/"):
            body_label[b] = names.index("box")
        elif b == rid:
            body_label[b] = len(names)
            names.append(name)
        else:
            body_label[b] = body_label[rid]
    geom_label = body_label[model.geom_bodyid]
    # a task's objects placed straight in the world body (no body of their own): one label for them all
    loose = (model.geom_bodyid == 0) & (model.geom_group == OBJECT_GROUP)
    if loose.any():
        geom_label[loose] = len(names)
        names.append("objects")
    if len(names) > 256:
        raise ValueError(f"the segmentation has {len(names)} labels; its uint8 image holds 256")
    return tuple(names), geom_label


def render_depth_segmentation(renderer: mujoco.Renderer, model: mujoco.MjModel, data: mujoco.MjData, state: tuple,
                              cameras: tuple[str, ...], depth: bool, segmentation: bool,
                              geom_label: np.ndarray) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Each camera's depth (float32 H x W, metres along its optical axis: MuJoCo's z-depth, from
    the camera's plane; MuJoCo's far plane, 45 m here, where nothing is hit) and segmentation
    (uint8 H x W, `segmentation_labels` ids: 0 where no geom is hit) of a scene state, with the
    same geom groups as its colour image and without the task's markers (they are no surfaces).
    Pinhole cameras only (`DEPTH_CAMERAS`). Leaves `renderer` drawing colour again."""
    pose_scene(model, data, state)
    depths: dict[str, np.ndarray] = {}
    segs: dict[str, np.ndarray] = {}
    lut = np.concatenate([geom_label, [0]]).astype(np.uint8)  # index -1 (no geom): background
    try:
        for cam in cameras:
            if cam in LENS_SOURCE:
                raise ValueError(f"depth and segmentation are drawn for the pinhole cameras {list(DEPTH_CAMERAS)}, "
                                 f"not {cam!r} (its lens source has a near plane of its own)")
            if depth:
                renderer.enable_depth_rendering()
                renderer.update_scene(data, camera=cam, scene_option=scene_option(cam))
                depths[cam] = renderer.render().astype(np.float32, copy=True)
            if segmentation:
                renderer.enable_segmentation_rendering()
                renderer.update_scene(data, camera=cam, scene_option=scene_option(cam))
                ids = renderer.render()
                geom = np.where(ids[..., 1] == mujoco.mjtObj.mjOBJ_GEOM, ids[..., 0], -1)
                segs[cam] = lut[geom]
    finally:
        renderer.disable_depth_rendering()
        renderer.disable_segmentation_rendering()
    return depths, segs
