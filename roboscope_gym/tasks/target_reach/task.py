"""Reach: one target point in the left tool's reachable space, in free space, drawn as TargetTouch
draws its targets (`target_touch.task.sample_in_cone`, 2 to 8 cm above the floor, within 30
degrees of the port's vertical); goal-conditioned (``RoboScope/TargetTouchGoal``,
`envs.goal.RoboScopeGoalEnv`): achieved goal = the tip, desired goal = the target, a vectorised
`compute_reward` (HER-ready).

- Reward (``info["reward_terms"]``): ``reward_type="sparse"`` (the default): ``reached`` = -1 until
  within `success_radius` (3 mm), 0 there; ``"dense"``: ``distance`` = -distance / 5 cm.
- `success_radius` is the curriculum knob (success, termination and the sparse reward follow it;
  the default 3 mm is the task's).
- Success: the tip within `success_radius` of the target; the episode ends there or at the 10 s
  cut-off.
- Markers (`visual_markers`, drawn, never touched): the target in a pulsing ring of the left tool's
  colour (blue) with a thin line down to a small disc on the floor (how high it stands above the floor: the depth
  cue the shadow gives the tool), the left tool's tip in blue; a green flash when it is reached.
"""

from __future__ import annotations

import math

import numpy as np

from roboscope_gym.model import markers
from roboscope_gym.model.markers import Marker
from roboscope_gym.tasks.base import Task, TaskView, flash, tool_words, xyz
from roboscope_gym.tasks.target_touch.task import TOUCH_RADIUS, sample_in_cone


class TargetReach(Task):
    name = "target_reach"
    description = "Bring the left tool tip to the target point."
    cutoff_time = 10.0

    REWARD_TYPES = ("sparse", "dense")

    def __init__(self, reward_type: str = "sparse", success_radius: float = TOUCH_RADIUS):
        if reward_type not in self.REWARD_TYPES:
            raise ValueError(f"reward_type must be one of {list(self.REWARD_TYPES)}, got {reward_type!r}")
        if not (isinstance(success_radius, int | float) and 0.0005 <= success_radius <= 0.05):
            raise ValueError(f"success_radius must be 0.0005 to 0.05 m, got {success_radius!r}")
        self.reward_type, self.success_radius = reward_type, float(success_radius)
        #: |reward| of a step (reward_mode="normalised" divides by it), set rather than measured: the sparse reward is
        #: -1 or 0, the dense one -1 at 5 cm (targets start 2-8 cm below the port, the tip nearby)
        self.reward_scale = 1.0
        self.goal = np.zeros(3)

    def objects_xml(self) -> str:
        return ('<body name="goal" mocap="true" pos="0 0 -1"><geom name="goal" type="sphere" '
                f'size="{self.success_radius:g}" '
                'contype="0" conaffinity="0" rgba="0.1 0.9 0.2 0.6"/></body>')

    def tools(self) -> tuple[int, ...]:
        return (0,)

    def state_names(self) -> list[str]:
        return xyz("left_tip")

    def reset(self, view: TaskView, rng: np.random.Generator) -> None:
        # deep enough that the flange does not swing into the other arm (at 4 cm depth it moves 6 x the tip)
        self.goal = sample_in_cone(rng, view.cfg.box, view.port(0), (0.02, 0.08), tilt=math.radians(30.0))
        view.data.mocap_pos[view.model.body("goal").mocapid[0]] = self.goal

    def observe(self, view: TaskView) -> np.ndarray:
        return view.tool_tip(0)

    def update(self, view: TaskView) -> float:
        r = float(self.compute_reward(view.tool_tip(0), self.goal, None))
        return self.reward(**{"reached" if self.reward_type == "sparse" else "distance": r})

    def compute_reward(self, achieved: np.ndarray, desired: np.ndarray, info) -> np.ndarray:
        """The reward for achieved / desired goals (any leading batch shape), as `update` gives it:
        HER recomputes rewards for relabelled goals with this."""
        d = np.linalg.norm(np.asarray(achieved) - np.asarray(desired), axis=-1)
        if self.reward_type == "dense":
            return (-d / 0.05).astype(np.float32)
        # a NaN distance is a miss: d > r would call it a success
        return -(~(d <= self.success_radius)).astype(np.float32)

    def success(self, view: TaskView) -> bool:
        return float(np.linalg.norm(view.tool_tip(0) - self.goal)) <= self.success_radius

    def visual_markers(self, view: TaskView) -> list[Marker]:
        t = view.time
        g = self.goal
        out = [markers.ring(g, 0.006 + 0.002 * markers.pulse(t), markers.tool_rgba(0), width=0.0010, emission=0.9),
               markers.line([g[0], g[1], g[2] - self.success_radius], [g[0], g[1], 0.0005], markers.tool_rgba(0),
                            width=0.0004, emission=0.5),
               markers.disc([g[0], g[1], 0.0004], 0.003, markers.tool_rgba(0), emission=0.5),
               *markers.tool_tip_ring(0, True, t)]
        if self.success(view):
            out += flash(g, 0.0)
        return out

    def guidance(self, view: TaskView) -> str:
        if self.success(view):
            return "target reached!"
        d = float(np.linalg.norm(view.tool_tip(0) - self.goal))
        return f"bring {tool_words(0)} tip into the ringed sphere: {1e3 * d:.0f} mm to go"

    def metrics(self, view: TaskView) -> dict[str, float]:
        return {"distance_m": float(np.linalg.norm(view.tool_tip(0) - self.goal))}
