"""The TrajectoryTracking expert: the target's velocity fed forward, plus a P-law on the tip error."""

from __future__ import annotations

import numpy as np

from roboscope_gym.tasks.base import TaskView
from roboscope_gym.tasks.expert import goto_velocity, tip_command


class TrajectoryTrackingExpert:
    """Feed-forward of the target's velocity plus a P-law on the tip error."""

    def __init__(self, gain: float = 3.0):
        self.gain = gain

    def reset(self, view: TaskView, task) -> None:
        pass

    def __call__(self, view: TaskView, task, obs=None) -> np.ndarray:
        t = task
        a = np.zeros(10)
        # the target this step's end is scored against
        ahead = t.targets[min(t.k, len(t.targets) - 1)]
        v = goto_velocity(view.tool_tip(t.arm), ahead, self.gain, 0.03, feedforward=t.target_velocity())
        a[5 * t.arm : 5 * t.arm + 3] = tip_command(view, t.arm, v)
        return a
