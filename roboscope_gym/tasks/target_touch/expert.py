"""The TargetTouch expert: down a funnel over the active target to 0.8 mm above it."""

from __future__ import annotations

import numpy as np

from roboscope_gym.tasks.base import TaskView
from roboscope_gym.tasks.expert import goto_velocity, tip_command


class TargetTouchExpert:
    """Down a funnel over the active target to 0.8 mm above it: a touch without pressing.

    The action is a continuous function of what the state observation holds (the tips, the active
    target and the tools' fixed start), with no phase kept between steps: the tip's goal is over the
    target at a height that grows with the horizontal error, ``CLEARANCE + FUNNEL * error``, capped at
    `HOVER` (15 mm). A tip off the target is held above the floor in proportion to how far off it is,
    and comes down as it closes in. (Before the funnel, the goal switched between 15 mm and 1.5 mm at a 2 mm
    horizontal error: a step a policy cloned from the state blurs, coming down off the target.)

    The gain (6 per second, toward the goal, at most `v_max`) and the clearance (0.8 mm; the target
    lies 0.5 mm over the floor, the touch radius is 3 mm) were 3 and 1.5 mm: a policy cloned from the
    expert stalled just outside the radius, where a millimetre's error asked for a command of 0.1,
    about the policy's own error there; at twice the gain it asks for twice that, and the lower
    goal leaves more of the radius to a policy that stops short (policies/README.md)."""

    HOVER, CLEARANCE, FUNNEL = 0.015, 0.0008, 1.0

    def __init__(self, gain: float = 6.0, v_max: float = 0.025):
        self.gain, self.v_max = gain, v_max

    def reset(self, view: TaskView, task) -> None:
        self._park = [view.tool_tip(0), view.tool_tip(1)]  # where each tool waits for its turn (the reset pose)

    def height(self, error_xy: float) -> float:
        """The goal's height above the target (m) at a horizontal tip error `error_xy` (m)."""
        return min(self.HOVER, self.CLEARANCE + self.FUNNEL * error_xy)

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
        goal = target + np.array([0.0, 0.0, self.height(float(np.linalg.norm(tip[:2] - target[:2])))])
        v = goto_velocity(tip, goal, self.gain, self.v_max)
        a[5 * arm : 5 * arm + 3] = tip_command(view, arm, v)
        return a
