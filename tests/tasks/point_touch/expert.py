"""The PointTouch expert: over the point at 1 cm, then down onto it."""

from __future__ import annotations

import numpy as np

from roboscope_gym.tasks.base import TaskView
from roboscope_gym.tasks.expert import goto_velocity, tip_command


class PointTouchExpert:
    def reset(self, view: TaskView, task) -> None:
        pass

    def __call__(self, view: TaskView, task, obs=None) -> np.ndarray:
        tip = view.tool_tip(0)
        over = np.linalg.norm(tip[:2] - task.point[:2]) < 0.002
        goal = task.point + np.array([0.0, 0.0, 0.002 if over else 0.01])
        a = np.zeros(10)
        a[0:3] = tip_command(view, 0, goto_velocity(tip, goal, 3.0, 0.03))
        return a
