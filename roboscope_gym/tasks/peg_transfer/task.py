"""FLS task 1, peg transfer: lift each object off a peg with one tool, hand it mid-air to the other
tool, place it on a peg on the other side; then back.

- Scene: a pegboard (14 x 8 cm) on the box floor with 12 pegs (4 mm thick, 25 mm tall), 6 each
  side of the centre line; `n_objects` (6) objects, each a square ring (14 mm, 7 mm hole, 3 mm
  thick) with two upright fins, thin across y, on its -x side (the left tool grips it) and on its
  +x side (the right tool's); the tools grip them with their jaws rolled 90 degrees, closing
  along y. Objects start on the left pegs (random pegs, yaw jittered +-8 degrees) and go to
  random free pegs on the right, then back when `round_trip`. Grasping is by contact and friction
  only: nothing attaches an object to a jaw.
- Object states each step: on a peg (the peg passes through its hole), held (touching the jaws of a
  tool and off the board), or free. A drop is an object that leaves the jaws and comes to rest on
  the board or floor, not on a peg; it counts as outside the field of view when the endoscope
  camera does not see where it landed.
- environment_state (7 per object + 15): each object's position (3, m) and orientation quaternion
  (4), then both tool tips (6, m), then three relative features of the current leg's object (the
  last leg's once every leg is done), in the world frame (m): `left_to_grip` and `right_to_grip`,
  the point where that tool's jaw tip grips the object's fin (`grip_point`, what the expert aims
  at) less the tool's tip, and `to_peg`, the leg's target peg top less the object's centre (the
  target peg is in the state nowhere else). A policy need not subtract two normalised positions to
  the millimetre to find its fin or its peg.
- Reward (terms in ``info["reward_terms"]``): ``place`` = +1 for each object placed on a target peg,
  ``drop`` = -1 per drop (-5 outside the view), and two small shaping terms per step: ``transport``
  = -0.01 x the distance of the next object to its target peg / 10 cm, and ``reach`` = -0.01 x the
  distance from the tip of the tool that takes the next object next (the lifter until it holds it,
  then the placer until it does) to the object / 10 cm. `n_objects` (1 to 6) and `round_trip` are
  the curriculum knobs.
- Success: every object on a peg of its final side, no drop outside the field of view. FLS cut-off
  300 s; proficiency 48 s for the full task (docs/fls.md).
- Markers (`visual_markers`, drawn, never touched): the object of the current leg in a pulsing
  ring of the colour of the tool that must take it next (left blue, right yellow; the lifter until
  it holds it, then the placer), its target peg on a disc of the placer's colour with a cap of
  that colour on its top, that tool's tip in its colour; a green flash on a peg where an object was
  placed.
"""

from __future__ import annotations

import math

import numpy as np

from roboscope_gym.model import markers
from roboscope_gym.model.markers import Marker
from roboscope_gym.tasks.base import Task, TaskView, flash, jaw_geoms, just_done, tool_words, xyz

BOARD_HALF = (0.07, 0.04, 0.003)  # m
BOARD_CENTRE = (0.0, 0.0)
PEG_RADIUS, PEG_HEIGHT = 0.002, 0.025  # above the board
RING_HALF, HOLE_HALF, RING_THICK = 0.007, 0.0035, 0.003
FIN_HALF = (0.0025, 0.0006, 0.004)  # x, y (gripped across), z
FIN_X = 0.006  # fin centres' offset from the ring centre along x, m
LEFT_PEGS = [(x, y) for x in (-0.06, -0.035) for y in (-0.025, 0.0, 0.025)]
RIGHT_PEGS = [(-x, y) for x, y in LEFT_PEGS]
ON_PEG_RADIUS = HOLE_HALF  # the peg's axis inside the hole


def board_top() -> float:
    return 2 * BOARD_HALF[2]


def peg_top() -> float:
    return board_top() + PEG_HEIGHT


def grip_point(position: np.ndarray, rotation: np.ndarray, arm: int) -> np.ndarray:
    """Where tool `arm`'s jaw tip grips the fin on its side of an object at `position` (its centre,
    m) turned by `rotation` (3 x 3, world from object): 1 mm out from the fin's centre along the
    object's x, 1.5 mm over the ring's top (the expert's grasp point)."""
    local = np.array([(-1.0 if arm == 0 else 1.0) * (FIN_X + 0.001), 0.0, RING_THICK / 2 + 0.0015])
    return np.asarray(position) + np.asarray(rotation) @ local


def _object_xml(k: int) -> str:
    h, i, t = RING_HALF, HOLE_HALF, RING_THICK / 2
    w = (h - i) / 2  # half-width of a ring side
    sides = [((0.0, i + w), (h, w)), ((0.0, -(i + w)), (h, w)), ((i + w, 0.0), (w, i)), ((-(i + w), 0.0), (w, i))]
    geoms = "".join(
        f'<geom name="obj{k}_ring{j}" class="object" type="box" size="{sx} {sy} {t}" pos="{px} {py} 0" mass="0.00015"/>'
        for j, ((px, py), (sx, sy)) in enumerate(sides)
    )
    fx, fy, fz = FIN_HALF
    for name, sign in (("a", -1.0), ("b", 1.0)):  # a: the left tool's side, b: the right tool's
        geoms += (f'<geom name="obj{k}_fin_{name}" class="object" type="box" size="{fx} {fy} {fz}" '
                  f'pos="{sign * FIN_X} 0 {t + fz}" mass="0.00005" rgba="0.95 0.35 0.1 1"/>')
    return f'<body name="obj{k}" pos="0 0 -1"><freejoint name="obj{k}"/>{geoms}</body>'


class PegTransfer(Task):
    name = "peg_transfer"
    description = ("Lift each object with the left grasper, hand it mid-air to the right grasper, place it on a "
                   "peg on the right side; then bring every object back the same way.")
    cutoff_time = 300.0
    #: |reward| of a step, 99th percentile over the expert's and a random policy's steps (0.02291, rounded up;
    #: scripts/reward_scales.py): what reward_mode="normalised" divides by
    reward_scale = 0.023
    #: task events (`Task.emit`), per tool: a grasp attempt that closed on an object ("grasp") or
    #: on nothing ("grasp_fail"), a drop (and whether outside the endoscope's view), an object
    #: placed on its target peg
    event_kinds = ("grasp", "grasp_fail", "drop", "drop_outside_view", "place")
    #: a jaw is open at or above `OPEN_ANGLE` (rad per jaw; fully open 0.6; the expert opens to 0.26
    #: for a fin) and closed below `GRASP_ANGLE` (a jaw closed on a 1.2 mm fin reads ~0.02); a grasp
    #: attempt starts when an open jaw closes past `GRASP_ANGLE` and is judged `GRASP_SETTLE_S`
    #: later, or when the jaw opens past `OPEN_ANGLE` again sooner (the band between the two keeps
    #: a jaw's jitter from counting as attempts)
    OPEN_ANGLE = 0.15
    GRASP_ANGLE = 0.1
    GRASP_SETTLE_S = 0.4

    def __init__(self, n_objects: int = 6, round_trip: bool = True):
        if not 1 <= n_objects <= 6:
            raise ValueError(f"n_objects must be 1 to 6, got {n_objects}")
        self.n, self.round_trip = n_objects, round_trip

    def objects_xml(self) -> str:
        bx, by, bz = BOARD_HALF
        board = (f'<body name="pegboard" pos="{BOARD_CENTRE[0]} {BOARD_CENTRE[1]} {bz}">'
                 f'<geom name="pegboard" class="static" type="box" size="{bx} {by} {bz}" rgba="0.25 0.45 0.3 1"/>')
        for j, (x, y) in enumerate(LEFT_PEGS + RIGHT_PEGS):
            board += (f'<geom name="peg{j}" class="static" type="cylinder" size="{PEG_RADIUS} {PEG_HEIGHT / 2}" '
                      f'pos="{x - BOARD_CENTRE[0]} {y - BOARD_CENTRE[1]} {bz + PEG_HEIGHT / 2}" rgba="0.85 0.85 0.8 '
                      '1"/>')
        board += "</body>"
        return board + "".join(_object_xml(k) for k in range(self.n))

    def state_names(self) -> list[str]:
        per = [f"obj{k}.{c}" for k in range(self.n) for c in ("x", "y", "z", "qw", "qx", "qy", "qz")]
        return per + xyz("left_tip") + xyz("right_tip") + xyz("left_to_grip") + xyz("right_to_grip") + xyz("to_peg")

    def reset(self, view: TaskView, rng: np.random.Generator) -> None:
        m, d = view.model, view.data
        self.pegs = np.array(LEFT_PEGS + RIGHT_PEGS)
        start = rng.choice(6, self.n, replace=False)
        dest = rng.choice(6, self.n, replace=False) + 6
        # legs of the protocol: (object, from peg, to peg, giver arm, taker arm)
        self.legs = [(k, int(start[k]), int(dest[k]), 0, 1) for k in range(self.n)]
        if self.round_trip:
            back = rng.choice(6, self.n, replace=False)
            self.legs += [(k, int(dest[k]), int(back[k]), 1, 0) for k in range(self.n)]
        self.leg = 0
        self.qadr = [m.jnt_qposadr[m.joint(f"obj{k}").id] for k in range(self.n)]
        self.vadr = [m.jnt_dofadr[m.joint(f"obj{k}").id] for k in range(self.n)]
        z = board_top() + RING_THICK / 2 + 0.0002
        for k in range(self.n):
            x, y = self.pegs[start[k]]
            yaw = rng.uniform(-math.radians(8), math.radians(8))
            d.qpos[self.qadr[k] : self.qadr[k] + 7] = [x, y, z, math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]
            d.qvel[self.vadr[k] : self.vadr[k] + 6] = 0.0
        self.body = [m.body(f"obj{k}").id for k in range(self.n)]
        # geom -> object index, geom -> tool whose jaw it is, geom -> is a support (board, floor)
        self.geom_obj = np.full(m.ngeom, -1)
        for k, b in enumerate(self.body):
            self.geom_obj[m.geom_bodyid == b] = k
        self.geom_jaw = np.full(m.ngeom, -1)
        for arm, name in enumerate(("left", "right")):
            self.geom_jaw[list(jaw_geoms(m, name))] = arm
        self.geom_support = np.zeros(m.ngeom, bool)
        self.geom_support[[m.geom("pegboard").id, m.geom("box/floor").id]] = True
        self.was_held = [False] * self.n
        self.last_holder = [-1] * self.n  # the tool that held each object last
        self._attempt: list[float | None] = [None, None]  # per tool: the time its jaw closed past GRASP_ANGLE, or None
        self._jaw_was_open = [view.jaw_angle(arm) >= self.OPEN_ANGLE for arm in (0, 1)]  # the jaws start closed
        self.grasps = 0
        self.failed_grasps = 0
        self.drops = 0
        self.drops_outside_view = 0
        self.placed = 0
        self._cam = m.camera("endoscope").id
        self._taker_leg = (0, 0)  # (leg, the tool that takes its object next): the markers' and words' only
        self._placed_at: tuple[float, np.ndarray] | None = None  # (time, peg top) of the last placement

    # --- object state ------------------------------------------------------------------------------

    def position(self, view: TaskView, k: int) -> np.ndarray:
        """Object k's centre (m)."""
        return view.data.xpos[self.body[k]].copy()

    def rotation(self, view: TaskView, k: int) -> np.ndarray:
        """Object k's orientation (3 x 3, world from object)."""
        return view.data.xmat[self.body[k]].reshape(3, 3).copy()

    def speed(self, view: TaskView, k: int) -> float:
        """Norm of object k's spatial velocity (MuJoCo's cvel: rad/s and m/s together)."""
        return float(np.linalg.norm(view.data.cvel[self.body[k]]))

    def on_peg(self, view: TaskView, k: int) -> int:
        """The peg through object k's hole, or -1."""
        p = self.position(view, k)
        if p[2] > peg_top():
            return -1
        dist = np.linalg.norm(self.pegs - p[:2], axis=1)
        j = int(np.argmin(dist))
        return j if dist[j] < ON_PEG_RADIUS else -1

    def _contacts(self, view: TaskView) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per object: the tool touching it (-1 none, the left if both), whether it touches the
        board or floor, and (n x 2) which tools' jaws touch it, from one pass over MuJoCo's
        contact list."""
        d = view.data
        held = np.full(self.n, -1)
        supported = np.zeros(self.n, bool)
        touch = np.zeros((self.n, 2), bool)
        if d.ncon:
            g = d.contact.geom[: d.ncon]
            for a, b in ((g[:, 0], g[:, 1]), (g[:, 1], g[:, 0])):
                k, jaw, sup = self.geom_obj[a], self.geom_jaw[b], self.geom_support[b]
                for kk, jj in zip(k[(k >= 0) & (jaw >= 0)], jaw[(k >= 0) & (jaw >= 0)], strict=True):
                    held[kk] = jj if held[kk] < 0 else min(held[kk], jj)
                    touch[kk, jj] = True
                supported[k[(k >= 0) & sup]] = True
        return held, supported, touch

    def _grasp_attempts(self, view: TaskView, touch: np.ndarray) -> None:
        """Count grasp attempts per tool: a jaw closing past `GRASP_ANGLE` starts one; it is a
        grasp if the jaws touch an object `GRASP_SETTLE_S` later, a failed grasp if they touch
        none then, or open again before."""
        for arm in (0, 1):
            angle = view.jaw_angle(arm)
            start = self._attempt[arm]
            if start is None:
                if self._jaw_was_open[arm] and angle < self.GRASP_ANGLE:
                    self._attempt[arm] = view.time
            elif angle >= self.OPEN_ANGLE:  # opened again before it was judged
                self._attempt[arm] = None
                self.failed_grasps += 1
                self.emit("grasp_fail", arm)
            elif view.time - start >= self.GRASP_SETTLE_S - 1e-9:
                self._attempt[arm] = None
                ok = bool(touch[:, arm].any())
                self.grasps += ok
                self.failed_grasps += not ok
                self.emit("grasp" if ok else "grasp_fail", arm)
            if angle >= self.OPEN_ANGLE or angle < self.GRASP_ANGLE:
                self._jaw_was_open[arm] = angle >= self.OPEN_ANGLE

    def _still(self, view: TaskView, k: int) -> bool:
        v = view.data.qvel[self.vadr[k] : self.vadr[k] + 3]
        return float(v @ v) < 1e-4  # slower than 1 cm/s

    def in_view(self, view: TaskView, point: np.ndarray) -> bool:
        """Whether the endoscope camera sees `point` (inside its image, in front of it)."""
        m, d = view.model, view.data
        R = d.cam_xmat[self._cam].reshape(3, 3)
        v = R.T @ (point - d.cam_xpos[self._cam])  # camera frame: looks along -z
        if v[2] >= 0:
            return False
        fovy = math.radians(m.cam_fovy[self._cam])
        h, w = view.image_size
        ty = math.tan(fovy / 2)
        tx = ty * w / h
        return abs(v[0] / -v[2]) <= tx and abs(v[1] / -v[2]) <= ty

    # --- Task API ----------------------------------------------------------------------------------

    def observe(self, view: TaskView) -> np.ndarray:
        parts = [view.data.qpos[a : a + 7] for a in self.qadr]
        tips = [view.tool_tip(0), view.tool_tip(1)]
        k, _, to, _, _ = self.legs[min(self.leg, len(self.legs) - 1)]
        p, R = self.position(view, k), self.rotation(view, k)
        rel = [grip_point(p, R, arm) - tips[arm] for arm in (0, 1)]
        return np.concatenate([*parts, *tips, *rel, np.array([*self.pegs[to], peg_top()]) - p])

    def update(self, view: TaskView) -> float:
        drop = transport = reach = 0.0
        place = 0.0
        holder, supported, touch = self._contacts(view)
        self._grasp_attempts(view, touch)
        for k in range(self.n):
            if holder[k] >= 0:
                self.was_held[k] = True
                self.last_holder[k] = int(touch[k, 1]) if not touch[k, 0] else 0
            elif self.was_held[k] and supported[k] and self._still(view, k) and self.on_peg(view, k) < 0:
                self.was_held[k] = False
                self.drops += 1
                outside = not self.in_view(view, self.position(view, k))
                self.drops_outside_view += int(outside)
                drop -= 5.0 if outside else 1.0
                self.emit("drop", self.last_holder[k])
                if outside:
                    self.emit("drop_outside_view", self.last_holder[k])
            elif self.was_held[k] and self.on_peg(view, k) >= 0:
                self.was_held[k] = False
        # advance the protocol: the current leg is done when its object rests on its target peg
        while self.leg < len(self.legs):
            k, _, to, lifter, placer = self.legs[self.leg]
            if self.on_peg(view, k) == to and holder[k] < 0:
                self.leg += 1
                self.placed += 1
                place += 1.0
                self._placed_at = (view.time, np.array([*self.pegs[to], board_top()]))
                self.emit("place", placer)
            else:
                p = self.position(view, k)
                target = np.array([*self.pegs[to], board_top()])
                transport = -0.01 * float(np.linalg.norm(p - target)) / 0.1
                taker = placer if touch[k, lifter] else lifter
                # for the markers: the placer's turn from the lifter's grasp on, until the leg ends
                if self._taker_leg[0] != self.leg:
                    self._taker_leg = (self.leg, lifter)
                if touch[k, lifter] or touch[k, placer]:
                    self._taker_leg = (self.leg, placer)
                if not touch[k, placer]:
                    reach = -0.01 * float(np.linalg.norm(view.tool_tip(taker) - p)) / 0.1
                break
        return self.reward(drop=drop, place=place, transport=transport, reach=reach)

    def done(self, view: TaskView) -> bool:
        return self.leg >= len(self.legs) or self.drops_outside_view > 0

    def _taker(self) -> int | None:
        """The tool that must take the current leg's object next, or None when every leg is done."""
        if self.leg >= len(self.legs):
            return None
        leg, taker = getattr(self, "_taker_leg", (-1, 0))
        return taker if leg == self.leg else self.legs[self.leg][3]

    def visual_markers(self, view: TaskView) -> list[Marker]:
        t = view.time
        out: list[Marker] = []
        taker = self._taker()
        if taker is not None:
            k, _, to, _, placer = self.legs[self.leg]
            p = self.position(view, k)
            out.append(markers.ring(p, 0.011 + 0.002 * markers.pulse(t), markers.tool_rgba(taker), width=0.0009,
                                    emission=0.9))
            peg = np.array([*self.pegs[to], board_top() + 0.0003])
            out += markers.outlined_disc(peg, 0.008, markers.tool_rgba(placer))
            # and a cap on the peg's top, where the object's hole goes on
            out.append(markers.disc(peg + np.array([0.0, 0.0, PEG_HEIGHT + 0.0002]), 0.003 + 0.0008 * markers.pulse(t),
                                    markers.tool_rgba(placer)))
            out += markers.tool_tip_ring(taker, True, t) + markers.tool_tip_ring(1 - taker, False)
        if (last := getattr(self, "_placed_at", None)) is not None:
            out += flash(last[1], t - last[0], radius=0.008)
        return out

    def guidance(self, view: TaskView) -> str:
        done = just_done(view, getattr(self, "_placed_at", None), f"object placed ({self.placed} of {len(self.legs)})!")
        taker = self._taker()
        if taker is None:
            return f"{done}all {len(self.legs)} transfers done"
        _, _, _, lifter, placer = self.legs[self.leg]
        step = (f"lift the ringed object with {tool_words(lifter)}, hand it to the {markers.TOOL_NAMES[placer]} tool"
                if taker == lifter else f"take it with {tool_words(placer)} and place it on the marked peg")
        return f"{done}transfer {self.leg + 1} of {len(self.legs)}: {step}"

    def success(self, view: TaskView) -> bool:
        return self.leg >= len(self.legs) and self.drops_outside_view == 0

    def metrics(self, view: TaskView) -> dict[str, float]:
        return {"transfers_done": float(self.placed), "transfers_total": float(len(self.legs)),
                "drops": float(self.drops), "drops_outside_view": float(self.drops_outside_view),
                "grasps": float(self.grasps), "failed_grasps": float(self.failed_grasps)}
