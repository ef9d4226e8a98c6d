"""What a training task is: its objects, reset randomisation, observation, reward, success, metrics.

A task never touches the environment's internals beyond the read-only views of `TaskView` and the
MuJoCo model and data (for its own objects). Adding a task means adding a module here and a line
in `tasks/__init__.py`; the environment base does not change.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, ClassVar

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from roboscope_gym.envs.base import RoboScopeEnv


class Task(ABC):
    #: registry name (``RoboScope/<Id>-v0`` is registered for each)
    name: ClassVar[str]
    gym_id: ClassVar[str]
    #: the instruction given to a trainee or a language-conditioned policy
    description: ClassVar[str]
    #: FLS-style cut-off (s), where one exists; episodes are truncated there (the registered
    #: max_episode_steps is this at the default 25 Hz)
    cutoff_time: ClassVar[float]

    def objects_xml(self) -> str:
        """MJCF of the task's objects (world-body children); none by default."""
        return ""

    @abstractmethod
    def state_size(self) -> int:
        """Length of the task's `environment_state` vector."""

    @abstractmethod
    def reset(self, env: RoboScopeEnv, rng: np.random.Generator) -> None:
        """Randomise the episode (object poses, targets); the arms are at home already."""

    @abstractmethod
    def observe(self, env: RoboScopeEnv) -> np.ndarray:
        """The `environment_state` vector (float32)."""

    @abstractmethod
    def update(self, env: RoboScopeEnv) -> float:
        """Called once per environment step after the physics: update running metrics, return the reward."""

    @abstractmethod
    def success(self, env: RoboScopeEnv) -> bool: ...

    def done(self, env: RoboScopeEnv) -> bool:
        """The task has ended (success, or nothing more to do): the episode terminates."""
        return self.success(env)

    @abstractmethod
    def metrics(self, env: RoboScopeEnv) -> dict[str, float]:
        """The task's running metrics (SI units in the key names)."""


def soft_pad_xml(name: str, half: tuple[float, float, float], solref: tuple[float, float], rgba: str,
                 friction: str | None = None, children: str = "") -> str:
    """A soft pad on the box floor, placed by its mocap body at reset: one static box whose contact
    is a spring-damper set directly (MuJoCo's negative solref: stiffness N/m, damping N s/m), with
    the impedance (solimp "0 0.99 0.05") the tasks' force-depth figures were measured with. The
    gauze and the foam are this: a named simplification of cloth and foam, not deformable meshes."""
    hx, hy, hz = half
    fr = f'friction="{friction}" ' if friction else ""
    return (f'<body name="{name}" mocap="true" pos="0 0 {hz}"><geom name="{name}" type="box" size="{hx} {hy} {hz}" '
            f'solref="{solref[0]:g} {solref[1]:g}" solimp="0 0.99 0.05" {fr}rgba="{rgba}" class="static"/>'
            f'{children}</body>')
