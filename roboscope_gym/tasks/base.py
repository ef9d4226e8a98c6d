"""What a training task is: its objects, reset randomisation, observation, reward, success, metrics.

A task sees the environment only through `TaskView`: a narrow, read-only view of the tools (tips,
shaft axes, jaws, what the command asks of them), the clock and the box, plus the MuJoCo model and
data for the task's *own* objects (it places them at reset and reads their state). It never sees
the controller, the guard or the backend. The environment implements the view
(`roboscope_gym.envs.base.EnvView`); nothing here imports the environment, so the import graph
has no circle (envs -> tasks -> model, config).

A task is one folder of `roboscope_gym.tasks` (its `Task` here, its expert, its assessment hooks
and reference, registered by its `tasks.spec.TaskSpec`); the environment does not change.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from types import MappingProxyType
from typing import ClassVar, Protocol

import mujoco
import numpy as np

from roboscope_gym.config import RoboScopeConfig
from roboscope_gym.model import markers
from roboscope_gym.model.markers import Marker


class TaskView(Protocol):
    """What tasks and scripted experts may see of an environment (world = box frame; m, rad, s).

    Arrays returned are copies: writing to them changes nothing. `model` and `data` are MuJoCo's,
    for the task's own objects (mocap bodies, free joints) at reset and for reading contacts."""

    @property
    def model(self) -> mujoco.MjModel: ...

    @property
    def data(self) -> mujoco.MjData: ...

    @property
    def cfg(self) -> RoboScopeConfig:
        """The configuration the environment was built from (its box, tools, rates)."""

    @property
    def dt(self) -> float:
        """Seconds per environment step."""

    @property
    def time(self) -> float:
        """Seconds since the episode's reset."""

    @property
    def image_size(self) -> tuple[int, int]:
        """(height, width) of the camera images (px)."""

    def port(self, arm: int) -> np.ndarray:
        """Pivot of tool `arm` (0 left, 1 right): the centre of its port (m)."""

    def tool_tip(self, arm: int) -> np.ndarray:
        """Tool tip (the jaw tip, m) as simulated or measured."""

    def tool_axis(self, arm: int) -> np.ndarray:
        """Unit vector along the shaft, toward the tip."""

    def jaw_angle(self, arm: int) -> float:
        """Jaw opening (rad per jaw)."""

    def tip_target(self, arm: int) -> np.ndarray:
        """Where the command has put the tool's tip target (m): the experts' reference."""

    def roll_target(self, arm: int) -> float:
        """The tool's roll target about its shaft (rad)."""

    def speed(self, arm: int) -> float:
        """The tool's speed setting (the paper's speed keys and slider)."""


class Task(ABC):
    #: registry name (its spec's: `roboscope_gym.tasks.task_spec(name)` gives its Gymnasium id)
    name: ClassVar[str]
    #: the instruction given to a trainee or a language-conditioned policy
    description: ClassVar[str]
    #: FLS-style cut-off (s), where one exists; episodes made with `gym.make` are truncated there
    #: (the env's `max_episode_steps` is this times its step rate)
    cutoff_time: ClassVar[float]
    #: the kinds of task event this task reports (`emit`): what a recording stores per frame
    #: (``task_event.<kind>``, a count per tool) and the skill metrics count (the spec's `events`
    #: name the metric of each kind; a task with jaw grasps reports "grasp" and "grasp_fail", which
    #: the assessment counts per tool as grasp attempts and failed grasps)
    event_kinds: ClassVar[tuple[str, ...]] = ()
    #: the size of one step's reward (`reward_mode="normalised"` divides by it and clips to [-1, 1]):
    #: the 99th percentile of |reward| a step of the task's expert and of a uniformly random policy
    #: got (scripts/reward_scales.py measures it, docs/environments.md has the figures); None: the
    #: task has no measured scale and refuses the normalised reward
    reward_scale: float | None = None

    def emit(self, kind: str, arm: int) -> None:
        """Report a task event of `kind` (one of `event_kinds`) by tool `arm` (0 left, 1 right)
        in this step; `take_events` hands them over."""
        if kind not in self.event_kinds:
            raise ValueError(f"{type(self).__name__} has no task event {kind!r}; its kinds are "
                             f"{list(self.event_kinds)}")
        self.__dict__.setdefault("_pending_events", []).append((kind, int(arm)))

    def take_events(self) -> list[tuple[str, int]]:
        """The (kind, tool) task events since the last call (the environment calls it once per
        step and puts them in ``info["task_events"]``)."""
        out = self.__dict__.get("_pending_events") or []
        self._pending_events: list[tuple[str, int]] = []
        return out

    def objects_xml(self) -> str:
        """MJCF of the task's objects (world-body children); none by default."""
        return ""

    def tools(self) -> tuple[int, ...]:
        """The tools this task, as configured, uses (0 left, 1 right): what an env made with
        ``tools="task"`` exposes in its action and `agent_pos`. Both by default; a task that picks
        its tool per episode uses both unless its tool is fixed (``arm=``)."""
        return (0, 1)

    def reward(self, **terms: float) -> float:
        """The step's reward as the sum of its named `terms` (in the order given), which
        `reward_terms` keeps for ``info["reward_terms"]``; what each term is, is in docs/tasks.md."""
        self.reward_terms = {k: float(v) for k, v in terms.items()}
        # summed from -0.0, so one term comes back exactly as it went in (its sign of zero too)
        return float(sum(self.reward_terms.values(), -0.0))

    #: the last step's reward by component (`reward`); empty before the first step
    reward_terms: Mapping[str, float] = MappingProxyType({})

    @abstractmethod
    def state_names(self) -> list[str]:
        """Names of the `environment_state` vector's elements, in order (units: docs/tasks.md)."""

    def state_size(self) -> int:
        """Length of the task's `environment_state` vector."""
        return len(self.state_names())

    @abstractmethod
    def reset(self, view: TaskView, rng: np.random.Generator) -> None:
        """Randomise the episode (object poses, targets); the arms are at home already."""

    @abstractmethod
    def observe(self, view: TaskView) -> np.ndarray:
        """The `environment_state` vector (float32)."""

    @abstractmethod
    def update(self, view: TaskView) -> float:
        """Called once per environment step after the physics: update running metrics, return the reward."""

    @abstractmethod
    def success(self, view: TaskView) -> bool: ...

    def done(self, view: TaskView) -> bool:
        """The task has ended (success, or nothing more to do): the episode terminates."""
        return self.success(view)

    @abstractmethod
    def metrics(self, view: TaskView) -> dict[str, float]:
        """The task's running metrics (SI units in the key names)."""

    def visual_markers(self, view: TaskView) -> list[Marker]:
        """What the cameras draw over the scene now to guide the trainee (`roboscope_gym.model.markers`):
        the active target highlighted, in the colour of the tool that must reach it (`markers.TOOL_RGB`),
        that tool's tip in the same colour, and a brief flash where something was just done. Visual
        only: the renderer adds them to MuJoCo's scene at render time (no geoms in the model, no
        contacts). Called once per step, from the step's state; read only. None by default; every
        task of the package declares its own."""
        return []

    def guidance(self, view: TaskView) -> str:
        """The window's line for the trainee now: what is next and with which tool (in the words
        of `markers.TOOL_NAMES` and `TOOL_COLOUR_NAMES`), and what was just done ("target 2 of 4
        touched"). Empty by default."""
        return ""


#: how long a success flash is drawn, and how long the window's line says what was just done (s)
FLASH_S, DONE_MESSAGE_S = 0.8, 2.5


def just_done(view: TaskView, last, message: str) -> str:
    """The guidance's prefix for a step just done: `message` and a gap while `last` (a tuple whose
    first item is the time the step was done, or None) is under `DONE_MESSAGE_S` old, else ""."""
    if last is not None and view.time - last[0] < DONE_MESSAGE_S:
        return f"{message}   "
    return ""


def flash(centre, since: float, radius: float = 0.005, grow: float = 0.013) -> list[Marker]:
    """A success flash `since` seconds after something was done at `centre`: a green ring that
    grows from `radius` by `grow` and thins over `FLASH_S` (opaque: a translucent geom costs Mesa
    a pass of its own); nothing after."""
    if not 0.0 <= since < FLASH_S:
        return []
    f = since / FLASH_S
    return [markers.ring(centre, radius + grow * f, (*markers.DONE_RGB, 1.0), width=0.0013 * (1.0 - 0.6 * f),
                         emission=1.0)]


def tool_words(arm: int) -> str:
    """"the LEFT tool (blue)": a tool named in the window's words and its markers' colour."""
    return f"the {markers.TOOL_NAMES[arm]} tool ({markers.TOOL_COLOUR_NAMES[arm]})"


def xyz(prefix: str) -> list[str]:
    """Names of a point's three coordinates: prefix.x, prefix.y, prefix.z."""
    return [f"{prefix}.x", f"{prefix}.y", f"{prefix}.z"]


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


def contact_force(model: mujoco.MjModel, data: mujoco.MjData, geoms_a: set[int], geoms_b: set[int]) -> float:
    """Total normal contact force (N) between any geom of `geoms_a` and any of `geoms_b`."""
    total = 0.0
    f = np.zeros(6)
    for i in range(data.ncon):
        c = data.contact[i]
        if (c.geom1 in geoms_a and c.geom2 in geoms_b) or (c.geom2 in geoms_a and c.geom1 in geoms_b):
            mujoco.mj_contactForce(model, data, i, f)
            total += abs(f[0])
    return float(total)


def jaw_geoms(model: mujoco.MjModel, arm: str) -> set[int]:
    return {model.geom(f"{arm}/jaw_a").id, model.geom(f"{arm}/jaw_b").id}
