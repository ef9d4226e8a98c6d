"""The Gymnasium environment over the RoboScope twin, one class for every task.

The action is the shared 10-number tool command (`rcm.action`), normalised to [-1, 1]; each
environment step runs `ticks_per_step` control ticks (5 at 125 Hz in a 25 Hz step by default)
through the RCM controller and the safety guard, each followed by its share of MuJoCo physics.
The environment never knows what produced the action.

Observations follow LeRobot's conventions (as gym-aloha does): ``agent_pos`` is the float32 joint
positions of both arms (12, rad) and both jaws (2, rad); ``environment_state`` is the task's
object state; ``pixels`` is a dict of uint8 H x W x 3 camera images. `obs_type`:
``state`` -> {agent_pos, environment_state}; ``pixels`` -> {pixels}; ``pixels_agent_pos`` ->
{pixels, agent_pos}. ``env.unwrapped.model`` / ``.data`` are the MuJoCo twin's.

For learners: ``tools="left"`` / ``"right"`` / ``"task"`` exposes only some tools (a 5-number
action per tool, their joints in `agent_pos`; the others hold still), ``velocities=True`` adds
joint and tip velocities to `agent_pos`, and ``info["reward_terms"]`` has the reward by component.
The defaults (both tools, positions only) are what `roboscope record` records.

``depth=True`` / ``segmentation=True`` add each camera's depth (m) and segmentation (label ids,
`segmentation_names`) beside ``pixels``; ``reward_mode`` is "dense" (the task's reward), "sparse"
(1 on success) or "normalised" (over the task's `reward_scale`, clipped to [-1, 1]);
``randomise=`` a `config.DomainRandomisation` randomises the simulation at each reset (off by
default). docs/environments.md has each of them.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from roboscope_gym.config import ARM_NAMES, DEFAULT, JOINT_NAMES, DomainRandomisation, RoboScopeConfig
from roboscope_gym.display import display_available
from roboscope_gym.model.cameras import (
    CAMERAS,
    DEPTH_CAMERAS,
    SceneRenderer,
    camera_groups,
    make_renderer,
    render_cameras,
    render_depth_segmentation,
    segmentation_labels,
    set_groups,
)
from roboscope_gym.model.markers import Marker, SceneState
from roboscope_gym.model.randomise import ModelRandomiser
from roboscope_gym.model.twin import Twin
from roboscope_gym.rcm import geometry as geo
from roboscope_gym.rcm.action import (
    ACTION_DIM,
    ACTION_MODES,
    ACTION_NAMES,
    TARGET_DOF_NAMES,
    TARGET_NAMES,
    TOOL_DOF,
    ActionError,
)
from roboscope_gym.rcm.controllers import DEFAULT_CONTROLLER
from roboscope_gym.rcm.system import ACTION_RULE, checked_action
from roboscope_gym.rcm.target import JAW_SQUEEZE
from roboscope_gym.runtime import TrainerRuntime
from roboscope_gym.safety import SafetyEvent, SafetyRule
from roboscope_gym.tasks import make_task
from roboscope_gym.tasks.base import Task

if TYPE_CHECKING:
    import mujoco.viewer

#: obs_type -> the observation's keys
OBS_KEYS: dict[str, tuple[str, ...]] = {
    "state": ("agent_pos", "environment_state"),
    "pixels": ("pixels",),
    "pixels_agent_pos": ("pixels", "agent_pos"),
    "pixels_agent_pos_state": ("pixels", "agent_pos", "environment_state"),
}
OBS_TYPES = tuple(OBS_KEYS)
#: which tools an env exposes (`tools=`): both (the default, the shared 10-number action), one of
#: them, or the ones its task uses (`Task.tools`)
TOOL_CHOICES = ("both", "left", "right", "task")


def agent_pos_names(tools: tuple[int, ...] = (0, 1), velocities: bool = False) -> tuple[str, ...]:
    """Names of `agent_pos` for the exposed `tools` (0 left, 1 right): their arms' joints (UR's
    names, rad), then their jaws (rad per jaw); with `velocities`, then the joints' velocities
    (rad/s, MuJoCo's) and each tip's velocity over the last step (m/s, world)."""
    arms = [ARM_NAMES[k] for k in tools]
    names = [*(f"{a}.{j}" for a in arms for j in JOINT_NAMES), *(f"{a}.jaw" for a in arms)]
    if velocities:
        names += [*(f"{a}.{j}.vel" for a in arms for j in JOINT_NAMES),
                  *(f"{a}.tip_vel.{c}" for a in arms for c in "xyz")]
    return tuple(names)


#: names of the default `agent_pos`: both arms' joints (UR's names, rad), then both jaws (rad per jaw)
AGENT_POS_NAMES: tuple[str, ...] = agent_pos_names()


def tool_state_names(tools: tuple[int, ...] = (0, 1)) -> tuple[str, ...]:
    """Names of the `tool_state` observation (``tool_obs=True``) for the exposed `tools`: per tool,
    its measured pose in port coordinates (``<arm>.pose.depth`` m, ``.pivot_x``, ``.pivot_y``,
    ``.roll`` rad, ``.jaw``: the jaw angle on the opening's scale, 0 closed to 1 open), its
    commanded target in the same coordinates (``<arm>.target.*``: what the absolute action sets),
    and the commanded tip target less the measured tip (``<arm>.target_from_tip.x/y/z``, m, the
    port's axes, which are the box's)."""
    names: list[str] = []
    for k in tools:
        a = ARM_NAMES[k]
        names += [*(f"{a}.pose.{n}" for n in TARGET_DOF_NAMES), *(f"{a}.target.{n}" for n in TARGET_DOF_NAMES),
                  *(f"{a}.target_from_tip.{c}" for c in "xyz")]
    return tuple(names)


def resolve_tools(tools: str, task) -> tuple[int, ...]:
    """The tool indices an env with ``tools=`` exposes (see `TOOL_CHOICES`)."""
    if tools == "both":
        return (0, 1)
    if tools in ARM_NAMES:
        return (ARM_NAMES.index(tools),)
    if tools == "task":
        return tuple(sorted(task.tools()))
    raise ValueError(f"unknown tools {tools!r}; choose one of {list(TOOL_CHOICES)}")


#: what a measured safety stop does to the episode: end it (truncated), or go on with a penalty
SAFETY_STOP_MODES = ("truncate", "penalty")
#: the step's reward (`reward_mode=`): the task's own ("dense"), 1 on a successful step else 0
#: ("sparse"), or the task's own divided by its `Task.reward_scale` and clipped to [-1, 1] ("normalised")
REWARD_MODES = ("dense", "sparse", "normalised")


def _randomise(randomise, backend: str) -> DomainRandomisation | None:
    """`randomise` as a `DomainRandomisation` (a dict of its fields is taken too), None where every
    knob is off; refused on a backend other than the simulation."""
    if randomise is None:
        return None
    if isinstance(randomise, dict):
        try:
            randomise = DomainRandomisation(**randomise)
        except TypeError as e:
            raise ValueError(f"randomise: {e} (the knobs are roboscope_gym.config.DomainRandomisation's "
                             "fields)") from None
    if not isinstance(randomise, DomainRandomisation):
        raise TypeError("randomise must be a roboscope_gym.config.DomainRandomisation (or a dict of its fields, or "
                        f"None), got {type(randomise).__name__} {randomise!r:.60}")
    if not randomise.active:
        return None
    if backend != "sim":
        raise ValueError(f"domain randomisation is for the simulation only (backend='sim'): the {backend!r} backend "
                         "drives real arms, whose cameras, lights and objects no draw can change; make this env with "
                         "randomise=None")
    return randomise


def _cameras(cameras, allow_none: bool = False) -> tuple[str, ...]:
    """Camera names as a tuple: one name, or a sequence of names, each one of the twin's; no
    camera at all only where `allow_none` (an observation without pixels)."""
    if isinstance(cameras, str):
        cameras = (cameras,)
    try:
        cameras = tuple(cameras)
    except TypeError:
        raise ValueError(f"cameras must be a camera name or a list of them (the twin has {list(CAMERAS)}); "
                         f"got {cameras!r}") from None
    bad = [c for c in cameras if c not in CAMERAS]
    if bad or not (cameras or allow_none):
        raise ValueError(f"unknown camera(s) {bad}; the twin has {list(CAMERAS)}"
                         + ("" if bad else " (no camera at all only with an obs_type without pixels)"))
    if len(set(cameras)) != len(cameras):
        raise ValueError(f"cameras named twice: {list(cameras)}")
    return cameras


def _image_size(size) -> tuple[int, int]:
    """(height, width) in pixels, each a whole number within the renderer's 960 x 1280."""
    msg = f"image_size must be (height, width) in pixels, within 16..960 x 16..1280; got {size!r}"
    try:
        h, w = size
    except (TypeError, ValueError):
        raise ValueError(msg) from None
    if not all(isinstance(v, int | np.integer) and not isinstance(v, bool) for v in (h, w)):
        raise ValueError(msg)
    if not (16 <= h <= 960 and 16 <= w <= 1280):
        raise ValueError(msg)
    return int(h), int(w)


def _safety_rules(rules) -> tuple[SafetyRule, ...]:
    """`safety_rules` as a tuple of `SafetyRule`s (() for none), or a `TypeError` saying so."""
    if rules is None or isinstance(rules, str | bytes | SafetyRule):
        raise TypeError(f"safety_rules must be a sequence of SafetyRule objects (() for no extra rules), got {rules!r}")
    try:
        rules = tuple(rules)
    except TypeError:
        raise TypeError(f"safety_rules must be a sequence of SafetyRule objects (() for no extra rules), got "
                        f"{rules!r}") from None
    bad = [r for r in rules if not isinstance(r, SafetyRule)]
    if bad:
        raise TypeError(f"safety_rules holds {bad!r:.120}: each rule must be a SafetyRule "
                        "(roboscope_gym.safety.SafetyRule)")
    return rules


def _speed(speed) -> float | tuple[float, float]:
    """`speed` as one number or a (left, right) pair of numbers (the slider's range is checked by
    the system), or a `ValueError`: (0.5,) is neither."""
    def number(v) -> bool:
        return isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool)

    if number(speed):
        return float(speed)
    if isinstance(speed, tuple | list | np.ndarray) and len(speed) == 2 and all(number(v) for v in speed):
        return float(speed[0]), float(speed[1])
    raise ValueError(f"speed must be one number (both tools) or a (left, right) pair of numbers, got {speed!r}")


def real_action(action) -> Any:
    """`action` if it holds real numbers (floats or integers), else an `ActionError`: numpy would
    quietly turn complex numbers into their real part, and strings and bools into numbers."""
    if isinstance(action, np.ndarray) and action.dtype.kind in "fiu":
        return action
    try:
        kind = np.asarray(action).dtype.kind
    except (TypeError, ValueError):  # ragged or unreadable: check_action names what is wrong with it
        return action
    if kind not in "fiu":
        what = {"c": "complex numbers", "b": "booleans", "U": "strings", "S": "bytes", "O": "Python objects",
                "M": "dates", "m": "time spans"}.get(kind, f"dtype kind {kind!r}")
        raise ActionError(f"action must be real numbers in [-1, 1] (floats); got {what}: {action!r:.120}")
    return action


class RoboScopeEnv(gym.Env, EzPickle):
    """One training task on the trainer: the Gymnasium facade (spaces, observation, reward,
    termination, rendering) over a `runtime.TrainerRuntime` (the RCM system and one backend); see
    the module docstring and `docs/tasks.md`.

    Rates: `control_rate_hz` and `env_rate_hz` (default: `cfg.control`'s 125 and 25 Hz) replace
    those of `cfg`, and everything derives from the result (`self.cfg`): the control period, the
    ticks per step (`ticks_per_step`), the step (`dt`), `metadata["render_fps"]` and the cut-off in
    steps (`max_episode_steps`). `speed` is the tools' starting speed setting (one number, or a
    (left, right) pair, in the slider's range). `safety_rules` are extra `SafetyRule`s the guard
    runs after its own. Every control tick the measured state is judged too (`safety.measured`:
    the actual shaft's RCM error, following error, joint limits, the force on each tool); a
    measured stop halts the tools and, by `safety_stop`, ends the episode ("truncate", the
    default) or costs `safety_penalty` reward ("penalty"), with the event in
    ``info["safety_stop"]``. `backend` is "sim" (the MuJoCo twin) or "ur" (the real UR3s through
    ur_rtde, with `rig`: the trainer's rig file)."""

    # Gymnasium's Env declares metadata an attribute (each env copies it in __init__), not a ClassVar
    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": DEFAULT.control.fps}  # noqa: RUF012 - see above

    def __init__(
        self,
        task: str = "trajectory_tracking",
        obs_type: str = "state",
        render_mode: str | None = None,
        cameras: tuple[str, ...] | list[str] | str = ("endoscope",),
        image_size: tuple[int, int] = (240, 320),
        controller: str = DEFAULT_CONTROLLER,
        env_rate_hz: float | None = None,
        control_rate_hz: float | None = None,
        speed: float | tuple[float, float] = 1.0,
        task_kwargs: dict[str, Any] | None = None,
        cfg: RoboScopeConfig = DEFAULT,
        safety_rules: Sequence[SafetyRule] = (),
        safety_stop: str = "truncate",
        safety_penalty: float = 1.0,
        tools: str = "both",
        velocities: bool = False,
        backend: str = "sim",
        rig=None,
        randomise: DomainRandomisation | dict | None = None,
        depth: bool = False,
        segmentation: bool = False,
        reward_mode: str = "dense",
        action_mode: str = "rate",
        delta_horizon: int = 0,
        tool_obs: bool = False,
    ):
        if not isinstance(cfg, RoboScopeConfig):
            raise TypeError(f"cfg must be a roboscope_gym.config.RoboScopeConfig (e.g. roboscope_gym.config.DEFAULT, "
                            f"or DEFAULT.with_rates(...)), got {type(cfg).__name__} {cfg!r:.60}")
        safety_rules = _safety_rules(safety_rules)
        speed = _speed(speed)
        EzPickle.__init__(self, task=task, obs_type=obs_type, render_mode=render_mode, cameras=cameras,
                          image_size=image_size, controller=controller, env_rate_hz=env_rate_hz,
                          control_rate_hz=control_rate_hz, speed=speed, task_kwargs=task_kwargs, cfg=cfg,
                          safety_rules=tuple(safety_rules), safety_stop=safety_stop, safety_penalty=safety_penalty,
                          tools=tools, velocities=velocities, backend=backend,
                          rig=str(rig.path) if getattr(rig, "path", None) is not None else rig,
                          randomise=randomise, depth=depth, segmentation=segmentation, reward_mode=reward_mode,
                          action_mode=action_mode, delta_horizon=delta_horizon, tool_obs=tool_obs)
        randomise = _randomise(randomise, backend)
        if not isinstance(reward_mode, str) or reward_mode not in REWARD_MODES:
            raise ValueError(f"unknown reward_mode {reward_mode!r}; choose one of {list(REWARD_MODES)}")
        for name, flag in (("depth", depth), ("segmentation", segmentation)):
            if not isinstance(flag, bool):
                raise ValueError(f"{name} must be True or False, got {flag!r}")
            if flag and "pixels" not in OBS_KEYS[obs_type]:
                raise ValueError(f"{name}=True adds an image per camera beside the colour ones: it needs an obs_type "
                                 f"with pixels ({[t for t in OBS_TYPES if 'pixels' in OBS_KEYS[t]]}), not {obs_type!r}")
        if not isinstance(action_mode, str) or action_mode not in ACTION_MODES:
            raise ValueError(f"unknown action_mode {action_mode!r}; choose one of {list(ACTION_MODES)}")
        if not (isinstance(delta_horizon, int | np.integer) and not isinstance(delta_horizon, bool)
                and delta_horizon >= 0):
            raise ValueError(f"delta_horizon must be a whole number of steps >= 0 (0: the reference moves only at "
                             f"reset and set_action_reference), got {delta_horizon!r}")
        if delta_horizon and action_mode != "delta":
            raise ValueError(f"delta_horizon={delta_horizon} is for action_mode='delta' (this env's is "
                             f"{action_mode!r})")
        if not isinstance(tool_obs, bool):
            raise ValueError(f"tool_obs must be True or False, got {tool_obs!r}")
        if randomise is not None and randomise.action_latency[1] and action_mode != "rate":
            # simplified: the latency queue holds rate actions (a held step is the zero action)
            raise ValueError(f"randomise.action_latency is modelled for action_mode='rate' only (this env's is "
                             f"{action_mode!r}); leave action_latency at (0, 0) or use rate actions")
        if not isinstance(velocities, bool):
            raise ValueError(f"velocities must be True or False, got {velocities!r}")
        if not isinstance(safety_stop, str) or safety_stop not in SAFETY_STOP_MODES:
            raise ValueError(f"unknown safety_stop {safety_stop!r}; choose one of {list(SAFETY_STOP_MODES)}")
        if not (isinstance(safety_penalty, int | float | np.integer | np.floating)
                and not isinstance(safety_penalty, bool) and np.isfinite(safety_penalty) and safety_penalty >= 0):
            raise ValueError("safety_penalty must be a finite number >= 0 (subtracted from the reward; True or False "
                             f"is not a number here), got {safety_penalty!r}")
        if obs_type not in OBS_TYPES:
            raise ValueError(f"unknown obs_type {obs_type!r}; choose one of {list(OBS_TYPES)}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; choose one of {self.metadata['render_modes']} or "
                             "None")
        cameras = _cameras(cameras, allow_none="pixels" not in OBS_KEYS[obs_type])
        if depth or segmentation:
            bad = [c for c in cameras if c not in DEPTH_CAMERAS]
            if bad:
                raise ValueError(f"depth and segmentation are drawn for the pinhole cameras {list(DEPTH_CAMERAS)}, not "
                                 f"{bad} (the fisheye is a remapped image whose source has a near plane of its own)")
        self.image_size = _image_size(image_size)
        #: the training task (objects, randomisation, reward, success, metrics: `tasks.base.Task`);
        #: `task_name` is its registry name and `task_description` its instruction, as LeRobot's
        #: environments have them
        self.task: Task = make_task(task, **(task_kwargs or {}))
        self.task_name: str = self.task.name
        #: the trainer under this facade: the RCM system, one backend and the step's safety record
        self.runtime = TrainerRuntime(cfg, controller=controller, objects_xml=self.task.objects_xml(),
                                      safety_rules=safety_rules, speed=speed, backend=backend, rig=rig,
                                      control_rate_hz=control_rate_hz, env_rate_hz=env_rate_hz,
                                      label=f"{type(self).__name__} ({self.task_name})")
        #: the configuration this env runs: every rate and duration derives from `cfg.control`
        self.cfg = self.runtime.cfg
        #: the tools this env exposes (0 left, 1 right): its action is 5 numbers per tool, in this
        #: order, and `agent_pos` holds these tools' joints; a tool left out holds still (its
        #: command is zero)
        self.tool_ids = resolve_tools(tools, self.task)
        #: `agent_pos` also holds the joints' and tips' velocities
        self.velocities = velocities
        self.obs_type = obs_type
        #: a measured violation (`safety.measured`): "truncate" ends the episode, "penalty"
        #: subtracts `safety_penalty` from the step's reward; either way the tools stop and
        #: ``info["safety_stop"]`` says why
        self.safety_stop = safety_stop
        self.safety_penalty = float(safety_penalty)
        self.render_mode = render_mode
        self.cameras = cameras
        self.ticks_per_step = self.runtime.ticks_per_step
        self.dt = self.runtime.dt
        self.metadata = {**self.metadata, "render_fps": self.cfg.control.fps}
        #: what the action's numbers are (`rcm.action.ACTION_MODES`): "rate" (the default, [-1, 1]),
        #: "absolute" (the tools' targets in port coordinates) or "delta" (the targets less the
        #: reference, `set_action_reference`); see `action_bounds`
        self.action_mode = action_mode
        #: delta mode: the reference moves to the targets every this many steps after a reset (0: only
        #: at reset and `set_action_reference`)
        self.delta_horizon = int(delta_horizon)
        self._bounds = action_bounds(self.runtime.system, action_mode)
        lo, hi = (np.concatenate([b[TOOL_DOF * k : TOOL_DOF * (k + 1)] for k in self.tool_ids]) for b in self._bounds)
        self.action_space = spaces.Box(lo.astype(np.float32), hi.astype(np.float32), (TOOL_DOF * len(self.tool_ids),),
                                       np.float32)
        self._zero_action = np.zeros(ACTION_DIM)
        #: (2, 5) the delta mode's reference targets (port coordinates); set at reset
        self._reference = np.zeros((2, TOOL_DOF))
        self._steps = 0  # steps since reset (the delta horizon's clock)
        #: the observation has `tool_state` (`tool_state_names`)
        self.tool_obs = tool_obs
        self._agent_names = agent_pos_names(self.tool_ids, velocities)
        agent = spaces.Box(-np.inf, np.inf, (len(self._agent_names),), np.float32)
        env_state = spaces.Box(-np.inf, np.inf, (self.task.state_size(),), np.float32)
        h, w = self.image_size
        pixels = spaces.Dict({c: spaces.Box(0, 255, (h, w, 3), np.uint8) for c in cameras})
        parts = {"agent_pos": agent, "environment_state": env_state, "pixels": pixels}
        keys = OBS_KEYS[obs_type] + (("tool_state",) if tool_obs else ())
        parts["tool_state"] = spaces.Box(-np.inf, np.inf, (len(tool_state_names(self.tool_ids)),), np.float32)
        self.observation_space = spaces.Dict({k: parts[k] for k in keys})
        #: the step's reward: "dense" (the task's), "sparse" or "normalised" (`REWARD_MODES`)
        self.reward_mode = reward_mode
        #: depth (float32 H x W per camera, m along the optical axis) and segmentation (uint8 H x W,
        #: ids named by `segmentation_names`) images beside `pixels`
        self.depth, self.segmentation = depth, segmentation
        labels, self._geom_label = segmentation_labels(self.model)
        #: the segmentation's id -> name ("background", "table", "box", "left_arm", ..., then the task's objects)
        self.segmentation_names: tuple[str, ...] = labels
        if depth:
            self.observation_space["depth"] = spaces.Dict(
                {c: spaces.Box(0.0, np.inf, (h, w), np.float32) for c in cameras})
        if segmentation:
            self.observation_space["segmentation"] = spaces.Dict(
                {c: spaces.Box(0, len(labels) - 1, (h, w), np.uint8) for c in cameras})
        if reward_mode == "normalised" and self.task.reward_scale is None:
            raise ValueError(f"task {self.task_name!r} has no reward_scale (Task.reward_scale, measured by "
                             "scripts/reward_scales.py): reward_mode='normalised' needs one; use 'dense' or 'sparse'")
        #: the domain randomisation (`config.DomainRandomisation`), None when off; what the last reset
        #: drew is `randomisation` (also ``info["randomisation"]`` of the reset)
        self.randomise = randomise
        self.randomisation: dict[str, Any] = {}
        self._randomiser = ModelRandomiser(self.model) if randomise is not None else None
        self._dr_rng: np.random.Generator | None = None
        self._pending: list[np.ndarray] = []  # the actions waiting out the latency (oldest first)
        self._renderer: SceneRenderer | None = None
        self._viewer: mujoco.viewer.Handle | None = None  # MuJoCo's passive viewer (render_mode='human')
        self._warned_no_display = False
        self._scene_data: mujoco.MjData | None = None
        #: what the task and the scripted experts see of this env (`tasks.base.TaskView`)
        self.view = EnvView(self)

    def __setstate__(self, state: dict) -> None:
        """Unpickle (`EzPickle`: rebuilt from the constructor's arguments). EzPickle builds a second
        env and takes its attributes, so the view would read that other object (whose clock never
        moves: `TaskView.time` stayed 0 in async vector envs' workers); it is made this env's."""
        EzPickle.__setstate__(self, state)
        self.view = EnvView(self)

    # --- views for tasks and users ---------------------------------------------------------------

    @property
    def twin(self) -> Twin:
        """The MuJoCo twin: the simulation itself on the sim backend; on the ur backend the model
        the real arms' measured joints are mirrored into."""
        return self.runtime.twin

    @property
    def model(self) -> mujoco.MjModel:
        return self.runtime.twin.model

    @property
    def data(self) -> mujoco.MjData:
        return self.runtime.twin.data

    @property
    def observation_names(self) -> dict[str, tuple[str, ...]]:
        """Element names of the vector observations (Gymnasium's Box has no names): `agent_pos`,
        the task's `environment_state` and, with ``tool_obs=True``, `tool_state`
        (`tool_state_names`); units in docs/tasks.md."""
        names = {"agent_pos": self._agent_names, "environment_state": tuple(self.task.state_names())}
        if self.tool_obs:
            names["tool_state"] = tool_state_names(self.tool_ids)
        return names

    @property
    def action_names(self) -> tuple[str, ...]:
        """Names of the action's elements for the exposed tools: `rcm.action.ACTION_NAMES` in the
        rate mode, `TARGET_NAMES` (port coordinates) in the absolute and delta modes."""
        names = ACTION_NAMES if self.action_mode == "rate" else TARGET_NAMES
        return tuple(names[TOOL_DOF * k + j] for k in self.tool_ids for j in range(TOOL_DOF))

    def full_action(self, action) -> np.ndarray:
        """The shared 10-number command for an action of the exposed tools (`tool_ids`): the tools
        left out get zeros (they hold still). The 10-number action itself passes unchanged."""
        if self.tool_ids == (0, 1):
            return action
        n = TOOL_DOF * len(self.tool_ids)
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (n,):
            raise ActionError(f"this env exposes only the {' and '.join(ARM_NAMES[k] for k in self.tool_ids)} tool "
                              f"(tools={[ARM_NAMES[k] for k in self.tool_ids]}): its action is {n} numbers "
                              f"{list(self.action_names)}; got shape {a.shape}")
        full = np.zeros(ACTION_DIM)
        for j, k in enumerate(self.tool_ids):
            full[TOOL_DOF * k : TOOL_DOF * (k + 1)] = a[TOOL_DOF * j : TOOL_DOF * (j + 1)]
        return full

    @property
    def max_episode_steps(self) -> int:
        """Steps to the task's cut-off (s) at this env's step rate: what `gym.make`'s `TimeLimit`
        truncates at."""
        return round(self.task.cutoff_time / self.dt)

    @property
    def task_description(self) -> str:
        """The instruction for a trainee or a language-conditioned policy."""
        return self.task.description

    def tool_tip(self, arm: int) -> np.ndarray:
        """Tool-tip position of arm 0 (left) or 1 (right) in the twin, world frame (m)."""
        return self.runtime.tool_tip(arm)

    def tool_axis(self, arm: int) -> np.ndarray:
        """Unit vector along the twin's shaft, toward the tip (world)."""
        return self.runtime.tool_axis(arm)

    def jaw_angle(self, arm: int) -> float:
        return self.runtime.jaw_angle(arm)

    # --- Gymnasium API -------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if self.randomise is not None:
            self._draw_randomisation()
        self.runtime.reset(place=lambda: self.task.reset(self.view, self.np_random))
        self.task.reward_terms = {}
        self._steps = 0
        self._reference = self.runtime.system.target_coords()
        info = self._info(False)
        if self.randomise is not None:
            info["randomisation"] = dict(self.randomisation)
        return self.observation(), info

    def _draw_randomisation(self) -> None:
        """This episode's draw (`randomise`): from a stream jumped off the env's `np_random` as it is
        now, which the task's placement draws are left untouched by (the same seed places the same
        objects with or without randomisation, and draws the same randomisation)."""
        dr, randomiser = self.randomise, self._randomiser
        assert dr is not None and randomiser is not None
        jumped = getattr(self.np_random.bit_generator, "jumped", None)  # PCG64's (Gymnasium's): not every one has it
        rng = self._dr_rng = np.random.Generator(jumped()) if jumped is not None else self.np_random.spawn(1)[0]
        drawn: dict[str, Any] = randomiser.apply(dr, rng)
        lo, hi = dr.action_latency
        latency = int(rng.integers(lo, hi + 1)) if hi else 0
        drawn["action_latency"] = latency
        self._pending = [np.zeros(ACTION_DIM)] * latency
        self.randomisation = drawn

    def step(self, action):
        rt = self.runtime
        if self.action_mode != "rate":
            return self._step_goal(action)
        a, clips = checked_action(self.full_action(real_action(action)), rt.ticks)
        if self._pending:
            # action latency: this step commands the action of `latency` steps ago (the guard judges that one)
            self._pending.append(a)
            a = self._pending.pop(0)
        rt.begin_step(clips)
        for _ in range(rt.ticks_per_step):
            if rt.tick(a):
                break
        return self.step_result()

    def _step_goal(self, action):
        """A step of the absolute or delta mode: the goal (the action, plus the reference in the
        delta mode) approached over the step's ticks (`RCMSystem.seek`), through the same targets'
        limits, controllers and guard as a rate command."""
        rt = self.runtime
        goal, clips = self._goal(action)
        rt.begin_step(clips)
        rt.system.seek(goal, rt.ticks_per_step)
        try:
            for _ in range(rt.ticks_per_step):
                if rt.tick(self._zero_action):
                    break
        finally:
            rt.system.seek(None)
        self._steps += 1
        if self.delta_horizon and self._steps % self.delta_horizon == 0:
            self._reference = rt.system.target_coords()
        return self.step_result()

    def _goal(self, action) -> tuple[np.ndarray, list[SafetyEvent]]:
        """(2, 5) the goal in port coordinates of an absolute or delta action of the exposed tools
        (the others hold their targets), each element clipped to `action_space` (a clip event each,
        as the rate mode's [-1, 1]); non-finite numbers and wrong shapes raise `ActionError`."""
        n = TOOL_DOF * len(self.tool_ids)
        a = np.asarray(real_action(action), dtype=np.float64)
        names = self.action_names
        if a.shape != (n,):
            raise ActionError(f"action must have shape ({n},) {list(names)} (action_mode={self.action_mode!r}); "
                              f"got shape {a.shape}")
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise ActionError("action has non-finite elements: " + ", ".join(f"{names[i]} (index {i}) = {a[i]}"
                                                                              for i in bad))
        box = self.action_space
        assert isinstance(box, spaces.Box)
        lo, hi = box.low.astype(np.float64), box.high.astype(np.float64)
        clips = []
        for i in np.flatnonzero((a < lo) | (a > hi)):
            limit = float(lo[i] if a[i] < lo[i] else hi[i])
            clips.append(SafetyEvent(ACTION_RULE, names[i].split(".")[0], "clip", float(a[i]), limit,
                                     f"{names[i]} (index {i}) = {a[i]:.4g} clipped to [{lo[i]:.4g}, {hi[i]:.4g}]",
                                     self.runtime.ticks))
        a = np.clip(a, lo, hi)
        goal = self.runtime.system.target_coords()  # a tool left out holds its target
        for j, k in enumerate(self.tool_ids):
            part = a[TOOL_DOF * j : TOOL_DOF * (j + 1)]
            goal[k] = part if self.action_mode == "absolute" else self._reference[k] + part
        return goal, clips

    def set_action_reference(self, reference=None) -> np.ndarray:
        """The delta mode's reference: from now on a delta action is the goal less this. None: the
        tools' targets now (`tool_targets`: what a policy's action chunk starting now is relative
        to); or 10 numbers in port coordinates (`TARGET_NAMES`, both tools). A reset sets it to the
        targets at the start, and with ``delta_horizon=N`` every N steps after a reset it moves to
        the targets then. Returns the reference (10,); also in ``info["action_reference"]``."""
        if reference is None:
            self._reference = self.runtime.system.target_coords()
        else:
            r = np.asarray(reference, dtype=np.float64)
            if r.shape != (ACTION_DIM,) or not np.isfinite(r).all():
                raise ValueError(f"a reference is 10 finite numbers in port coordinates {list(TARGET_NAMES)}, got "
                                 f"{reference!r:.120}")
            self._reference = r.reshape(2, TOOL_DOF).copy()
        return self._reference.ravel().copy()

    def tool_targets(self) -> np.ndarray:
        """(10,) both tools' commanded targets in port coordinates (`TARGET_NAMES`: depth m,
        pivot_x, pivot_y, roll rad, jaw opening 0-1): what an absolute action sets."""
        return self.runtime.system.target_coords().ravel()

    def tool_poses(self) -> np.ndarray:
        """(10,) both tools as measured in the twin, in the same port coordinates as `tool_targets`:
        the tip's depth and pivot angles, the roll on the target's unwrapped scale and the jaw angle
        on the opening's scale (0 at the closed servo target, 1 open)."""
        rt, out = self.runtime, np.empty((2, TOOL_DOF))
        open_, d = self.cfg.tool.jaw_open, rt.twin.data
        for i, tgt in enumerate(rt.system.targets):
            out[i, :3] = geo.port_coords(rt.tool_tip(i), rt.system.ports[i])
            roll = geo.roll_angle(d.site_xmat[rt.twin.index[i].flange_site].reshape(3, 3))
            out[i, 3] = tgt.roll - float(geo.wrap(tgt.roll - roll))
            out[i, 4] = (rt.jaw_angle(i) - JAW_SQUEEZE) / (open_ - JAW_SQUEEZE)
        return out.ravel()

    def tool_state(self) -> np.ndarray:
        """The `tool_state` observation (float32, `tool_state_names`) of the exposed tools."""
        pose, target = self.tool_poses().reshape(2, TOOL_DOF), self.tool_targets().reshape(2, TOOL_DOF)
        rt = self.runtime
        parts = []
        for k in self.tool_ids:
            parts += [pose[k], target[k], rt.system.targets[k].tip - rt.tool_tip(k)]
        return np.concatenate(parts).astype(np.float32)

    def step_result(self, render: bool = True):
        """The Gymnasium 5-tuple of the step the runtime has just run (`step` runs one; the
        teleoperation loop and replay drive the runtime's ticks themselves, then call this):
        reward, success, termination and the observation, or a clean truncation when the twin
        became unstable. `render=False` leaves the cameras out of the observation (see
        `observation`)."""
        end = self.runtime.finish_step()
        if end.unstable:
            # end the episode cleanly: a finite observation, no reward, the reason in info
            obs = self.observation()
            info = self._info(False)
            info["instability"] = end.unstable
            return obs, 0.0, False, True, info
        reward = float(self.task.update(self.view))
        success = bool(self.task.success(self.view))
        if self.reward_mode == "sparse":
            reward = 1.0 if success else 0.0
        elif self.reward_mode == "normalised":
            reward = float(np.clip(reward / (self.task.reward_scale or 1.0), -1.0, 1.0))  # a scale: checked at make
        terminated = bool(self.task.done(self.view))
        info = self._info(success)
        truncated = False
        if end.fault is not None:
            # the real arms stopped (a fault, a stale link, a divergence): the episode ends here
            info["hardware_stop"] = end.fault.to_dict()
            truncated = not terminated
        if end.stop is not None:
            # a measured violation: the tools were stopped; never silent
            info["safety_stop"] = end.stop.to_dict()
            if self.safety_stop == "truncate":
                truncated = not terminated
            else:
                reward -= self.safety_penalty
        return self.observation(render), reward, terminated, truncated, info

    def _info(self, success: bool) -> dict:
        rcm = self.runtime.step_rcm_error()  # the step's worst, not only its end
        return {
            "is_success": success,
            "rcm_error": rcm,
            "safety_events": list(self.runtime.events),
            "metrics": self.task.metrics(self.view),
            "time": self.runtime.elapsed,
            "assess": self.assessment_sample(rcm),
            "task_events": self.task.take_events(),
            #: the step's reward by component (`Task.reward`; empty after a reset)
            "reward_terms": dict(self.task.reward_terms),
            #: (10,) both tools' commanded targets and measured poses in port coordinates after the
            #: step (`tool_targets`, `tool_poses`): the recorder stores them for every action mode
            "tool_target": self.tool_targets(),
            "tool_pose": self.tool_poses(),
        } | ({"action_reference": self._reference.ravel().copy()} if self.action_mode == "delta" else {})

    def assessment_sample(self, rcm: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """What the skill metrics need of this step, measured after it (`roboscope_gym.assessment`):
        both tools' tips and shaft axes (2 x 3, world, m), jaw angles (2, rad), RCM errors (2, m)
        and the step's peak force on each tool from its port and from everything else (2 each, N,
        the maximum over the step's control ticks). The recorder stores them per frame."""
        rt = self.runtime
        if rcm is None:
            rcm = rt.step_rcm_error()
        return {
            "tip": np.array([rt.tool_tip(0), rt.tool_tip(1)]),
            "axis": np.array([rt.tool_axis(0), rt.tool_axis(1)]),
            "jaw": np.array([rt.jaw_angle(0), rt.jaw_angle(1)]),
            "rcm_error": rcm,
            "force_port": np.sqrt(rt.force_peak[0]),
            "force_tissue": np.sqrt(rt.force_peak[1]),
        }

    def agent_pos(self) -> np.ndarray:
        """The exposed tools' joints and jaws (and, with `velocities`, joint and tip velocities),
        float32, named by `observation_names["agent_pos"]`."""
        return self.agent_pos_for(self.tool_ids, self.velocities)

    def agent_pos_for(self, tool_ids: tuple[int, ...] = (0, 1), velocities: bool = False) -> np.ndarray:
        """`agent_pos` as an env with these options would give it now (`agent_pos_names`): what a
        policy trained on other options than this env's sees (the learned assistance)."""
        s = self.runtime.twin.read()
        if tuple(tool_ids) == (0, 1) and not velocities:
            return np.concatenate([s.q.ravel(), s.jaw]).astype(np.float32)
        k = list(tool_ids)
        parts = [s.q[k].ravel(), s.jaw[k]]
        if velocities:
            parts += [s.qd[k].ravel(), self.runtime.tip_velocity[k].ravel()]
        return np.concatenate(parts).astype(np.float32)

    def environment_state(self) -> np.ndarray:
        """The task's object state (float32, `environment_state` of the observation)."""
        return np.asarray(self.task.observe(self.view), dtype=np.float32)

    def observation(self, render: bool = True) -> dict:
        """The observation now; with `render=False` the cameras are left out (``pixels`` absent)
        and can be rendered later from `scene_state()` with `render_scene` (the teleoperation
        loop renders in the slack between control ticks)."""
        keys = OBS_KEYS[self.obs_type]
        obs: dict[str, Any] = {}
        if "pixels" in keys and render:
            state = self.scene_state()
            obs["pixels"] = self.render_scene(state)
            if self.depth or self.segmentation:
                depth, seg = self.render_depth_segmentation(state)
                if self.depth:
                    obs["depth"] = depth
                if self.segmentation:
                    obs["segmentation"] = seg
        dr, noise = self.randomise, self._dr_rng
        if "agent_pos" in keys:
            obs["agent_pos"] = self.agent_pos()
            if dr is not None and noise is not None and dr.agent_pos_noise:
                obs["agent_pos"] += noise.normal(0.0, dr.agent_pos_noise, obs["agent_pos"].shape).astype(np.float32)
        if "environment_state" in keys:
            obs["environment_state"] = self.environment_state()
            if dr is not None and noise is not None and dr.state_noise:
                obs["environment_state"] += noise.normal(0.0, dr.state_noise,
                                                         obs["environment_state"].shape).astype(np.float32)
        if self.tool_obs:
            obs["tool_state"] = self.tool_state()
        return obs

    def render_depth_segmentation(self, state: SceneState) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """The cameras' depth (m) and segmentation (`segmentation_names` ids) images of a
        `scene_state()`, as the observation's ``depth`` and ``segmentation`` (only those this env
        was made with; the other dict is empty)."""
        if self._renderer is None:
            self._renderer = make_renderer(self.model, *self.image_size)
            self._scene_data = mujoco.MjData(self.model)
        assert self._scene_data is not None
        return render_depth_segmentation(self._renderer, self.model, self._scene_data, state, self.cameras,
                                         self.depth, self.segmentation, self._geom_label)

    def scene_state(self) -> SceneState:
        """What the cameras see, as a copy: (qpos, mocap_pos, mocap_quat), with the task's markers
        of this moment (`task_markers`, an attribute: it unpacks as the 3-tuple). Everything else a
        rendering needs follows from these by kinematics (the model is shared)."""
        d = self.data
        return SceneState(d.qpos.copy(), d.mocap_pos.copy(), d.mocap_quat.copy(), self.task_markers())

    def task_markers(self) -> tuple[Marker, ...]:
        """The task's visual-only markers now (`Task.visual_markers`: the active target, its tool,
        a flash on success), drawn into every camera's image; they never touch the physics."""
        return tuple(self.task.visual_markers(self.view))

    def task_guidance(self) -> str:
        """The task's one line for the window now (`Task.guidance`): what is next, with which tool."""
        return str(self.task.guidance(self.view))

    def render_scene(self, state: tuple[np.ndarray, np.ndarray, np.ndarray]) -> dict[str, np.ndarray]:
        """The cameras' images of a `scene_state()`, rendered from a private MjData (the
        simulation may have moved on), identical to rendering at the time the state was taken.
        Observations render this way too: after `mj_step` MuJoCo's body poses are those from the
        start of the step, one physics step behind `qpos`; here they are computed from `qpos`, so
        the images show the joints of `agent_pos`."""
        if self._renderer is None:
            self._renderer = make_renderer(self.model, *self.image_size)
            self._scene_data = mujoco.MjData(self.model)
        return render_cameras(self._renderer, self.model, self._scene_data, state, self.cameras)

    def render(self):
        if self.render_mode == "rgb_array":
            return self.render_scene(self.scene_state())[self.cameras[0]]
        if self.render_mode == "human":
            if self._viewer is None and not display_available():
                # MuJoCo's viewer would end the whole process ("could not initialize GLFW")
                if not self._warned_no_display:
                    warnings.warn("render_mode='human' opens MuJoCo's viewer, which needs a display (none here: "
                                  "DISPLAY and WAYLAND_DISPLAY are unset); nothing is shown. Use "
                                  "render_mode='rgb_array' for images.", RuntimeWarning, stacklevel=2)
                    self._warned_no_display = True
                return None
            viewer = self._viewer
            if viewer is None:
                import mujoco.viewer  # MuJoCo's viewer (GLFW): only where a window is asked for

                viewer = self._viewer = mujoco.viewer.launch_passive(self.model, self.data)
                with viewer.lock():  # the box's see-through look, as the overview camera has it
                    set_groups(viewer.opt, camera_groups("overview"))
            viewer.sync()
        return None

    def close(self):
        self.runtime.close()
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None


class EnvView:
    """An environment's `TaskView` (see `roboscope_gym.tasks.base`): read-only, arrays copied."""

    __slots__ = ("_env",)

    def __init__(self, env: RoboScopeEnv):
        self._env = env

    @property
    def model(self) -> mujoco.MjModel:
        return self._env.runtime.twin.model

    @property
    def data(self) -> mujoco.MjData:
        return self._env.runtime.twin.data

    @property
    def cfg(self) -> RoboScopeConfig:
        return self._env.cfg

    @property
    def dt(self) -> float:
        return self._env.dt

    @property
    def time(self) -> float:
        return self._env.runtime.elapsed

    @property
    def image_size(self) -> tuple[int, int]:
        return self._env.image_size

    def port(self, arm: int) -> np.ndarray:
        return self._env.runtime.system.ports[arm].copy()

    def tool_tip(self, arm: int) -> np.ndarray:
        return self._env.runtime.tool_tip(arm)

    def tool_axis(self, arm: int) -> np.ndarray:
        return self._env.runtime.tool_axis(arm)

    def jaw_angle(self, arm: int) -> float:
        return self._env.runtime.jaw_angle(arm)

    def tip_target(self, arm: int) -> np.ndarray:
        return self._env.runtime.system.targets[arm].tip.copy()

    def roll_target(self, arm: int) -> float:
        return float(self._env.runtime.system.targets[arm].roll)

    def speed(self, arm: int) -> float:
        return self._env.runtime.system.speeds[arm].value


def action_bounds(system, mode: str) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of the 10-number action in `mode` (`rcm.action.ACTION_MODES`), both tools:
    "rate": [-1, 1]; "absolute": per tool the insertion range (`ControlConfig.min_insertion` to
    `max_insertion`, m), each pivot angle within the tilt cone's half angle (`max_tilt`, rad; the
    cone itself, a circle, is kept by the target's limits), the roll that wrist 3's range less its
    clearance allows from the start pose (rad, `RCMSystem.roll_bounds` at home; narrower where
    the wrist has turned, kept by the roll limit), the jaw opening [0, 1]; "delta": plus or minus
    each absolute range's width. The targets' own limits (box, tilt cone, insertion, roll) apply
    to every goal after these bounds."""
    if mode == "rate":
        return -np.ones(ACTION_DIM), np.ones(ACTION_DIM)
    c = system.cfg.control
    system.reset()  # the start pose (control only; the env's reset starts every episode again)
    lo, hi = np.empty((2, TOOL_DOF)), np.empty((2, TOOL_DOF))
    for i in range(2):
        r_lo, r_hi = system.roll_bounds(i)
        lo[i] = (c.min_insertion, -c.max_tilt, -c.max_tilt, r_lo, 0.0)
        hi[i] = (c.max_insertion, c.max_tilt, c.max_tilt, r_hi, 1.0)
    if mode == "delta":
        return -(hi - lo).ravel(), (hi - lo).ravel()
    return lo.ravel(), hi.ravel()
