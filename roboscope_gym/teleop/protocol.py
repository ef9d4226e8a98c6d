"""What the teleoperation loop and the recorder need of an environment: `TeleopEnv`.

`RoboScopeEnv` (unwrapped) is one. The loop drives the env's trainer runtime (``env.runtime``, a
`runtime.TrainerRuntime`) tick by tick in real time (`begin_step`, `ticks_per_step` calls of
`tick`), asks the env for the step's result (`step_result`: observation, reward, termination) and
renders the cameras when it has time; the recorder reads the task and the rates.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import mujoco
import numpy as np

from roboscope_gym.config import RoboScopeConfig
from roboscope_gym.runtime import TrainerRuntime
from roboscope_gym.tasks.base import Task


@runtime_checkable
class TeleopEnv(Protocol):
    runtime: TrainerRuntime  # the trainer the loop drives: ticks, speeds, events, the backend
    cfg: RoboScopeConfig  # rates (cfg.control), command scales, the watchdog's timeout (cfg.teleop)
    dt: float  # s per environment step
    ticks_per_step: int
    cameras: tuple[str, ...]
    image_size: tuple[int, int]
    task: Task  # the training task
    task_name: str  # its registry name

    @property
    def task_description(self) -> str: ...

    @property
    def max_episode_steps(self) -> int: ...

    @property
    def model(self) -> mujoco.MjModel: ...

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]: ...

    def step_result(self, render: bool = True) -> tuple: ...

    def observation(self, render: bool = True) -> dict: ...

    def environment_state(self) -> np.ndarray: ...

    def scene_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...

    def render_scene(self, state: tuple[np.ndarray, np.ndarray, np.ndarray]) -> dict[str, np.ndarray]: ...
