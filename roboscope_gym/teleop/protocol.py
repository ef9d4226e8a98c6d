"""What the teleoperation loop and the recorder need of an environment: `TeleopEnv`.

`RoboScopeEnv` (unwrapped) is one; a remote console or the real-robot backend drives the same
methods. The loop runs a step as `begin_step`, `ticks_per_step` calls of `control_tick` (one per
control period, in real time) and `end_step`, and renders the cameras when it has time.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from roboscope_gym.config import RoboScopeConfig
from roboscope_gym.safety import SafetyEvent
from roboscope_gym.tasks.base import Task


@runtime_checkable
class TeleopEnv(Protocol):
    cfg: RoboScopeConfig  # rates (cfg.control), command scales, the watchdog's timeout (cfg.teleop)
    dt: float  # s per environment step
    ticks_per_step: int
    cameras: tuple[str, ...]
    image_size: tuple[int, int]
    task: str  # the task's registry name
    exercise: Task
    events: list[SafetyEvent]  # this step's safety events
    elapsed: float  # s since reset

    @property
    def task_description(self) -> str: ...

    @property
    def max_episode_steps(self) -> int: ...

    @property
    def ticks(self) -> int:
        """Control ticks since the episode's reset."""

    @property
    def task_event_kinds(self) -> tuple[str, ...]:
        """The kinds of task event (``info["task_events"]``) this env's task reports."""

    @property
    def safety_rules(self) -> tuple[str, ...]:
        """Every rule name this env's events can carry, in a fixed order."""

    @property
    def speeds(self) -> tuple[float, float]: ...

    def set_speed(self, speed, arm: int | None = None) -> tuple[float, float]: ...

    def step_speed(self, steps: tuple[int, int]) -> tuple[float, float]: ...

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]: ...

    def tool_tip(self, arm: int) -> np.ndarray: ...

    def tool_axis(self, arm: int) -> np.ndarray: ...

    def tool_forces(self) -> np.ndarray: ...

    def begin_step(self, events: Sequence[SafetyEvent] = ()) -> None: ...

    def control_tick(self, action: np.ndarray, speed=None, stop: bool = False) -> str: ...

    def note(self, event: SafetyEvent) -> None: ...

    def end_step(self, unstable: str = "", render: bool = True) -> tuple: ...

    def observation(self, render: bool = True) -> dict: ...

    def environment_state(self) -> np.ndarray: ...

    def scene_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...

    def render_scene(self, state: tuple[np.ndarray, np.ndarray, np.ndarray]) -> dict[str, np.ndarray]: ...
