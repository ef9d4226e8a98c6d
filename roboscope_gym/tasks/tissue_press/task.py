"""The paper's foam experiment as a task: press the tool tip into a foam block to target depths
and hold each.

The foam is a penalty-contact block (a named simplification, "an equivalent soft model" rather
than a MuJoCo flex): its contact stiffness is set directly (solref = -400 N/m, -30 N s/m), so the
jaws sink into it with a force that grows with depth (about 1 N at 2 mm, 3 N at 5 mm, 12 N at
10 mm, stiffening as more of the jaws goes in).

- Reset: foam block (6 x 6 x 3 cm) under the chosen tool (left or right), centre jittered +-5 mm;
  `n_presses` (3) target depths drawn from 3-8 mm.
- environment_state (8): target depth (m), current depth of the tip below the foam's surface (m),
  hold progress (0-1), foam force (N), tip position (3, m), presses done (fraction).
- A press counts when the depth stays within `TOLERANCE` (1 mm) of the target for `HOLD` (1 s).
- Reward (terms in ``info["reward_terms"]``): ``depth`` = -|depth - target| / 5 mm per step while a
  press is pending, ``press`` = +1 per completed press.
- Success: every press held. Metrics: presses done, peak force, RMS depth error while holding, and
  the displacement trace (the paper's figure) is `task.trace` (time s, depth m).
- Marker (drawn, never touched: no contact, so no physics): a thin blue band round the foam at the
  pending press's target depth, `2 * TOLERANCE` thick (the depths that count), its edges
  `BAND_MARGIN` out of the foam's sides; it moves to the next depth as each press completes and
  out of sight when all are done. `visual_markers` adds, drawn at render time: the tool's tip in its
  colour (left blue, right yellow), a pulsing disc of that colour on the foam round the tip, which
  fills with green as the hold goes on (the hold's progress), and a green flash when a press counts.
"""

from __future__ import annotations

import numpy as np

from roboscope_gym.model import markers
from roboscope_gym.model.markers import Marker
from roboscope_gym.tasks.base import (
    Task,
    TaskView,
    contact_force,
    flash,
    jaw_geoms,
    just_done,
    soft_pad_xml,
    tool_words,
    xyz,
)

FOAM_HALF = (0.03, 0.03, 0.015)  # m
TOLERANCE = 0.001  # m
HOLD = 1.0  # s
BAND_MARGIN = 0.003  # m: how far the depth band sticks out of the foam's sides
#: where the band waits while no press is pending (under the box floor)
HIDDEN = np.array([0.0, 0.0, -1.0])


class TissuePress(Task):
    name = "tissue_press"
    description = "Press the tool tip into the foam to each target depth and hold it there."
    cutoff_time = 60.0
    #: |reward| of a step, 99th percentile over the expert's and a random policy's steps (17.26, rounded up;
    #: scripts/reward_scales.py): what reward_mode="normalised" divides by
    reward_scale = 18.0
    event_kinds = ("press",)  # per tool (`Task.emit`)

    def __init__(self, n_presses: int = 3, arm: int | None = None):
        if n_presses < 1:
            raise ValueError(f"n_presses must be at least 1, got {n_presses}")
        self.n, self.fixed_arm = n_presses, arm
        self.depths: np.ndarray = np.zeros(n_presses)
        self.arm = 0
        self.done_presses = 0
        self.held = 0.0
        self.trace: list[tuple[float, float]] = []

    def objects_xml(self) -> str:
        hx, hy = FOAM_HALF[0] + BAND_MARGIN, FOAM_HALF[1] + BAND_MARGIN
        band = (f'<body name="depth_band" mocap="true" pos="{" ".join(f"{c:g}" for c in HIDDEN)}"><geom '
                'name="depth_band" '
                f'type="box" size="{hx:g} {hy:g} {TOLERANCE:g}" contype="0" conaffinity="0" mass="0" '
                f'rgba="0.15 0.35 0.95 1"/></body>')
        return soft_pad_xml("foam", FOAM_HALF, (-400, -30), "0.92 0.82 0.35 1") + band

    def tools(self) -> tuple[int, ...]:
        return (0, 1) if self.fixed_arm is None else (self.fixed_arm,)

    def state_names(self) -> list[str]:
        return ["target_depth", "depth", "hold_progress", "foam_force", *xyz("tip"), "presses_done"]

    def reset(self, view: TaskView, rng: np.random.Generator) -> None:
        self.arm = int(rng.integers(2)) if self.fixed_arm is None else self.fixed_arm
        port = view.port(self.arm)
        inward = -np.sign(port[0])
        centre = np.array([port[0] + inward * 0.015 + rng.uniform(-0.005, 0.005), port[1] + rng.uniform(-0.005, 0.005)])
        view.data.mocap_pos[view.model.body("foam").mocapid[0]] = [centre[0], centre[1], FOAM_HALF[2]]
        self.centre = np.array([centre[0], centre[1], 2 * FOAM_HALF[2]])  # the middle of the top face
        self.depths = rng.uniform(0.003, 0.008, self.n)
        self.done_presses = 0
        self.held = 0.0
        self.errors: list[float] = []
        self.peak_force = 0.0
        self.trace = []
        self._jaws = jaw_geoms(view.model, ("left", "right")[self.arm])
        self._foam = {view.model.geom("foam").id}
        self._force = 0.0
        self._band = view.model.body("depth_band").mocapid[0]
        self._pressed: tuple[float, np.ndarray] | None = None  # (time, where) of the last press that counted
        self._show(view)

    def _show(self, view: TaskView) -> None:
        """The depth band at the pending press's target depth (out of sight when none is)."""
        if self.done_presses < self.n:
            view.data.mocap_pos[self._band] = [*self.centre[:2], self.surface - self.depths[self.done_presses]]
        else:
            view.data.mocap_pos[self._band] = HIDDEN

    @property
    def surface(self) -> float:
        return float(self.centre[2])

    def depth(self, view: TaskView) -> float:
        return self.surface - float(view.tool_tip(self.arm)[2])

    def observe(self, view: TaskView) -> np.ndarray:
        k = min(self.done_presses, self.n - 1)
        return np.concatenate([[self.depths[k], self.depth(view), self.held / HOLD, self._force],
                               view.tool_tip(self.arm), [self.done_presses / self.n]])

    def update(self, view: TaskView) -> float:
        depth = self.depth(view)
        self._force = contact_force(view.model, view.data, self._jaws, self._foam)
        self.peak_force = max(self.peak_force, self._force)
        self.trace.append((view.time, depth))
        if self.done_presses >= self.n:
            return self.reward(depth=0.0, press=0.0)
        err = abs(depth - self.depths[self.done_presses])
        pressed = False
        if err <= TOLERANCE:
            self.held += view.dt
            self.errors.append(err)
            if self.held >= HOLD - 1e-9:
                self.done_presses += 1
                self.emit("press", self.arm)
                self.held = 0.0
                pressed = True
                self._pressed = (view.time, view.tool_tip(self.arm))
                self._show(view)
        else:
            self.held = 0.0
        return self.reward(depth=-err / 0.005, press=float(pressed))

    def done(self, view: TaskView) -> bool:
        return self.done_presses >= self.n

    def visual_markers(self, view: TaskView) -> list[Marker]:
        t, arm = view.time, self.arm
        tip = view.tool_tip(arm)
        on_top = [tip[0], tip[1], self.surface + 0.0005]
        out = [*markers.tool_tip_ring(arm, True, t)]
        if self.done_presses < self.n:
            out += markers.outlined_disc(on_top, 0.006 + 0.0015 * markers.pulse(t), markers.tool_rgba(arm))
            if self.held > 0:
                grown = 0.0015 + 0.0045 * min(1.0, self.held / HOLD)
                out.append(markers.disc(np.add(on_top, [0.0, 0.0, 0.0006]), grown, (*markers.DONE_RGB, 1.0),
                                        emission=1.0))
        if (last := getattr(self, "_pressed", None)) is not None:
            p = last[1]
            out += flash([p[0], p[1], self.surface + 0.0005], t - last[0], radius=0.008)
        return out

    def guidance(self, view: TaskView) -> str:
        done = just_done(view, getattr(self, "_pressed", None), f"press {self.done_presses} of {self.n} held!")
        if self.done_presses >= self.n:
            return f"{done}all {self.n} presses held"
        target = self.depths[self.done_presses]
        return (f"{done}press {self.done_presses + 1} of {self.n} with {tool_words(self.arm)}: "
                f"{1e3 * max(0.0, self.depth(view)):.1f} mm deep, to {1e3 * target:.1f} +- {1e3 * TOLERANCE:.0f} mm "
                f"(the blue band), held {self.held:.1f} of {HOLD:.0f} s")

    def success(self, view: TaskView) -> bool:
        return self.done(view)

    def metrics(self, view: TaskView) -> dict[str, float]:
        return {
            "presses_done": float(self.done_presses),
            "peak_force_N": self.peak_force,
            "hold_depth_rmse_m": float(np.sqrt(np.mean(np.square(self.errors)))) if self.errors else 0.0,
        }
