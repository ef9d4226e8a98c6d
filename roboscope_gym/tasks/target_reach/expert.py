"""The reach expert: a P-law on the tip toward the goal, at most 3 cm/s."""

from __future__ import annotations

import numpy as np

from roboscope_gym.tasks.base import TaskView
from roboscope_gym.tasks.expert import goto_velocity, tip_command


class TargetReachExpert:
    def __init__(self, gain: float = 3.0, v_max: float = 0.03):
        self.gain, self.v_max = gain, v_max

    def reset(self, view: TaskView, task) -> None:
        pass

    def __call__(self, view: TaskView, task, obs=None) -> np.ndarray:
        a = np.zeros(10)
        v = goto_velocity(view.tool_tip(0), task.goal, self.gain, self.v_max)
        a[0:3] = tip_command(view, 0, v)
        return a
