"""The TargetTouch expert: over the active target at 15 mm, then down to 1.5 mm above it."""

from __future__ import annotations

import numpy as np

from roboscope_gym.tasks.base import TaskView
from roboscope_gym.tasks.expert import goto_velocity, tip_command


class TargetTouchExpert:
    """Over the active target at 15 mm, then down to 1.5 mm above it: a touch without pressing.

    The action is a function of what the state observation holds (the tips, the active target and
    the tools' fixed start): the tip descends while it is within `DESCEND_XY` (2 mm) of the target
    horizontally and goes to the hover point otherwise, with no phase kept between steps, so that
    a policy cloned from the state can tell from its input what the expert would do."""

    HOVER, CLEARANCE, DESCEND_XY = 0.015, 0.0015, 0.002

    def __init__(self, gain: float = 3.0, v_max: float = 0.025):
        self.gain, self.v_max = gain, v_max

    def reset(self, view: TaskView, task) -> None:
        self._park = [view.tool_tip(0), view.tool_tip(1)]  # where each tool waits for its turn (the reset pose)

    def __call__(self, view: TaskView, task, obs=None) -> np.ndarray:
        t = task
        a = np.zeros(10)
        if t.active >= t.n:
            return a
        arm = t.arm_of(t.active)
        other = 1 - arm
        v = goto_velocity(view.tool_tip(other), self._park[other], self.gain, self.v_max)
        a[5 * other : 5 * other + 3] = tip_command(view, other, v)
        if np.linalg.norm(view.tool_tip(other) - self._park[other]) > 0.005:
            return a  # the other tool gets out of the way first
        target = t.targets[t.active]
        tip = view.tool_tip(arm)
        over = np.linalg.norm(tip[:2] - target[:2]) < self.DESCEND_XY
        goal = target + np.array([0.0, 0.0, self.CLEARANCE if over else self.HOVER])
        v = goto_velocity(tip, goal, self.gain, self.v_max)
        a[5 * arm : 5 * arm + 3] = tip_command(view, arm, v)
        return a
