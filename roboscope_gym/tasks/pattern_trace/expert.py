"""The PatternTrace expert: down onto the circle's line, 0.5 mm into the gauze, then round at 8 mm/s."""

from __future__ import annotations

import numpy as np

from roboscope_gym.tasks.base import TaskView
from roboscope_gym.tasks.expert import goto_velocity, tip_command
from roboscope_gym.tasks.pattern_trace.task import RADIUS


class PatternTraceExpert:
    """Down onto the circle's line at its +x point, 0.5 mm into the gauze, then round at 8 mm/s."""

    DEPTH, SPEED = 0.0005, 0.008

    def __init__(self, gain: float = 3.0):
        self.gain = gain

    def reset(self, view: TaskView, task) -> None:
        self.angle = 0.0
        self.phase = "approach"

    def __call__(self, view: TaskView, task, obs=None) -> np.ndarray:
        t = task
        a = np.zeros(10)
        tip = view.tool_tip(t.arm)
        on_line = t.centre + RADIUS * np.array([np.cos(self.angle), np.sin(self.angle), 0.0])
        ff = None
        if self.phase == "approach":
            goal = on_line + np.array([0.0, 0.0, 0.004])
            if np.linalg.norm(tip - goal) < 0.001:
                self.phase = "descend"
        elif self.phase == "descend":
            goal = on_line - np.array([0.0, 0.0, self.DEPTH])
            if np.linalg.norm(tip - goal) < 0.0005:
                self.phase = "trace"
        if self.phase == "trace":
            w = self.SPEED / RADIUS
            self.angle += w * view.dt
            goal = t.centre + np.array([RADIUS * np.cos(self.angle), RADIUS * np.sin(self.angle), -self.DEPTH])
            ff = self.SPEED * np.array([-np.sin(self.angle), np.cos(self.angle), 0.0])
        v = goto_velocity(tip, goal, self.gain, 0.02, feedforward=ff)
        a[5 * t.arm : 5 * t.arm + 3] = tip_command(view, t.arm, v)
        return a
