"""Visual-only markers drawn into the cameras' images: the task's guidance (which target is next,
which tool must reach it, a flash when it is done), never part of the physics.

A task returns its markers for the moment (`roboscope_gym.tasks.base.Task.visual_markers`); the
environment takes them with the scene (`SceneState.markers`) and `roboscope_gym.model.cameras`
adds them to MuJoCo's `mjvScene` after `update_scene`, as user geoms (`mujoco.mjv_initGeom`): they
are not in the model, so they have no contacts, no mass and no ids, and the simulation is the same
with or without them (`roboscope bench hashes`: only the image streams change).

A marker is a ring (a circle of short thin boxes, in the plane normal to `normal`), a flat disc
(one thin cylinder, `width` its half-thickness), a sphere, a line (a capsule from `pos` to `to`)
or an arrow (from `pos`, its head at `to`). A marker with
`tool` set is drawn at that tool's tip, where the rendered scene has it (its `pos` is then
ignored): the tool-tip markers follow the arms exactly as the image shows them.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

#: The tools' colours (RGB, 0-1): every marker of a tool's job is in its tool's colour, and so is
#: the ring on its tip; the window's words name the same colours (`TOOL_COLOUR_NAMES`).
TOOL_RGB = ((0.15, 0.55, 1.0), (1.0, 0.85, 0.1))
TOOL_NAMES = ("LEFT", "RIGHT")
TOOL_COLOUR_NAMES = ("blue", "yellow")
#: the colour of a success flash and of work done (RGB)
DONE_RGB = (0.2, 1.0, 0.35)
KINDS = ("ring", "sphere", "line", "arrow", "disc")
#: the tool-tip sites of the twin (`mjcf.arm_body_xml`), by tool
TIP_SITES = ("left/tool_tip", "right/tool_tip")
#: straight pieces per ring. Every geom costs Mesa's CPU rasterizer about 60-90 us a 240 x 320
#: frame whatever its size (measured here), so the markers use few: a flat disc is one geom
RING_SEGMENTS = 10


@dataclass(frozen=True)
class Marker:
    """One marker (m, box frame). `size`: a ring's or a sphere's radius; `width`: a ring's or a
    line's tube radius. `rgba` alpha below 1 is translucent; `emission` (0-1) keeps it bright in
    the shadow."""

    kind: str
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    size: float = 0.005
    rgba: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    width: float = 0.0006
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    to: tuple[float, float, float] | None = None
    tool: int | None = None
    emission: float = 0.6

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"marker kind must be one of {list(KINDS)}, got {self.kind!r}")
        if self.kind in ("line", "arrow") and self.to is None:
            raise ValueError(f"a {self.kind} marker needs its other end (to=)")
        if self.tool not in (None, 0, 1):
            raise ValueError(f"a marker's tool is 0 (left), 1 (right) or None, got {self.tool!r}")


def tool_rgba(tool: int, alpha: float = 1.0) -> tuple[float, float, float, float]:
    r, g, b = TOOL_RGB[tool]
    return (r, g, b, float(alpha))


def pulse(t: float, period: float = 0.8) -> float:
    """0..1..0 over `period` seconds of the episode's clock (a marker's pulse: deterministic in
    the episode's time, so a recording's images do not depend on the machine's clock)."""
    return 0.5 - 0.5 * math.cos(2 * math.pi * float(t) / period)


def _v3(p) -> tuple[float, float, float]:
    a = np.asarray(p, dtype=float).ravel()
    return (float(a[0]), float(a[1]), float(a[2]))


def ring(centre, radius: float, rgba, width: float = 0.0006, normal=(0.0, 0.0, 1.0), emission: float = 0.6,
         tool: int | None = None) -> Marker:
    return Marker("ring", _v3(centre), float(radius), tuple(rgba), float(width), _v3(normal), None, tool, emission)


#: the dark edge of an outlined disc (RGBA): a yellow disc on the yellow foam or the white gauze still shows
EDGE_RGBA = (0.05, 0.05, 0.08, 1.0)


def disc(centre, radius: float, rgba, thickness: float = 0.0002, normal=(0.0, 0.0, 1.0),
         emission: float = 0.9) -> Marker:
    return Marker("disc", _v3(centre), float(radius), tuple(rgba), float(thickness), _v3(normal), None, None,
                  emission)


def outlined_disc(centre, radius: float, rgba, edge: float = 0.0012, normal=(0.0, 0.0, 1.0),
                  emission: float = 0.9) -> list[Marker]:
    """A flat disc of `rgba` on a dark one `edge` wider, visible on any background (two geoms)."""
    c = np.asarray(centre, float)
    n = np.asarray(normal, float)
    return [disc(c, radius + edge, EDGE_RGBA, normal=normal, emission=0.0),
            disc(c + 0.0003 * n, radius, rgba, normal=normal, emission=emission)]


def sphere(centre, radius: float, rgba, emission: float = 0.6, tool: int | None = None) -> Marker:
    return Marker("sphere", _v3(centre), float(radius), tuple(rgba), tool=tool, emission=emission)


def line(a, b, rgba, width: float = 0.0006, emission: float = 0.6) -> Marker:
    return Marker("line", _v3(a), 0.0, tuple(rgba), float(width), to=_v3(b), emission=emission)


def arrow(tail, head, rgba, width: float = 0.002, emission: float = 0.6) -> Marker:
    return Marker("arrow", _v3(tail), 0.0, tuple(rgba), float(width), to=_v3(head), emission=emission)


def pointer(target, rgba, height: float = 0.03, gap: float = 0.003, t: float | None = None) -> Marker:
    """An arrow pointing down at `target` from `height` above it (bobbing with `pulse(t)` when `t`
    is given): "here" from any view, where a ring on the floor is a thin ellipse."""
    bob = 0.0 if t is None else 0.003 * pulse(t)
    p = np.asarray(target, float)
    up = np.array([0.0, 0.0, 1.0])
    return arrow(p + (gap + bob + height) * up, p + (gap + bob) * up, rgba)


def tool_tip_ring(tool: int, active: bool, t: float = 0.0) -> list[Marker]:
    """The tool's colour on its tip: a sphere round the jaws (bigger, brighter and pulsing on the
    tool whose turn it is, small on the other). Markers are opaque: a translucent geom costs Mesa
    a pass of its own."""
    if active:
        return [sphere((0, 0, 0), 0.0030 + 0.0008 * pulse(t), tool_rgba(tool), emission=0.8, tool=tool)]
    return [sphere((0, 0, 0), 0.0020, tool_rgba(tool), emission=0.3, tool=tool)]


class SceneState(tuple):
    """What the cameras see: (qpos, mocap_pos, mocap_quat), unpacked as a 3-tuple as before, and the
    task's `markers` of that moment (an attribute, so every reader of the 3-tuple stays as it was)."""

    markers: tuple[Marker, ...]

    def __new__(cls, qpos, mocap_pos, mocap_quat, markers: Sequence[Marker] = ()):
        self = super().__new__(cls, (qpos, mocap_pos, mocap_quat))
        self.markers = tuple(markers)
        return self

    def __reduce__(self):
        return (SceneState, (*self, self.markers))


def _frame(normal) -> tuple[np.ndarray, np.ndarray]:
    n = np.asarray(normal, float)
    n = n / (np.linalg.norm(n) or 1.0)
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(n, a)
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


_EYE = np.eye(3).ravel()


def _tips(model: mujoco.MjModel, data: mujoco.MjData) -> list[np.ndarray | None]:
    out: list[np.ndarray | None] = []
    for name in TIP_SITES:
        i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)
        out.append(None if i < 0 else data.site_xpos[i].copy())
    return out


def _new_geom(scene: mujoco.MjvScene):
    if scene.ngeom >= scene.maxgeom:
        return None
    g = scene.geoms[scene.ngeom]
    scene.ngeom += 1
    return g


def add_markers(scene: mujoco.MjvScene, markers: Sequence[Marker], model: mujoco.MjModel,
                data: mujoco.MjData) -> int:
    """Add `markers` to `scene` (after `update_scene`) as user geoms; `data` is the posed scene
    (the tool-tip markers sit where its tips are). Returns how many geoms were added; markers
    that do not fit the scene's `maxgeom` are left out."""
    if not markers:
        return 0
    start = scene.ngeom
    tips = _tips(model, data) if any(m.tool is not None for m in markers) else [None, None]
    for m in markers:
        centre = np.asarray(m.pos, float)
        if m.tool is not None:
            tip = tips[m.tool]
            if tip is None:
                continue
            centre = tip
        rgba = np.asarray(m.rgba, np.float32)
        if m.kind == "disc":
            g = _new_geom(scene)
            if g is None:
                break
            u, w = _frame(m.normal)
            mat = np.column_stack([u, w, np.cross(u, w)]).ravel()
            mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CYLINDER, np.array([m.size, m.width, 0]), centre, mat, rgba)
            segments = [g]
        elif m.kind == "sphere":
            g = _new_geom(scene)
            if g is None:
                break
            mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_SPHERE, np.array([m.size, 0, 0]), centre, _EYE, rgba)
            segments = [g]
        elif m.kind in ("line", "arrow"):
            g = _new_geom(scene)
            if g is None:
                break
            kind = mujoco.mjtGeom.mjGEOM_CAPSULE if m.kind == "line" else mujoco.mjtGeom.mjGEOM_ARROW
            mujoco.mjv_initGeom(g, kind, np.zeros(3), np.zeros(3), _EYE, rgba)
            mujoco.mjv_connector(g, kind, m.width, centre, np.asarray(m.to, float))
            segments = [g]
        else:  # ring: thin boxes along the circle (a box costs Mesa next to nothing, a capsule ~30-90 us)
            u, w = _frame(m.normal)
            n = np.cross(u, w)
            a = np.linspace(0.0, 2 * math.pi, RING_SEGMENTS + 1)
            pts = centre + m.size * (np.outer(np.cos(a), u) + np.outer(np.sin(a), w))
            segments = []
            for p, q in itertools.pairwise(pts):
                g = _new_geom(scene)
                if g is None:
                    break
                x = q - p
                half = float(np.linalg.norm(x)) / 2 + 0.5 * m.width  # overlapping at the joints
                x /= np.linalg.norm(x)
                mat = np.column_stack([x, np.cross(n, x), n]).ravel()
                mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_BOX, np.array([half, m.width, m.width]), (p + q) / 2,
                                    mat, rgba)
                segments.append(g)
        for g in segments:
            g.emission = m.emission
            g.category = mujoco.mjtCatBit.mjCAT_DECOR
            g.rgba[:] = rgba  # mjv_connector keeps the colour; set it again for clarity
    return scene.ngeom - start
