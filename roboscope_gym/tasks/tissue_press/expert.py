"""The TissuePress expert: over the foam's centre, then to each target depth in turn, and hold."""

from __future__ import annotations

import numpy as np

from roboscope_gym.tasks.base import TaskView
from roboscope_gym.tasks.expert import goto_velocity, tip_command


class TissuePressExpert:
    """Over the foam's centre, then to each target depth in turn, and hold."""

    def __init__(self, gain: float = 4.0, v_max: float = 0.02):
        self.gain, self.v_max = gain, v_max

    def reset(self, view: TaskView, task) -> None:
        pass

    def __call__(self, view: TaskView, task, obs=None) -> np.ndarray:
        t = task
        a = np.zeros(10)
        tip = view.tool_tip(t.arm)
        if t.done_presses >= t.n:
            goal = t.centre + np.array([0.0, 0.0, 0.01])
        elif np.linalg.norm((tip - t.centre)[:2]) > 0.002 and tip[2] > t.surface:
            goal = t.centre + np.array([0.0, 0.0, 0.005])  # over the centre first
        else:
            goal = t.centre - np.array([0.0, 0.0, t.depths[t.done_presses]])
        v = goto_velocity(tip, goal, self.gain, self.v_max)
        a[5 * t.arm : 5 * t.arm + 3] = tip_command(view, t.arm, v)
        return a
