"""The MJCF description of the RoboScope trainer, generated from `roboscope_gym.config`.

One source of truth: `arm_xml` writes one UR3 with its forceps; the scene (`scene_xml`) inserts that
same body tree twice (prefixes ``left/`` and ``right/``) beside the table, the training box with its
ported top, and the cameras. Pinocchio reads `arm_xml` (one model per arm, because its MJCF reader
only takes the first body tree under ``<worldbody>``), MuJoCo reads `scene_xml`.

The UR3 body chain follows the standard DH table exactly: body *i* carries joint *i* about its own
z axis at its origin, and the next body sits at ``Tz(d_i) Tx(a_i) Rx(alpha_i)``. So at q = 0 the
frames are UR's DH frames and the flange site is DH frame 6. Link shapes are primitives (capsules
and cylinders) sized from the UR3's outer dimensions: a named simplification of UR's meshes that
keeps the model light and exact in its kinematics.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from roboscope_gym.config import (
    DEFAULT,
    JOINT_LOWER,
    JOINT_NAMES,
    JOINT_UPPER,
    UR3_ARMATURE,
    UR3_DH,
    UR3_JOINT_DAMPING,
    UR3_LINK_COM,
    UR3_LINK_MASS,
    UR3_LINK_RADIUS,
    RoboScopeConfig,
)

LINK_NAMES = ("shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link", "wrist_3_link")
#: UR3 joint torque limits (N m): 56 for the big joints, 12 for the wrists (UR3 data sheet).
JOINT_TORQUE = (56.0, 56.0, 28.0, 12.0, 12.0, 12.0)
#: Long axis and length (m) of each link's inertia cylinder, in the body frame.
_INERTIA_SHAPE = (("z", 0.15), ("x", 0.244), ("x", 0.213), ("z", 0.09), ("z", 0.085), ("z", 0.08))

#: Collision bits (contype / conaffinity). Each arm and each tool has its own bit, so an arm's links
#: do not collide with each other or with their own forceps in the physics (a named simplification
#: that saves most of the narrow-phase work; the safety guard checks those pairs on its own copy).
STATIC_BIT, OBJECT_BIT = 1, 32
ARM_BITS, TOOL_BITS = (2, 4), (8, 16)


def _side(prefix: str) -> int:
    return 1 if prefix.startswith("right") else 0


def _bits(prefix: str, own: int) -> str:
    o = 1 - _side(prefix)
    return f'contype="{own}" conaffinity="{STATIC_BIT | ARM_BITS[o] | TOOL_BITS[o] | OBJECT_BIT}"'


def _arm_bits(prefix: str) -> str:
    return _bits(prefix, ARM_BITS[_side(prefix)])


def _tool_bits(prefix: str) -> str:
    return _bits(prefix, TOOL_BITS[_side(prefix)])


#: Geom groups (MuJoCo has six, 0-5; a camera draws the groups its `mujoco.MjvOption.geomgroup`
#: enables, see `roboscope_gym.model.cameras`). Objects, arms and tools, and the static scene are
#: drawn by every camera. The box walls and top plate are three sets of the same boxes: the
#: collision geoms the physics uses (drawn by no camera), an opaque look for the cameras inside the
#: box (a real box is opaque from the inside: the arms outside must not show through) and the
#: see-through look of the acrylic for the overview camera and MuJoCo's viewer.
OBJECT_GROUP, ARM_GROUP, STATIC_GROUP = 0, 1, 2
COLLISION_GROUP, INBOX_GROUP, OUTSIDE_GROUP = 3, 4, 5
#: Default class for task objects: they touch the box, the arms, the tools and each other.
OBJECT_CLASS = "object"


def _v(x) -> str:
    return " ".join(f"{float(c):.10g}" for c in np.ravel(x))


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """(w, x, y, z) of a rotation matrix (MuJoCo's order)."""
    import mujoco  # deferred: MuJoCo (~0.2 s); writing the MJCF (and the kinematics built from it) needs none

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).ravel())
    return q


def look_at_xyaxes(eye, target, up=(0.0, 0.0, 1.0)) -> str:
    """MJCF ``xyaxes`` of a camera at `eye` looking at `target` (cameras look along -z)."""
    f = np.asarray(target, float) - np.asarray(eye, float)
    f /= np.linalg.norm(f)
    x = np.cross(f, up)
    x /= np.linalg.norm(x)
    y = np.cross(x, f)
    return _v(np.concatenate([x, y]))


def _link_geoms(i: int, p: str) -> str:
    """Primitive shapes of link i (body frame: joint i about z at the origin)."""
    r = UR3_LINK_RADIUS[i]
    a, d = UR3_DH.a, UR3_DH.d
    cls = f'class="arm" {_arm_bits(p)}'
    if i == 0:  # shoulder: a cylinder about the pan axis up to the shoulder-lift axis
        return (
            f'<geom name="{p}shoulder" {cls} type="capsule" size="{r}" fromto="0 0 0.02 0 0 {d[0]}"/>'
        )
    if i == 1:  # upper arm: offset along the lift axis by the shoulder's side offset
        off = 0.12
        return (
            f'<geom name="{p}shoulder_joint" {cls} type="cylinder" size="{r} 0.06" pos="0 0 {off / 2}"/>'
            f'<geom name="{p}upper_arm" {cls} type="capsule" size="{r * 0.85}" fromto="0 0 {off} {a[1]} 0 {off}"/>'
        )
    if i == 2:  # forearm
        off = 0.027
        return (
            f'<geom name="{p}elbow" {cls} type="cylinder" size="{r} 0.05" pos="0 0 0.07"/>'
            f'<geom name="{p}forearm" {cls} type="capsule" size="{r * 0.8}" fromto="0 0 {off} {a[2]} 0 {off}"/>'
        )
    if i == 3:  # wrist 1 housing along its axis up to the wrist-2 axis
        return f'<geom name="{p}wrist_1" {cls} type="capsule" size="{r}" fromto="0 0 0.01 0 0 {d[3]}"/>'
    if i == 4:
        return f'<geom name="{p}wrist_2" {cls} type="capsule" size="{r}" fromto="0 0 0.0 0 0 {d[4] - 0.01}"/>'
    return f'<geom name="{p}wrist_3" {cls} type="cylinder" size="{r} {d[5] / 2 - 0.01}" pos="0 0 {d[5] / 2 - 0.01}"/>'


def _link_inertial(i: int) -> str:
    m = UR3_LINK_MASS[i]
    d, a, al = UR3_DH.d[i], UR3_DH.a[i], UR3_DH.alpha[i]
    # the published COM is in DH frame i = body frame * Tz(d) Tx(a) Rx(alpha)
    com = np.array([a, 0.0, d]) + rot_x(al) @ np.array(UR3_LINK_COM[i])
    axis, length = _INERTIA_SHAPE[i]
    r = UR3_LINK_RADIUS[i]
    i_long, i_perp = m * r * r / 2, m * (3 * r * r + length * length) / 12
    diag = [i_long if ax == axis else i_perp for ax in "xyz"]
    return f'<inertial pos="{_v(com)}" mass="{m}" diaginertia="{_v(diag)}"/>'


def _tool_xml(cfg: RoboScopeConfig, p: str) -> str:
    """The forceps, welded to the flange (tool frame = flange frame, z along the shaft)."""
    t = cfg.tool
    hw = t.housing_half_width
    jaw_half = (t.jaw_thickness / 2, t.jaw_width / 2, t.jaw_length / 2)
    jaws = []
    for name, sign in (("jaw_a", 1.0), ("jaw_b", -1.0)):
        jaws.append(
            f'<body name="{p}{name}" pos="0 0 {t.hinge}" gravcomp="1">'
            f'<joint name="{p}{name}_joint" class="jaw" axis="0 {sign} 0"/>'
            f'<geom name="{p}{name}" class="jaw" {_tool_bits(p)} type="box" size="{_v(jaw_half)}" '
            f'pos="{sign * jaw_half[0]} 0 {jaw_half[2]}" mass="{t.jaw_mass}"/>'
            f"</body>"
        )
    return (
        f'<body name="{p}forceps" pos="0 0 {UR3_DH.d[5]}" gravcomp="1">'
        f'<site name="{p}flange" size="0.004" rgba="1 0.5 0 1"/>'
        f'<geom name="{p}housing" class="tool" {_tool_bits(p)} type="box" size="{hw} {hw} {t.housing_length / 2}" '
        f'pos="0 0 {t.housing_length / 2}" mass="{t.housing_mass}" rgba="0.25 0.3 0.35 1"/>'
        f'<geom name="{p}shaft" class="tool" {_tool_bits(p)} type="capsule" size="{t.shaft_radius}" '
        f'fromto="0 0 {t.shaft_root + t.shaft_radius} 0 0 {t.hinge}" mass="{t.shaft_mass}"/>'
        f'<site name="{p}tool_tip" pos="0 0 {t.tip_offset}" size="0.0015" rgba="0 1 0 1"/>'
        + "".join(jaws)
        + "</body>"
    )


def arm_body_xml(cfg: RoboScopeConfig, prefix: str, pos, yaw: float) -> str:
    """One UR3 with its forceps, base at `pos` (m) turned by `yaw` (rad) about world z."""
    p = prefix
    dh = UR3_DH
    out = [
        f'<body name="{p}base" pos="{_v(pos)}" quat="{_v(quat_from_matrix(rot_z(yaw)))}">',
        f'<geom name="{p}base" class="arm" {_arm_bits(p)} type="cylinder" size="0.064 0.043" pos="0 0 0.043"/>',
    ]
    closing = ["</body>"]
    parent_tf: tuple[np.ndarray, np.ndarray] = (np.zeros(3), np.eye(3))  # transform of body i relative to body i-1
    for i in range(6):
        tpos, trot = parent_tf
        j = JOINT_NAMES[i]
        lo, hi = JOINT_LOWER[i], JOINT_UPPER[i]
        out.append(
            f'<body name="{p}{LINK_NAMES[i]}" pos="{_v(tpos)}" quat="{_v(quat_from_matrix(trot))}" gravcomp="1">'
        )
        out.append(
            f'<joint name="{p}{j}" axis="0 0 1" range="{lo:.10g} {hi:.10g}" '
            f'armature="{UR3_ARMATURE[i]}" damping="{UR3_JOINT_DAMPING[i]}"/>'
        )
        out.append(_link_inertial(i))
        out.append(_link_geoms(i, p))
        closing.append("</body>")
        parent_tf = (np.array([dh.a[i], 0.0, dh.d[i]]), rot_x(dh.alpha[i]))
    # body 6's DH frame is Tz(d6): the flange. The forceps hangs there.
    out.append(_tool_xml(cfg, p))
    return "".join(out) + "".join(closing)


def _defaults(cfg: RoboScopeConfig) -> str:
    t = cfg.tool
    return f"""
  <default>
    <default class="arm">
      <geom rgba="0.62 0.66 0.72 1" group="1"/>
    </default>
    <default class="tool">
      <geom rgba="0.75 0.75 0.78 1"
            friction="0.3 0.005 0.0001" group="1"/>
    </default>
    <default class="jaw">
      <joint range="0 {t.jaw_open}" damping="0.002" armature="1e-5"/>
      <geom rgba="0.3 0.3 0.32 1"
            friction="1.2 0.02 0.002" condim="6" solref="{cfg.sim.contact_timeconst} 1" solimp="0.95 0.99 0.001"
            group="1"/>
    </default>
    <default class="object">
      <geom contype="{OBJECT_BIT}" conaffinity="{STATIC_BIT | sum(ARM_BITS) | sum(TOOL_BITS) | OBJECT_BIT}"
            friction="0.9 0.01 0.001" condim="4" solref="{cfg.sim.contact_timeconst} 1" solimp="0.95 0.99 0.001"
            rgba="0.95 0.55 0.1 1" group="0"/>
    </default>
    <default class="static">
      <geom contype="{STATIC_BIT}" conaffinity="{sum(ARM_BITS) | sum(TOOL_BITS) | OBJECT_BIT}" group="2"/>
    </default>
  </default>"""


def _compiler() -> str:
    # radians everywhere; inertia from geoms only where a body declares none (the tool)
    return '<compiler angle="radian" autolimits="true" inertiafromgeom="auto"/>'


def arm_xml(cfg: RoboScopeConfig = DEFAULT) -> str:
    """A standalone MJCF of one arm and its forceps, base at the origin (for Pinocchio)."""
    return f"""<mujoco model="ur3_forceps">
  {_compiler()}
  {_defaults(cfg)}
  <worldbody>
    {arm_body_xml(cfg, "", (0.0, 0.0, 0.0), 0.0)}
  </worldbody>
  <equality><joint joint1="jaw_b_joint" joint2="jaw_a_joint"/></equality>
</mujoco>
"""


def _box_panels(cfg: RoboScopeConfig) -> list[tuple[str, tuple[float, float, float], tuple[float, float, float]]]:
    """The box's four walls and its top plate as (name, half sizes, centre), m: rectangles around
    the square openings of the ports (columns split at the openings' x edges)."""
    b = cfg.box
    X, Y, Z = b.interior
    w, tt = b.wall, b.top_thickness
    out = [
        ("wall_left", (w / 2, Y / 2 + w, Z / 2), (-X / 2 - w / 2, 0, Z / 2)),
        ("wall_right", (w / 2, Y / 2 + w, Z / 2), (X / 2 + w / 2, 0, Z / 2)),
        ("wall_front", (X / 2, w / 2, Z / 2), (0, -Y / 2 - w / 2, Z / 2)),
        ("wall_back", (X / 2, w / 2, Z / 2), (0, Y / 2 + w / 2, Z / 2)),
    ]
    zc = Z + tt / 2
    h = b.port_opening / 2
    xs = sorted({-X / 2 - w, X / 2 + w} | {x + s for _, x, _ in b.ports for s in (-h, h)})
    k = 0
    for x0, x1 in itertools.pairwise(xs):
        holes = sorted((y - h, y + h) for _, x, y in b.ports if x - h <= x0 + 1e-9 and x1 <= x + h + 1e-9)
        ys = [-Y / 2 - w] + [e for hole in holes for e in hole] + [Y / 2 + w]
        for y0, y1 in zip(ys[0::2], ys[1::2], strict=True):
            if y1 - y0 < 1e-9:
                continue
            out.append((f"top_{k}", ((x1 - x0) / 2, (y1 - y0) / 2, tt / 2), ((x0 + x1) / 2, (y0 + y1) / 2, zc)))
            k += 1
    return out


def _panel(name: str, half, centre, attrs: str) -> str:
    # every digit of the doubles (repr), as the collision geoms were always written
    size, pos = (" ".join(repr(float(c)) for c in x) for x in (half, centre))
    return f'<geom name="{name}" type="box" size="{size}" pos="{pos}" {attrs}/>'


#: The box's inside as the in-box cameras see it (opaque, a matt grey), and its acrylic from
#: outside, see-through (the colours the collision geoms keep, hidden: drawn instead of the look,
#: they give the overview the same image).
INSIDE_RGBA = "0.55 0.57 0.6 1"
OUTSIDE_RGBA = {"wall": "0.7 0.85 1 0.18", "top": "0.7 0.85 1 0.22"}


def _box_xml(cfg: RoboScopeConfig, rims: bool = True) -> str:
    """Training box: floor, four walls and a top plate with square openings holding the port rims.

    Each part is its own static body (`box`, `box_top`, `port/<name>`): MuJoCo's broadphase prunes
    by body bounding boxes, and one body holding all 46 geoms overlapped every moving body, so each
    physics step tested every tool and object geom against every wall and rim (15 of 23 us of
    collision per step in PegTransfer). The walls and the top plate are collision geoms that no
    camera draws (`COLLISION_GROUP`); `_box_look_xml` draws them."""
    b = cfg.box
    X, Y, _ = b.interior
    w = b.wall
    g = []
    panels = _box_panels(cfg)

    def hidden(n: str) -> str:
        return f'class="static" group="{COLLISION_GROUP}" rgba="{OUTSIDE_RGBA[n.split("_")[0]]}"'

    # floor plate (the box sits on the table) and walls
    g.append(f'<geom name="box/floor" class="static" type="box" size="{X / 2 + w} {Y / 2 + w} 0.0025" '
             f'pos="0 0 -0.0025" rgba="0.45 0.2 0.2 1"/>')
    g += [_panel(f"box/{n}", half, c, hidden(n)) for n, half, c in panels if n.startswith("wall_")]
    g.append('</body>\n    <body name="box_top">')
    g += [_panel(f"box/{n}", half, c, hidden(n)) for n, half, c in panels if n.startswith("top_")]
    # port rims: a ring of boxes whose inner faces make a polygon of inscribed radius port_radius
    h = b.port_opening / 2
    n = b.rim_segments
    depth = h * math.sqrt(2) - b.port_radius + 0.001
    half_w = (b.port_radius + depth) * math.tan(math.pi / n) + 0.0005
    zr = b.port_z
    for name, x, y in b.ports:
        g.append(f'</body>\n    <body name="port/{name}">')
        g.append(f'<site name="port/{name}" pos="{x} {y} {zr}" size="0.0015" rgba="1 0.9 0 1"/>')
        for s in range(n if rims else 0):
            ang = 2 * math.pi * s / n
            rc = b.port_radius + depth / 2
            cx, cy = x + rc * math.cos(ang), y + rc * math.sin(ang)
            q = quat_from_matrix(rot_z(ang))
            g.append(f'<geom name="port/{name}/rim_{s}" class="static" type="box" '
                     f'size="{depth / 2} {half_w} {b.rim_thickness / 2}" pos="{cx:.10g} {cy:.10g} {zr}" '
                     f'quat="{_v(q)}" rgba="0.15 0.15 0.15 1"/>')
    return "\n      ".join(g)


def _box_look_xml(cfg: RoboScopeConfig) -> str:
    """The walls and the top plate as the cameras see them: the same boxes as the collision geoms,
    visual only (contype = conaffinity = 0, no mass), opaque in `INBOX_GROUP` and see-through in
    `OUTSIDE_GROUP`. One static body placed after everything else in the world body, so the ids of
    the bodies and geoms that exist without it, and so the physics, do not change. The names do not
    start with ``box/`` (the safety guard's collision copy keys on that prefix)."""
    g = []
    for look, group in (("in", INBOX_GROUP), ("out", OUTSIDE_GROUP)):
        for n, half, c in _box_panels(cfg):
            rgba = INSIDE_RGBA if look == "in" else OUTSIDE_RGBA[n.split("_")[0]]
            g.append(_panel(f"box_look/{look}/{n}", half, c,
                            f'contype="0" conaffinity="0" mass="0" group="{group}" rgba="{rgba}"'))
    return '<body name="box_look">' + "".join(g) + "</body>"


#: The endoscope's light: a spot light casting shadows, aimed where the endoscope looks. The
#: instruments' shadows on the floor and the targets are the main depth cue of a box trainer and
#: of surgery. A light exactly at the lens hides each tool's shadow behind the tool itself (the
#: shadow lies along the camera's own rays), so it sits `ENDO_LIGHT_OFFSET` (m, box frame) from the
#: lens: 3 cm to its side, 4 cm further into the box and 8 mm higher, just under the top plate (as
#: a box trainer's light beside its camera; a named simplification: a real scope's fibres sit a few
#: mm from its lens, where the shadow shows less). It replaces the in-box light of earlier versions
#: (its pool on the floor is this light's now); rendering with it costs more than without shadows,
#: see docs/cameras.md.
ENDO_LIGHT_OFFSET = (0.03, 0.04, 0.008)
ENDO_LIGHT_CUTOFF = 70.0  # deg: half-angle of the spot's cone (the whole floor is in it)
#: px: the shadow map's side (`<quality shadowsize>`); 512 keeps a 5 mm shaft's shadow a few texels wide
ENDO_LIGHT_SHADOWSIZE = 512


def _endoscope_light_xml(eye, target) -> str:
    pos = np.asarray(eye, float) + np.asarray(ENDO_LIGHT_OFFSET)
    d = np.asarray(target, float) - pos
    d /= np.linalg.norm(d)
    return (f'<light name="endoscope" pos="{_v(pos)}" dir="{_v(d)}" castshadow="true" cutoff="{ENDO_LIGHT_CUTOFF:g}" '
            'exponent="2" diffuse="0.6 0.6 0.55" specular="0 0 0" attenuation="1 0 0"/>')


#: Vertical field of view (deg) of the `endoscope_wide` camera: what a 160 deg diagonal fisheye
#: needs of a 4:3 pinhole (its corners at 80 deg off axis).
WIDE_FOVY = 147.3


def scene_xml(
    cfg: RoboScopeConfig = DEFAULT,
    gains: dict[str, tuple[float, float]] | None = None,
    rims: bool = True,
    objects: str = "",
) -> str:
    """The whole twin: table, box, both arms with forceps, cameras, servos.

    `gains` maps joint name to (kp, kv) of its servo; `roboscope_gym.model.scene` fills it from
    the joint inertias so every joint follows its command with the same bandwidth. `rims=False`
    leaves out the port rims (the safety guard's collision copy, where the RCM rule covers them).
    `objects` is MJCF placed in the world body: a task's objects (use `OBJECT_CLASS` for contact).
    """
    b = cfg.box
    arms, acts, eqs, excludes = [], [], [], []
    for m in cfg.mounts:
        p = f"{m.name}/"
        arms.append(arm_body_xml(cfg, p, m.base_pos, m.base_yaw))
        for i, j in enumerate(JOINT_NAMES):
            kp, kv = (gains or {}).get(p + j, (1000.0, 50.0))
            tau = JOINT_TORQUE[i]
            acts.append(
                f'<position name="{p}{j}" joint="{p}{j}" kp="{kp:.6g}" ctrlrange="{JOINT_LOWER[i]:.10g} '
                f'{JOINT_UPPER[i]:.10g}" forcerange="{-tau} {tau}"/>'
            )
            acts.append(
                f'<velocity name="{p}{j}_vel" joint="{p}{j}" kv="{kv:.6g}" ctrlrange="-7 7" '
                f'forcerange="{-tau} {tau}"/>'
            )
        t = cfg.tool
        acts.append(
            f'<position name="{p}jaw" joint="{p}jaw_a_joint" kp="{t.jaw_kp}" ctrlrange="-0.2 {t.jaw_open}" '
            f'forcerange="{-t.jaw_torque} {t.jaw_torque}"/>'
        )
        eqs.append(f'<joint joint1="{p}jaw_b_joint" joint2="{p}jaw_a_joint" solref="{cfg.sim.contact_timeconst} 1"/>')
        excludes.append(f'<exclude body1="{p}jaw_a" body2="{p}jaw_b"/>')
        # the base is welded to the world, so MuJoCo's parent filter does not cover the shoulder
        excludes.append(f'<exclude body1="{p}shoulder_link" body2="{p}base"/>')
        excludes.append(f'<exclude body1="{p}shoulder_link" body2="world"/>')
    Z = b.interior[2]
    endo_eye = (0.0, -b.interior[1] / 2 + 0.012, Z - 0.012)
    endo_target = (0.0, 0.03, 0.0)
    stereo = []
    base = 0.03  # m between the stereo cameras (two wide-angle cameras, as in the paper)
    for name, s in (("stereo_left", -1), ("stereo_right", 1)):
        eye = (s * base / 2, endo_eye[1], endo_eye[2])
        tgt = (s * base / 2, endo_target[1], endo_target[2])
        stereo.append(f'<camera name="{name}" pos="{_v(eye)}" xyaxes="{look_at_xyaxes(eye, tgt)}" fovy="80"/>')
    ov_eye, ov_tgt = (0.0, -1.05, 0.75), (0.0, 0.0, 0.12)
    return f"""<mujoco model="roboscope">
  {_compiler()}
  <option timestep="{cfg.sim.timestep}" integrator="implicitfast" cone="elliptic" impratio="10">
    <!-- bodies at rest (objects lying on the board) sleep until touched: most of the contact work -->
    <flag sleep="enable"/>
  </option>
  <size memory="20M"/>
  <visual>
    <global offwidth="1280" offheight="960"/>
    <!-- one shadow (the endoscope's light's, ENDO_LIGHT_SHADOWSIZE) and no multisampling: CPU rendering
         (EGL on Mesa) runs about twice as fast without multisampling.
         Capsules and cylinders in 16 slices x 8 stacks (MuJoCo's default 28 x 16): Mesa's vertex
         work falls and a 240 x 320 endoscope frame renders in 0.75x the time (PegTransfer, median of
         6 interleaved rounds); the tool shafts are then 16-gons, not visible at these sizes. Box faces
         keep 4 x 4 quads, which the per-vertex lighting needs for the light's pool. -->
    <quality shadowsize="{ENDO_LIGHT_SHADOWSIZE}" offsamples="0" numslices="16" numstacks="8"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.5 0.5 0.5" specular="0 0 0"/>
  </visual>
  <statistic center="0 0 0.15" extent="0.9"/>
  {_defaults(cfg)}
  <worldbody>
    <light name="top" pos="0 0 1.5" dir="0 0 -1" directional="true" castshadow="false" diffuse="0.4 0.4 0.4"/>
    {_endoscope_light_xml(endo_eye, endo_target)}
    <geom name="table" class="static" type="plane" size="0.9 0.5 0.01" pos="0 0 -0.005" rgba="0.55 0.5 0.45 1"/>
    <body name="box">
      {_box_xml(cfg, rims)}
    </body>
    <camera name="endoscope" pos="{_v(endo_eye)}" xyaxes="{look_at_xyaxes(endo_eye, endo_target)}" fovy="95"/>
    {"".join(stereo)}
    <camera name="overview" pos="{_v(ov_eye)}" xyaxes="{look_at_xyaxes(ov_eye, ov_tgt)}" fovy="50"/>
    <!-- the fisheye endoscope's source: a wide pinhole at the endoscope's pose, remapped through the
         lens by `roboscope_gym.model.cameras.FisheyeLens` (which sets its own frustum) -->
    <camera name="endoscope_wide" pos="{_v(endo_eye)}" xyaxes="{look_at_xyaxes(endo_eye, endo_target)}"
            fovy="{WIDE_FOVY}"/>
    {"".join(arms)}
    {objects}
    {_box_look_xml(cfg)}
  </worldbody>
  <contact>{"".join(excludes)}</contact>
  <equality>{"".join(eqs)}</equality>
  <actuator>{"".join(acts)}</actuator>
</mujoco>
"""
