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


EXPERTS = {
    "trajectory_tracking": TrajectoryTrackingExpert,
}


def make_expert(task: str):
    try:
        return EXPERTS[task]()
    except KeyError:
        raise ValueError(f"no scripted expert for task {task!r}; experts exist for {sorted(EXPERTS)}") from None
