"""Touch a sequence of targets on the box floor with the tool tips, gently.

- Reset: `n_targets` (4) discs on the box floor, alternately for the left and the right tool, each
  inside its tool's port cone (at most 35 degrees from the port's vertical), 2 cm from the walls,
  at most 4 cm outward of its port and 2 cm past the centre line (so the two tools and wrists
  keep clear of each other).
- A target is touched when the active tool's tip is within `TOUCH_RADIUS` (3 mm) of it. Touching
  is gentle when the jaws push on the floor with at most `FORCE_LIMIT` (2 N).
- environment_state (14): active target (3, m), active tip (3, m), other tip (3, m), active tool
  (0 left, 1 right), fraction of targets touched, the active target from the active tip (3, m:
  target - tip, the difference a policy must resolve to the millimetre, given directly so that a
  learner need not subtract two normalised positions to that precision). With the option
  ``near_scale`` (m, default off) 3 more: ``to_target_near`` = near_scale * tanh(to_target /
  near_scale) per axis, the same difference magnified near the target and saturated beyond a few
  near_scale: a learner normalises each number by its spread over a recording (24-36 mm for
  ``to_target``, so a millimetre is 0.03-0.04 of its input unit), and this one's horizontal
  spread is about near_scale (2.5-2.7 mm at 3 mm), so a millimetre there is about 0.4 of it. Its
  vertical component is saturated in nearly every frame (the tip is above the target), a spread of
  about 0.1 mm, so the last millimetres of a descent are far out in its tail: at 3 mm it did not
  help ACT (policies/README.md, sixth sweep).
- Reward (terms in ``info["reward_terms"]``): dense (default): ``force`` = -1 per newton above the
  force limit, ``distance`` = -distance / 5 cm per step, ``touch`` = +1 per target touched;
  ``reward_type="sparse"``: ``touch`` only.
- Success: every target touched and the peak floor force within the limit.
- Markers (`visual_markers`, drawn, never touched): the active target on a pulsing disc of its
  tool's colour (left blue, right yellow) with an arrow pointing down at it, the targets after it
  on small dim discs of theirs, the tool whose turn it is with its tip in its colour; a green
  flash where a target was touched.
"""

from __future__ import annotations

import math

import numpy as np

from roboscope_gym.config import BoxConfig
from roboscope_gym.model import markers
from roboscope_gym.model.markers import Marker
from roboscope_gym.tasks.base import (
    Task,
    TaskView,
    contact_force,
    flash,
    jaw_geoms,
    just_done,
    tool_words,
    xyz,
)

TOUCH_RADIUS = 0.003  # m
FORCE_LIMIT = 2.0  # N
MAX_TILT = math.radians(35.0)


def sample_in_cone(rng: np.random.Generator, box: BoxConfig, port: np.ndarray, z_range: tuple[float, float],
                   tilt: float = MAX_TILT, wall_margin: float = 0.02, inward: float | None = None,
                   across: float | None = None) -> np.ndarray:
    """A point of `box`'s workspace (wall_margin from the walls, z in z_range) inside the port's
    tilt cone, by rejection. `inward` (m): at most this far outward of the port (a tool reaching far
    outward swings its flange toward the other arm); `across` (m): at most this far past the box's
    centre line into the other tool's half."""
    lo = box.workspace_lo + wall_margin
    hi = box.workspace_hi - wall_margin
    left = port[0] < 0
    if inward is not None:
        if left:
            lo[0] = max(lo[0], port[0] - inward)
        else:
            hi[0] = min(hi[0], port[0] + inward)
    if across is not None:
        if left:
            hi[0] = min(hi[0], across)
        else:
            lo[0] = max(lo[0], -across)
    for _ in range(1000):
        p = np.array([rng.uniform(lo[0], hi[0]), rng.uniform(lo[1], hi[1]), rng.uniform(*z_range)])
        v = p - port
        if math.atan2(math.hypot(v[0], v[1]), -v[2]) <= tilt and 0.04 <= np.linalg.norm(v) <= 0.19:
            return p
    raise RuntimeError("no target found in the port's cone")  # pragma: no cover


class TargetTouch(Task):
    name = "target_touch"
    description = "Touch each highlighted target on the floor of the box with the tool tip, gently."
    cutoff_time = 60.0
    event_kinds = ("touch",)  # per tool (`Task.emit`)

    def __init__(self, n_targets: int = 4, reward_type: str = "dense", near_scale: float | None = None):
        if reward_type not in ("dense", "sparse"):  # n_targets is the curriculum knob (1 to ...)
            raise ValueError(f"reward_type must be 'dense' or 'sparse', got {reward_type!r}")
        if n_targets < 1:
            raise ValueError(f"n_targets must be at least 1, got {n_targets}")
        if near_scale is not None and not (isinstance(near_scale, (int, float)) and 0 < near_scale <= 0.05):
            raise ValueError(f"near_scale is a length in metres in (0, 0.05] (e.g. 0.003) or None, got {near_scale!r}")
        self.n, self.reward_type = n_targets, reward_type
        self.near_scale = None if near_scale is None else float(near_scale)
        #: |reward| of a step (reward_mode="normalised" divides by it): dense, the 99th percentile over the
        #: expert's and a random policy's steps (2.719, rounded up; scripts/reward_scales.py); sparse, a
        #: touch's 1 (its only term)
        self.reward_scale = 2.8 if reward_type == "dense" else 1.0
        self.targets = np.zeros((n_targets, 3))
        self.active = 0
        self.peak_force = 0.0
        self.path_length = 0.0

    def objects_xml(self) -> str:
        return "".join(
            f'<body name="target_{k}" mocap="true" pos="0 0 -1"><geom name="target_{k}" type="cylinder" '
            f'size="{TOUCH_RADIUS} 0.0004" contype="0" conaffinity="0" rgba="0.1 0.9 0.2 1"/></body>'
            for k in range(self.n)
        )

    def state_names(self) -> list[str]:
        names = xyz("target") + xyz("active_tip") + xyz("other_tip") + ["active_tool", "targets_done"]
        names += xyz("to_target")
        return names + xyz("to_target_near") if self.near_scale is not None else names

    def arm_of(self, k: int) -> int:
        return k % 2

    def reset(self, view: TaskView, rng: np.random.Generator) -> None:
        box = view.cfg.box
        self.targets = np.array([sample_in_cone(rng, box, view.port(self.arm_of(k)), (0.0005, 0.0005), inward=0.04,
                                                across=0.02)
                                 for k in range(self.n)])
        self.active = 0
        self.peak_force = 0.0
        self.path_length = 0.0
        self._last_tips = [view.tool_tip(0), view.tool_tip(1)]
        self._mocap = [view.model.body(f"target_{k}").mocapid[0] for k in range(self.n)]
        self._jaws = [jaw_geoms(view.model, a) for a in ("left", "right")]
        self._floor = {view.model.geom("box/floor").id}
        self._touched: tuple[float, np.ndarray] | None = None  # (time, where) of the last touch
        self._show(view)

    def _show(self, view: TaskView) -> None:
        for k, mid in enumerate(self._mocap):
            view.data.mocap_pos[mid] = self.targets[k] if k >= self.active else np.array([0.0, 0.0, -1.0])

    def observe(self, view: TaskView) -> np.ndarray:
        k = min(self.active, self.n - 1)
        arm = self.arm_of(k)
        tip = view.tool_tip(arm)
        to_target = self.targets[k] - tip
        parts = [self.targets[k], tip, view.tool_tip(1 - arm), [arm, self.active / self.n], to_target]
        if self.near_scale is not None:
            parts.append(self.near_scale * np.tanh(to_target / self.near_scale))
        return np.concatenate(parts)

    def update(self, view: TaskView) -> float:
        tips = [view.tool_tip(0), view.tool_tip(1)]
        self.path_length += sum(float(np.linalg.norm(t - s)) for t, s in zip(tips, self._last_tips, strict=True))
        self._last_tips = tips
        force = max(contact_force(view.model, view.data, jaws, self._floor) for jaws in self._jaws)
        self.peak_force = max(self.peak_force, force)
        dense = self.reward_type == "dense"
        terms = {"force": -max(0.0, force - FORCE_LIMIT)} if dense else {}
        if self.active >= self.n:
            return self.reward(**terms, touch=0.0)
        arm = self.arm_of(self.active)
        dist = float(np.linalg.norm(tips[arm] - self.targets[self.active]))
        if dense:
            terms["distance"] = -dist / 0.05
        touched = dist <= TOUCH_RADIUS
        if touched:
            self.emit("touch", arm)
            self._touched = (view.time, self.targets[self.active].copy())
            self.active += 1
            self._show(view)
        return self.reward(**terms, touch=float(touched))

    def done(self, view: TaskView) -> bool:
        return self.active >= self.n

    def visual_markers(self, view: TaskView) -> list[Marker]:
        t = view.time
        out: list[Marker] = []
        for k in range(self.active + 1, self.n):  # the targets after the active one: faint
            out.append(markers.disc(self.targets[k] - np.array([0.0, 0.0, 0.0002]), 0.0045,
                                    markers.tool_rgba(self.arm_of(k)), emission=0.2))
        if self.active < self.n:
            arm = self.arm_of(self.active)
            p = markers.pulse(t)
            out += markers.outlined_disc(self.targets[self.active] - np.array([0.0, 0.0, 0.0006]), 0.008 + 0.002 * p,
                                         markers.tool_rgba(arm))
            out.append(markers.pointer(self.targets[self.active], markers.tool_rgba(arm), t=t))
            out += markers.tool_tip_ring(arm, True, t) + markers.tool_tip_ring(1 - arm, False)
        if (last := getattr(self, "_touched", None)) is not None:
            out += flash(last[1], t - last[0])
        return out

    def guidance(self, view: TaskView) -> str:
        done = just_done(view, getattr(self, "_touched", None), f"target {self.active} of {self.n} touched!")
        if self.active >= self.n:
            return f"{done}all {self.n} targets touched"
        return (f"{done}target {self.active + 1} of {self.n}: touch the marked target with "
                f"{tool_words(self.arm_of(self.active))}")

    def success(self, view: TaskView) -> bool:
        return self.done(view) and self.peak_force <= FORCE_LIMIT

    def metrics(self, view: TaskView) -> dict[str, float]:
        return {"targets_touched": float(self.active), "peak_floor_force_N": self.peak_force,
                "path_length_m": self.path_length}

