"""What a task's scripted expert is, and what every expert shares: turning a wanted tip motion
into the shared command.

An expert (an oracle) reads the task's ground truth (its public attributes) and the tools through
the task's `TaskView`, and acts only through the shared 10-number command, like any device or
policy: no teleporting, no state writes. It lives in its task's folder (``<task>/expert.py``),
named by the task's spec (`TaskSpec.expert`); `roboscope_gym.tasks.make_expert(name)` makes one.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from roboscope_gym.rcm.action import tip_basis
from roboscope_gym.tasks.base import Task, TaskView


class Expert(Protocol):
    """Called as ``expert(view, task, obs)`` after ``expert.reset(view, task)`` (each episode);
    returns the 10-number action."""

    def reset(self, view: TaskView, task: Task) -> None: ...

    def __call__(self, view: TaskView, task: Task, obs=None) -> np.ndarray: ...


def tip_command(view: TaskView, arm: int, velocity: np.ndarray, keep_direction: bool = False) -> np.ndarray:
    """The (in, right, up) command in [-1, 1] that asks tool `arm` for tip `velocity` (world, m/s),
    given the command scales at the tool's speed setting (lateral rates are capped by the pivot
    rate). A velocity beyond what the command can ask is clipped per element, or, with
    `keep_direction`, scaled down as a whole so that its largest element is 1 (the same direction,
    at the fastest rate the command allows in that direction)."""
    v = view.tip_target(arm) - view.port(arm)
    depth = float(np.linalg.norm(v))
    B = tip_basis(v / depth)
    s = view.cfg.command
    speed = view.speed(arm)
    along = s.linear * speed
    lateral = min(s.linear, s.pivot_rate * depth) * speed
    c = B.T @ np.asarray(velocity, dtype=float) / np.array([along, lateral, lateral])
    if keep_direction:
        top = float(np.max(np.abs(c)))
        return c / top if top > 1.0 else c
    return np.clip(c, -1.0, 1.0)


def goto_velocity(tip: np.ndarray, goal: np.ndarray, gain: float, v_max: float, feedforward=None) -> np.ndarray:
    """P-law tip velocity toward `goal` (m/s), at most `v_max`."""
    v = gain * (np.asarray(goal) - np.asarray(tip))
    if feedforward is not None:
        v = v + feedforward
    n = float(np.linalg.norm(v))
    return v if n <= v_max else v * (v_max / n)
