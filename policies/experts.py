"""Scripted experts (oracles), one per task. They read the task's ground truth but act only
through the shared 10-number command, like any device or policy: no teleporting, no state writes.

`make_expert(task_name)` gives the expert for a task; an expert is called as ``expert(env, obs)``
after ``expert.reset(env)`` and returns the action.
"""

from __future__ import annotations

import numpy as np

from policies.common import goto_velocity, tip_command


class TrajectoryTrackingExpert:
    """Feed-forward of the target's velocity plus a P-law on the tip error."""

    def __init__(self, gain: float = 3.0):
        self.gain = gain

    def reset(self, env) -> None:
        pass

    def __call__(self, env, obs=None) -> np.ndarray:
        t = env.task
        a = np.zeros(10)
        # the target this step's end is scored against
        ahead = t.targets[min(t.k, len(t.targets) - 1)]
        v = goto_velocity(env.tool_tip(t.arm), ahead, self.gain, 0.03, feedforward=t.target_velocity())
        a[5 * t.arm : 5 * t.arm + 3] = tip_command(env, t.arm, v)
        return a


class TargetTouchExpert:
    """Over the active target at 15 mm, then down to 1.5 mm above it: a touch without pressing."""

    HOVER, CLEARANCE = 0.015, 0.0015

    def __init__(self, gain: float = 3.0, v_max: float = 0.025):
        self.gain, self.v_max = gain, v_max
        self._descending = -1

    def reset(self, env) -> None:
        self._descending = -1
        self._park = [env.tool_tip(0), env.tool_tip(1)]  # where each tool waits for its turn

    def __call__(self, env, obs=None) -> np.ndarray:
        t = env.task
        a = np.zeros(10)
        if t.active >= t.n:
            return a
        arm = t.arm_of(t.active)
        other = 1 - arm
        v = goto_velocity(env.tool_tip(other), self._park[other], self.gain, self.v_max)
        a[5 * other : 5 * other + 3] = tip_command(env, other, v)
        target = t.targets[t.active]
        tip = env.tool_tip(arm)
        above = target + np.array([0.0, 0.0, self.HOVER])
        if self._descending != t.active and np.linalg.norm(tip - above) < 0.002:
            self._descending = t.active
        goal = target + np.array([0.0, 0.0, self.CLEARANCE]) if self._descending == t.active else above
        v = goto_velocity(tip, goal, self.gain, self.v_max)
        a[5 * arm : 5 * arm + 3] = tip_command(env, arm, v)
        return a


class TargetReachExpert:
    def __init__(self, gain: float = 3.0, v_max: float = 0.03):
        self.gain, self.v_max = gain, v_max

    def reset(self, env) -> None:
        pass

    def __call__(self, env, obs=None) -> np.ndarray:
        a = np.zeros(10)
        v = goto_velocity(env.tool_tip(0), env.task.goal, self.gain, self.v_max)
        a[0:3] = tip_command(env, 0, v)
        return a


class TissuePressExpert:
    """Over the foam's centre, then to each target depth in turn, and hold."""

    def __init__(self, gain: float = 4.0, v_max: float = 0.02):
        self.gain, self.v_max = gain, v_max

    def reset(self, env) -> None:
        pass

    def __call__(self, env, obs=None) -> np.ndarray:
        t = env.task
        a = np.zeros(10)
        tip = env.tool_tip(t.arm)
        if t.done_presses >= t.n:
            goal = t.centre + np.array([0.0, 0.0, 0.01])
        elif np.linalg.norm((tip - t.centre)[:2]) > 0.002 and tip[2] > t.surface:
            goal = t.centre + np.array([0.0, 0.0, 0.005])  # over the centre first
        else:
            goal = t.centre - np.array([0.0, 0.0, t.depths[t.done_presses]])
        v = goto_velocity(tip, goal, self.gain, self.v_max)
        a[5 * t.arm : 5 * t.arm + 3] = tip_command(env, t.arm, v)
        return a


class PatternTraceExpert:
    """Down onto the circle's line at its +x point, 0.5 mm into the gauze, then round at 8 mm/s."""

    DEPTH, SPEED = 0.0005, 0.008

    def __init__(self, gain: float = 3.0):
        self.gain = gain

    def reset(self, env) -> None:
        self.angle = 0.0
        self.phase = "approach"

    def __call__(self, env, obs=None) -> np.ndarray:
        from tasks.pattern_trace import RADIUS

        t = env.task
        a = np.zeros(10)
        tip = env.tool_tip(t.arm)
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
            self.angle += w * env.dt
            goal = t.centre + np.array([RADIUS * np.cos(self.angle), RADIUS * np.sin(self.angle), -self.DEPTH])
            ff = self.SPEED * np.array([-np.sin(self.angle), np.cos(self.angle), 0.0])
        v = goto_velocity(tip, goal, self.gain, 0.02, feedforward=ff)
        a[5 * t.arm : 5 * t.arm + 3] = tip_command(env, t.arm, v)
        return a


EXPERTS = {
    "pattern_trace": PatternTraceExpert,
    "tissue_press": TissuePressExpert,
    "trajectory_tracking": TrajectoryTrackingExpert,
    "target_touch": TargetTouchExpert,
    "target_reach": TargetReachExpert,
}


def make_expert(task: str):
    try:
        return EXPERTS[task]()
    except KeyError:
        raise ValueError(f"no scripted expert for task {task!r}; experts exist for {sorted(EXPERTS)}") from None
