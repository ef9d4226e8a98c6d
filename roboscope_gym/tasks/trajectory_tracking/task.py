"""The paper's trajectory tests as a task: one tool tip follows a moving target along a truncated
cone or pyramid (`roboscope_gym.trajectories`).

- Reset: shape (cone or pyramid), centre jittered +-10 mm in x and y, which tool (left or right).
  The target first travels in a straight line from the tip's home to the path start, then along
  the path, at the path speed.
- environment_state (10): target position (3, m), tool-tip position (3, m), target velocity (3,
  m/s), fraction of the path done (1).
- Reward (`reward_type`), error = |tip - target| each step:
  ``"dense"`` (the default): ``distance`` = 1 - error / `DISTANCE_SCALE` (2 cm; linear, so it still
  points back at 6 cm, where it is -2) plus ``precision`` = exp(-error / `SUCCESS_RMSE`) (1 on the
  target, 0.37 at the success threshold); ``"tanh"``: ``tracking`` = 1 - tanh(error / 5 mm), the
  reward of -v0 (about 1e-10 at 6 cm: a learner far from the target gets no signal).
- Success: at the end of the path, tracking RMSE over the path (the approach excluded) below
  `SUCCESS_RMSE` (1.5 mm). The episode terminates when the target reaches the path's end.
- Markers (drawn, never touched: no contact, so no physics): the target is a translucent cyan
  sphere (`MARKER_RADIUS`) at the current target, and the episode's path is drawn faintly, thin
  and muted (one mocap body per shape, its straight pieces as thin boxes; the other shape's body
  waits out of sight). The path is opaque: transparent lines cost the 240 x 320 endoscope frame
  about twice as much rendering time.
  `visual_markers` adds, drawn at render time: a ring of the tool's colour (left blue, right
  yellow) round the target, the tool's tip in that colour, and a line from the tip to the target,
  green while the tip is within `SUCCESS_RMSE` of it, the tool's colour beyond.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from roboscope_gym.model import markers
from roboscope_gym.model.markers import Marker
from roboscope_gym.tasks.base import Task, TaskView, tool_words, xyz
from roboscope_gym.trajectories import PathSpec, trajectory

SUCCESS_RMSE = 0.0015  # m
DISTANCE_SCALE = 0.02  # m: the dense reward's distance term is 0 this far from the target
REWARD_TYPES = ("dense", "tanh")
PATH_SPEED = 0.015  # m/s
LEFT_CENTRE = np.array([-0.03, 0.0, 0.04])
SHAPES = ("cone", "pyramid")
MARKER_RADIUS = 0.003  # m: the target sphere
PATH_RADIUS = 0.0008  # m: the path's lines (a pixel or two wide in a 240 x 320 endoscope image)
#: where a marker waits while it is not shown (under the box floor)
HIDDEN = np.array([0.0, 0.0, -1.0])


def path_lines(spec: PathSpec, segments: int = 16) -> list[tuple[np.ndarray, np.ndarray]]:
    """The path of `spec` around the origin as straight pieces (m): each outline (a `segments`-gon
    for the cone, the square for the pyramid) and the edge between them (`trajectories` goes round
    the bottom from (+bottom, 0, 0), up that edge, round the top and back down)."""
    loops = []
    for half, z in ((spec.bottom, 0.0), (spec.top, spec.height)):
        if spec.shape == "cone":
            a = np.linspace(0.0, 2 * math.pi, segments + 1)
            xy = np.column_stack([np.cos(a), np.sin(a)])
        else:
            xy = np.array([[1, 0], [1, 1], [-1, 1], [-1, -1], [1, -1], [1, 0]], float)
        loops.append(np.column_stack([half * xy, np.full(len(xy), z)]))
    lines = [(p, q) for loop in loops for p, q in itertools.pairwise(loop)]
    return [*lines, (loops[0][0], loops[1][0])]


def _xyz(p) -> str:
    return " ".join(f"{float(c):.6g}" for c in p)


def path_marker_xml(shape: str) -> str:
    """A mocap body drawing the path of `shape` (thin boxes along `path_lines`: a capsule costs Mesa
    about 30 us a frame, a box next to nothing) around its position:
    the episode's centre when shown, `HIDDEN` otherwise."""
    geoms = "".join(
        f'<geom type="box" size="{PATH_RADIUS} {PATH_RADIUS}" fromto="{_xyz(p)} {_xyz(q)}" contype="0" conaffinity="0" '
        f'mass="0" rgba="0.12 0.3 0.36 1"/>'
        for p, q in path_lines(PathSpec(shape))
    )
    return f'<body name="path_{shape}" mocap="true" pos="{_xyz(HIDDEN)}">{geoms}</body>'


class TrajectoryTracking(Task):
    name = "trajectory_tracking"
    description = "Follow the moving target with the tool tip along the truncated cone or pyramid."
    cutoff_time = 60.0
    #: |reward| of a step, 99th percentile over the expert's and a random policy's steps (3.663, rounded up;
    #: scripts/reward_scales.py): what reward_mode="normalised" divides by
    reward_scale = 3.7

    def __init__(self, shape: str | None = None, arm: int | None = None, speed: float = PATH_SPEED,
                 reward_type: str = "dense"):
        if shape is not None and shape not in SHAPES:
            raise ValueError(f"shape must be one of {list(SHAPES)} or None (random per episode), got {shape!r}")
        if arm not in (None, 0, 1):
            raise ValueError(f"arm must be 0 (left), 1 (right) or None (random per episode), got {arm!r}")
        if reward_type not in REWARD_TYPES:
            raise ValueError(f"reward_type must be one of {list(REWARD_TYPES)}, got {reward_type!r}")
        if not (isinstance(speed, int | float) and 0 < speed <= 0.05):
            raise ValueError(f"speed (the path speed, m/s) must be in (0, 0.05], got {speed!r}")
        self.fixed_shape, self.fixed_arm, self.path_speed = shape, arm, float(speed)
        self.reward_type = reward_type
        self.targets = np.zeros((1, 3))
        self.begin = 0
        self.arm = 0
        self.k = 0
        self.dt = 0.0  # s per env step: the view's, taken at reset
        self.errors: list[float] = []

    def objects_xml(self) -> str:
        target = (f'<body name="target" mocap="true" pos="{_xyz(HIDDEN)}"><geom name="target" type="sphere" '
                  f'size="{MARKER_RADIUS}" contype="0" conaffinity="0" mass="0" rgba="0.2 0.85 1 0.7"/></body>')
        shapes = SHAPES if self.fixed_shape is None else (self.fixed_shape,)
        return target + "".join(path_marker_xml(s) for s in shapes)

    def tools(self) -> tuple[int, ...]:
        return (0, 1) if self.fixed_arm is None else (self.fixed_arm,)

    def state_names(self) -> list[str]:
        return xyz("target") + xyz("tip") + xyz("target_velocity") + ["path_done"]

    def reset(self, view: TaskView, rng: np.random.Generator) -> None:
        shape = self.fixed_shape or SHAPES[int(rng.integers(2))]
        self.arm = int(rng.integers(2)) if self.fixed_arm is None else self.fixed_arm
        centre = LEFT_CENTRE * np.array([1.0 if self.arm == 0 else -1.0, 1.0, 1.0])
        centre = centre + np.array([rng.uniform(-0.01, 0.01), rng.uniform(-0.01, 0.01), 0.0])
        self.spec = PathSpec(shape, speed=self.path_speed)
        self.dt = view.dt
        self.targets, self.begin = trajectory(self.spec, centre, view.dt, start=view.tool_tip(self.arm))
        self.k = 0
        self.errors = []
        m, d = view.model, view.data
        self._target_mocap = m.body("target").mocapid[0]
        for s in (SHAPES if self.fixed_shape is None else (shape,)):
            d.mocap_pos[m.body(f"path_{s}").mocapid[0]] = centre if s == shape else HIDDEN
        self._show(view)

    def _show(self, view: TaskView) -> None:
        """The target marker where `observe` reports the target."""
        view.data.mocap_pos[self._target_mocap] = self.target

    @property
    def target(self) -> np.ndarray:
        return self.targets[min(self.k, len(self.targets) - 1)]

    def target_velocity(self) -> np.ndarray:
        k = min(self.k, len(self.targets) - 2)
        return (self.targets[k + 1] - self.targets[k]) / self.dt

    def observe(self, view: TaskView) -> np.ndarray:
        progress = max(0.0, (self.k - self.begin) / max(1, len(self.targets) - 1 - self.begin))
        return np.concatenate([self.target, view.tool_tip(self.arm), self.target_velocity(), [progress]])

    def update(self, view: TaskView) -> float:
        err = float(np.linalg.norm(view.tool_tip(self.arm) - self.target))
        if self.k >= self.begin:
            self.errors.append(err)
        self.k += 1
        self._show(view)
        if self.reward_type == "tanh":
            return self.reward(tracking=1.0 - math.tanh(err / 0.005))
        return self.reward(distance=1.0 - err / DISTANCE_SCALE, precision=math.exp(-err / SUCCESS_RMSE))

    def visual_markers(self, view: TaskView) -> list[Marker]:
        t, arm = view.time, self.arm
        tip = view.tool_tip(arm)
        err = float(np.linalg.norm(tip - self.target))
        near = err <= SUCCESS_RMSE
        out = [markers.ring(self.target, 0.0055 + 0.0015 * markers.pulse(t), markers.tool_rgba(arm), width=0.0009,
                            emission=0.9),
               *markers.tool_tip_ring(arm, True, t)]
        if err > MARKER_RADIUS:
            out.append(markers.line(tip, self.target, (*markers.DONE_RGB, 1.0) if near else markers.tool_rgba(arm),
                                    width=0.0003, emission=0.6))
        return out

    def guidance(self, view: TaskView) -> str:
        err = float(np.linalg.norm(view.tool_tip(self.arm) - self.target))
        if self.k >= len(self.targets):
            return f"path done: tracking RMSE {1e3 * self.rmse():.1f} mm (pass below {1e3 * SUCCESS_RMSE:.1f} mm)"
        phase = "go to the path's start" if self.k < self.begin else "follow the sphere along the path"
        return (f"{phase} with {tool_words(self.arm)}: {1e3 * err:.1f} mm off"
                + ("  (on target)" if err <= SUCCESS_RMSE else ""))

    def rmse(self) -> float:
        return float(np.sqrt(np.mean(np.square(self.errors)))) if self.errors else float("nan")

    def done(self, view: TaskView) -> bool:
        return self.k >= len(self.targets)

    def success(self, view: TaskView) -> bool:
        return self.done(view) and self.rmse() < SUCCESS_RMSE

    def metrics(self, view: TaskView) -> dict[str, float]:
        return {
            "tracking_rmse_m": self.rmse() if self.errors else 0.0,
            "tracking_max_m": max(self.errors) if self.errors else 0.0,
            "path_done": float(max(0.0, (self.k - self.begin) / max(1, len(self.targets) - self.begin))),
        }
