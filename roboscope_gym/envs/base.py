"""The Gymnasium environment over the RoboScope twin, one class for every task.

The action is the shared 10-number tool command (`rcm.action`), normalised to [-1, 1]; each
environment step runs `ticks_per_step` control ticks (5 at 125 Hz in a 25 Hz step by default)
through the RCM controller and the safety guard, each followed by its share of MuJoCo physics.
The environment never knows what produced the action.

Observations follow LeRobot's conventions (as gym-aloha does): ``agent_pos`` is the float32 joint
positions of both arms (12, rad) and both jaws (2, rad); ``environment_state`` is the task's
object state; ``pixels`` is a dict of uint8 H x W x 3 camera images. `obs_type`:
``state`` -> {agent_pos, environment_state}; ``pixels`` -> {pixels}; ``pixels_agent_pos`` ->
{pixels, agent_pos}. In simulation ``env.unwrapped.model`` / ``.data`` are MuJoCo's.

For learners: ``tools="left"`` / ``"right"`` / ``"task"`` exposes only some tools (a 5-number
action per tool, their joints in `agent_pos`; the others hold still), ``velocities=True`` adds
joint and tip velocities to `agent_pos`, and ``info["reward_terms"]`` has the reward by component.
The defaults (both tools, positions only) are what `roboscope record` records.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from roboscope_gym.display import display_available
from roboscope_gym.backends.sim import SimBackend, contact_forces, geom_owners
from roboscope_gym.config import ARM_NAMES, DEFAULT, JOINT_NAMES, RoboScopeConfig
from roboscope_gym.hardware.errors import HardwareError
from roboscope_gym.model.cameras import LENS_SOURCE, SceneRenderer, camera_groups, scene_option, set_groups
from roboscope_gym.model.scene import build_model
from roboscope_gym.rcm import geometry as geo
from roboscope_gym.rcm.action import ACTION_DIM, ACTION_NAMES, TOOL_DOF, ActionError
from roboscope_gym.rcm.controllers import DEFAULT_CONTROLLER
from roboscope_gym.rcm.system import RCMSystem, checked_action
from roboscope_gym.safety import WATCHDOG_RULE, SafetyEvent, SafetyRule
from roboscope_gym.tasks import make_task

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
        names += [*(f"{a}.{j}.vel" for a in arms for j in JOINT_NAMES), *(f"{a}.tip_vel.{c}" for a in arms for c in "xyz")]
    return tuple(names)


#: names of the default `agent_pos`: both arms' joints (UR's names, rad), then both jaws (rad per jaw)
AGENT_POS_NAMES: tuple[str, ...] = agent_pos_names()
AGENT_POS_DIM = len(AGENT_POS_NAMES)


def resolve_tools(tools: str, task) -> tuple[int, ...]:
    """The tool indices an env with ``tools=`` exposes (see `TOOL_CHOICES`)."""
    if tools == "both":
        return (0, 1)
    if tools in ARM_NAMES:
        return (ARM_NAMES.index(tools),)
    if tools == "task":
        return tuple(sorted(task.tools()))
    raise ValueError(f"unknown tools {tools!r}; choose one of {list(TOOL_CHOICES)}")


#: backends: the MuJoCo simulation, or the real UR3s through ur_rtde (`backends.ur`, a rig file)
BACKENDS = ("sim", "ur")
#: rule names of the ur backend's own events: the twin's check of a command before it is sent, and
#: a hardware stop (fault, stale link, divergence)
TWIN_RULE, HARDWARE_RULE = "twin", "hardware"


def _rig(backend: str, rig):
    """The rig (`roboscope_gym.rig.Rig`, loaded from a path) the ur backend needs, None on sim."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose one of {list(BACKENDS)}")
    if backend == "sim":
        if rig is not None:
            raise ValueError("rig= is for backend='ur' (the real arms); the sim backend builds the twin from cfg")
        return None
    if rig is None:
        raise ValueError("backend='ur' needs rig=: the trainer's rig file (a template: `roboscope rig init rig.toml`)")
    from roboscope_gym.rig import Rig, load_rig

    return rig if isinstance(rig, Rig) else load_rig(rig)


#: what a measured safety stop does to the episode: end it (truncated), or go on with a penalty
SAFETY_STOP_MODES = ("truncate", "penalty")
CAMERAS = ("endoscope", "stereo_left", "stereo_right", "overview", "endoscope_fisheye")
#: a simulation this far out of bounds is unstable (rad/s, m/s)
_MAX_QVEL = 1e3
_BAD_WARNINGS = (int(mujoco.mjtWarning.mjWARN_BADQACC), int(mujoco.mjtWarning.mjWARN_BADQVEL),
                 int(mujoco.mjtWarning.mjWARN_BADQPOS))


def pose_scene(model: mujoco.MjModel, data: mujoco.MjData, state: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
    """Pose `data` as a `RoboScopeEnv.scene_state()` for rendering: what the cameras see follows
    from qpos and the mocap bodies by kinematics."""
    data.qpos[:], data.mocap_pos[:], data.mocap_quat[:] = state
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)


def make_renderer(model: mujoco.MjModel, height: int, width: int) -> SceneRenderer:
    """A renderer for `render_cameras` whose offscreen framebuffer is just its image size
    (`roboscope_gym.model.cameras.SceneRenderer`: faster on Mesa; it also draws the fisheye)."""
    return SceneRenderer(model, height, width)


def render_cameras(renderer: mujoco.Renderer, model: mujoco.MjModel, data: mujoco.MjData, state: tuple,
                   cameras: tuple[str, ...]) -> dict[str, np.ndarray]:
    """The `cameras`' images (uint8 H x W x 3) of a scene state, posed into `data` and drawn by
    `renderer` (both owned by the caller's thread). Each camera draws its own geom groups
    (`roboscope_gym.model.cameras.scene_option`: the box is opaque from the cameras inside it and
    see-through from the overview). A lens camera (``endoscope_fisheye``) renders its wide source
    pinhole with the renderer's lens renderer and remaps it; that needs a `make_renderer` renderer."""
    pose_scene(model, data, state)
    images = {}
    for cam in cameras:
        source = LENS_SOURCE.get(cam)
        if source is None:
            renderer.update_scene(data, camera=cam, scene_option=scene_option(cam))
            images[cam] = renderer.render().copy()
            continue
        if not isinstance(renderer, SceneRenderer):
            raise TypeError(f"camera {cam!r} needs a renderer from make_renderer, got {type(renderer).__name__}")
        lens, wide = renderer.lens(cam)
        wide.update_scene(data, camera=source, scene_option=scene_option(cam))
        lens.set_frustum(wide.scene)
        images[cam] = lens.apply(wide.render())
    return images


class ResetNeeded(RuntimeError):
    """The environment was stepped before its first `reset` (a fresh or unpickled env)."""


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


class RoboScopeEnv(gym.Env, EzPickle):
    """One training task on the twin; see the module docstring and `docs/tasks.md`.

    Rates: `control_rate_hz` and `env_rate_hz` (default: `cfg.control`'s 125 and 25 Hz) replace
    those of `cfg`, and everything derives from the result (`self.cfg`): the control period, the
    ticks per step (`ticks_per_step`), the step (`dt`), `metadata["render_fps"]` and the cut-off in
    steps (`max_episode_steps`). `speed` is the tools' starting speed setting (one number, or a
    (left, right) pair, in the slider's range). `safety_rules` are extra `SafetyRule`s the guard
    runs after its own. Every control tick the measured state is judged too (`safety.measured`:
    the actual shaft's RCM error, following error, joint limits, the force on each tool); a
    measured stop halts the tools and, by `safety_stop`, ends the episode ("truncate", the
    default) or costs `safety_penalty` reward ("penalty"), with the event in
    ``info["safety_stop"]``."""

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": DEFAULT.control.fps}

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
    ):
        EzPickle.__init__(self, task=task, obs_type=obs_type, render_mode=render_mode, cameras=cameras,
                          image_size=image_size, controller=controller, env_rate_hz=env_rate_hz,
                          control_rate_hz=control_rate_hz, speed=speed, task_kwargs=task_kwargs, cfg=cfg,
                          safety_rules=tuple(safety_rules), safety_stop=safety_stop, safety_penalty=safety_penalty,
                          tools=tools, velocities=velocities, backend=backend,
                          rig=str(rig.path) if getattr(rig, "path", None) is not None else rig)
        if not isinstance(velocities, bool):
            raise ValueError(f"velocities must be True or False, got {velocities!r}")
        if safety_stop not in SAFETY_STOP_MODES:
            raise ValueError(f"unknown safety_stop {safety_stop!r}; choose one of {list(SAFETY_STOP_MODES)}")
        if not (isinstance(safety_penalty, int | float) and np.isfinite(safety_penalty) and safety_penalty >= 0):
            raise ValueError(f"safety_penalty must be a finite number >= 0 (subtracted from the reward), got {safety_penalty!r}")
        if obs_type not in OBS_TYPES:
            raise ValueError(f"unknown obs_type {obs_type!r}; choose one of {list(OBS_TYPES)}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; choose one of {self.metadata['render_modes']} or None")
        cameras = _cameras(cameras, allow_none="pixels" not in OBS_KEYS[obs_type])
        self.image_size = _image_size(image_size)
        rig = _rig(backend, rig)
        if rig is not None:
            # the twin is built where the rig says things are; the rig sets the servo rate
            if control_rate_hz is not None and control_rate_hz != rig.robot.rate_hz:
                raise ValueError(f"control_rate_hz={control_rate_hz} but the rig's controllers servo at "
                                 f"{rig.robot.rate_hz:g} Hz ([robot] rate_hz): leave control_rate_hz out on the ur backend")
            cfg = rig.config(cfg)
        cfg = cfg.with_rates(control_rate_hz, env_rate_hz)  # checks the rates
        #: the training task's logic (objects, reward, success); `task` is its name and
        #: `task_description` its instruction, as LeRobot's environments have them
        self.exercise = make_task(task, **(task_kwargs or {}))
        self.task = self.exercise.name
        #: the tools this env exposes (0 left, 1 right): its action is 5 numbers per tool, in this
        #: order, and `agent_pos` holds these tools' joints; a tool left out holds still (its
        #: command is zero)
        self.tool_ids = resolve_tools(tools, self.exercise)
        #: `agent_pos` also holds the joints' and tips' velocities
        self.velocities = velocities
        #: the configuration this env runs: every rate and duration derives from `cfg.control`
        self.cfg = cfg
        self.obs_type = obs_type
        #: a measured violation (`safety.measured`): "truncate" ends the episode, "penalty"
        #: subtracts `safety_penalty` from the step's reward; either way the tools stop and
        #: ``info["safety_stop"]`` says why
        self.safety_stop = safety_stop
        self.safety_penalty = float(safety_penalty)
        self._stop_event: SafetyEvent | None = None
        self.render_mode = render_mode
        self.cameras = cameras
        self.ticks_per_step = cfg.control.ticks_per_step
        self.dt = cfg.control.env_dt
        self.metadata = {**self.metadata, "render_fps": cfg.control.fps}
        self.system = RCMSystem(controller, cfg, rules=safety_rules)
        self.system.set_speed(speed)  # one owner of speed: the system's per-tool settings
        #: the MuJoCo twin: the simulation itself on the sim backend; on the ur backend the twin
        #: that mirrors the real arms' actual joints and predicts each command before it is sent
        self.sim = SimBackend(cfg, build_model(cfg, objects=self.exercise.objects_xml()))
        #: "sim" or "ur"; on "ur", `robot` is the `UrBackend` (the real arms, or the stand-in)
        self.backend = backend
        self.rig = rig
        self.robot = None
        #: the hardware fault that stopped the tools this episode (`HardwareError`), or None
        self.hardware_fault = None
        #: per tick on the ur backend: the largest joint difference between the twin's prediction and
        #: the actual state beyond the last two periods' commanded motion (rad; `_robot_tick`)
        self.divergence = 0.0
        self._cmd_step = np.zeros((2, 6))  # |this period's command - the last|, per joint (rad)
        self._cmd_step_before = np.zeros((2, 6))  # the period before's
        self._wrist_force = np.zeros((2, 3))
        if rig is not None:
            from roboscope_gym.backends.ur import UrBackend

            self.robot = UrBackend(rig, cfg, objects_xml=self.exercise.objects_xml())
        self.action_space = spaces.Box(-1.0, 1.0, (TOOL_DOF * len(self.tool_ids),), np.float32)
        self._agent_names = agent_pos_names(self.tool_ids, velocities)
        self._tip_vel = np.zeros((2, 3))
        self._step_tips = np.zeros((2, 3))
        agent = spaces.Box(-np.inf, np.inf, (len(self._agent_names),), np.float32)
        env_state = spaces.Box(-np.inf, np.inf, (self.exercise.state_size(),), np.float32)
        h, w = self.image_size
        pixels = spaces.Dict({c: spaces.Box(0, 255, (h, w, 3), np.uint8) for c in cameras})
        parts = {"agent_pos": agent, "environment_state": env_state, "pixels": pixels}
        self.observation_space = spaces.Dict({k: parts[k] for k in OBS_KEYS[obs_type]})
        self._renderer: mujoco.Renderer | None = None
        self._viewer = None
        self._warned_no_display = False
        self.elapsed = 0.0
        #: this step's safety events (every warning, clip and stop, as `SafetyEvent`s)
        self.events: list[SafetyEvent] = []
        #: this step's peak squared force on each tool (N^2): row 0 from the port, row 1 from everything else
        self._force_peak = np.zeros((2, 2))
        self._jaw_owner: np.ndarray | None = None
        self._scene_data: mujoco.MjData | None = None
        self._needs_reset = True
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
    def observation_names(self) -> dict[str, tuple[str, ...]]:
        """Element names of the vector observations (Gymnasium's Box has no names): `agent_pos`
        and the task's `environment_state`; units in docs/tasks.md."""
        return {"agent_pos": self._agent_names, "environment_state": tuple(self.exercise.state_names())}

    @property
    def action_names(self) -> tuple[str, ...]:
        """Names of the action's elements (`rcm.action.ACTION_NAMES`, for the exposed tools)."""
        return tuple(ACTION_NAMES[TOOL_DOF * k + j] for k in self.tool_ids for j in range(TOOL_DOF))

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
        return int(round(self.exercise.cutoff_time / self.dt))

    @property
    def task_description(self) -> str:
        """The instruction for a trainee or a language-conditioned policy."""
        return self.exercise.description

    @property
    def model(self) -> mujoco.MjModel:
        return self.sim.model

    @property
    def data(self) -> mujoco.MjData:
        return self.sim.data

    def tool_tip(self, arm: int) -> np.ndarray:
        """Simulated tool-tip position of arm 0 (left) or 1 (right), world frame (m)."""
        return self.sim.data.site_xpos[self.sim.index[arm].tip_site].copy()

    def tool_axis(self, arm: int) -> np.ndarray:
        """Unit vector along the simulated shaft, toward the tip (world)."""
        return self.sim.data.site_xmat[self.sim.index[arm].flange_site].reshape(3, 3)[:, 2].copy()

    def tool_forces(self) -> np.ndarray:
        """(2, 3) contact force (N, world frame) that everything else exerts on each tool's jaws:
        what a Touch device renders as force feedback."""
        if self.robot is not None:
            # the real arms: the wrist's force reading (the TCP force, less its value at the episode's
            # start, low-passed; world frame), which the Touch device scales and clamps as in the sim
            return self._wrist_force.copy()
        if self._jaw_owner is None:  # per geom: the tool whose jaw it is, or -1
            self._jaw_owner = geom_owners(self.model, ("jaw_a", "jaw_b"))
        return contact_forces(self.model, self.data, self._jaw_owner)

    def jaw_angle(self, arm: int) -> float:
        return float(self.sim.data.qpos[self.sim.index[arm].jaw_qpos[0]])

    # --- Gymnasium API -------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        q0 = self.system.reset()
        for t in self.system.targets:
            t.opening = 0.0
        if self.robot is not None:
            # the tools return to the start through their ports (servoJ through the RCM controller);
            # control starts from where they are
            q0 = self.system.reset(self.robot.home(self.system, q0).q)
            self.hardware_fault = None
            self._cmd_step[:] = 0.0
            self._cmd_step_before[:] = 0.0
            self._wrist_force[:] = 0.0
        self.sim.reset(q0)
        self.exercise.reset(self.view, self.np_random)
        mujoco.mj_forward(self.model, self.data)
        if self.robot is not None and self.robot.world is not None:
            self.robot.world.set_up_like(self.sim)  # the stand-in's box set up as the task's layout
        self.elapsed = 0.0
        self.events = []
        self._force_peak[:] = 0.0
        self._tip_vel[:] = 0.0
        self._stop_event = None
        self._needs_reset = False
        self.exercise.reward_terms = {}
        return self.observation(), self._info(False)

    def step(self, action):
        a, clips = checked_action(self.full_action(action), self.system.ticks)
        self.begin_step(clips)
        unstable = ""
        for _ in range(self.ticks_per_step):
            unstable = self.control_tick(a)
            if unstable:
                break
        return self.end_step(unstable)

    # --- the per-tick entry of the teleoperation loop (`step` is these three) -----------------

    def begin_step(self, events: Sequence[SafetyEvent] = ()) -> None:
        """Start an environment step: its safety events start with `events` (e.g. the action's
        clips)."""
        if self._needs_reset:
            raise ResetNeeded(f"call reset() before stepping this {type(self).__name__} ({self.task}): a new or "
                              "unpickled environment has no episode yet")
        self.events = list(events)
        self._force_peak[:] = 0.0
        self._step_tips[:] = (self.tool_tip(0), self.tool_tip(1))  # for the tips' velocities (a few us)

    def control_tick(self, action: np.ndarray, speed=None, stop: bool = False) -> str:
        """One control tick (the controller, the guard and the period's physics) for the 10-D
        `action` at the tools' speed settings, or at `speed` (one number or a (left, right) pair,
        which becomes the setting: replay). `stop` first halts both tools where they are (the
        teleoperation watchdog). Returns the instability reason, or "" when all is well. A step is
        `begin_step`, `ticks_per_step` of these, then `end_step`."""
        if self.robot is not None:
            return self._robot_tick(action, speed, stop)
        if stop:
            self.system.stop()
        res = self.system.tick(action, speed)
        if res.events:
            self.events.extend(res.events)
        self.sim.send(res.q, res.qd, res.jaw)
        unstable = self._diverged()  # MuJoCo's own divergence flags: cheap, every tick
        if not unstable:
            state = self.sim.read()
            # the step's force peaks per tool, on the port and on everything else (`assessment`),
            # kept squared: the root is taken once per step, in `assessment_sample`
            rest = state.force - state.force_port
            np.maximum(self._force_peak[0], np.einsum("ij,ij->i", state.force_port, state.force_port),
                       out=self._force_peak[0])
            np.maximum(self._force_peak[1], np.einsum("ij,ij->i", rest, rest), out=self._force_peak[1])
            self._judge_measured(state.q, state.force)
        return unstable

    def _judge_measured(self, q: np.ndarray, force: np.ndarray) -> None:
        """The measured rules on the actual state (`RCMSystem.observe`): their events join the
        step's, the first stop is kept for `end_step`."""
        seen = self.system.observe(q, force)
        if seen is not None and seen.events:
            self.events.extend(seen.events)
            if self._stop_event is None and seen.stopped.any():
                self._stop_event = next(e for e in seen.events if e.level == "stop")

    def _robot_tick(self, action: np.ndarray, speed, stop: bool) -> str:
        """`control_tick` on the ur backend, in the order of a real-time loop: the period starts
        (`begin_period`: ur_rtde's waitPeriod / initPeriod); the arms' actual state is read (it
        reflects the commands up to the last period's: a state packet is one controller period
        old) and compared with what the twin predicted for it (the divergence); the twin is set to
        it (it mirrors the real arms) and the measured rules judge it; then the command path runs
        as on the sim (its guard checks the command on the twin's geometry: collisions, limits,
        RCM, reach, tilt), the twin predicts the period and its predicted tool forces are judged
        before anything is sent, and the command goes to both arms. A hardware fault or a
        divergence stops both tools and ends the episode (`end_step`: truncated,
        ``info["hardware_stop"]``)."""
        robot = self.robot
        if self.hardware_fault is not None:
            robot.begin_period()  # stopped: the rest of the step's periods pass with the tools held
            return ""
        try:
            robot.begin_period()
            state = robot.read()
        except HardwareError as e:
            self._hardware_stop(e)
            return ""
        # the twin's prediction of this state, less twice the commanded motion of the last two
        # periods: the state packet may reflect anything from before the last command to a period
        # past it (the controller's cycle and the host's are not in phase, and a controller that
        # gets no new target in a period goes on at the last rate, as servoJ's lookahead does; an
        # arm told to hold is still slowing from the period before): no divergence
        gap = np.abs(self.sim.arm_q() - state.q) - 2.0 * np.maximum(self._cmd_step, self._cmd_step_before)
        self.divergence = float(max(gap.max(), 0.0))
        if self.divergence > robot.settings.divergence_rad:
            k, j = np.unravel_index(int(np.argmax(gap)), gap.shape)
            self._hardware_stop(HardwareError(
                "divergence", f"the {ARM_NAMES[k]} arm's joint {JOINT_NAMES[j]} is {gap[k, j]:.4f} rad from where the "
                f"twin predicted (at most {robot.settings.divergence_rad:g} rad: divergence_rad in the rig file); both "
                "tools stopped. Something the twin does not know of may block the arm, or the rig file's base or TCP "
                "is off.", ARM_NAMES[k]))
            return ""
        self.sim.set_arms(state.q, state.qd)  # the twin mirrors the real arms
        self._wrist_force = state.force
        # the wrist force cannot tell the port's part from the rest: the port's peak is unknown (NaN)
        np.maximum(self._force_peak[1], np.einsum("ij,ij->i", state.force, state.force), out=self._force_peak[1])
        self._force_peak[0] = np.nan
        self._judge_measured(state.q, state.force)
        if stop:
            self.system.stop()
        res = self.system.tick(action, speed)
        if res.events:
            self.events.extend(res.events)
        self.sim.keep()
        self.sim.send(res.q, res.qd, res.jaw)  # the twin's prediction of this period
        q_cmd, qd_cmd = res.q, res.qd
        pred = self.sim.read()
        worst = np.einsum("ij,ij->i", pred.force, pred.force)
        limit = self.cfg.safety.force_stop
        if (worst > limit * limit).any():
            k = int(np.argmax(worst))
            q_cmd, qd_cmd = robot.last_sent, np.zeros_like(res.qd)
            self.system.hold_at(q_cmd)  # the command is not sent: both tools hold their last sent command
            # the twin predicts what the arms will do instead (the next period's divergence is
            # measured against it: the prediction of the command not sent would read as one)
            self.sim.take_back()
            self.sim.send(q_cmd, qd_cmd, res.jaw)
            self.events.append(SafetyEvent(TWIN_RULE, ARM_NAMES[k], "stop", float(np.sqrt(worst[k])), limit,
                                           f"the twin predicts {np.sqrt(worst[k]):.1f} N on the {ARM_NAMES[k]} tool (> "
                                           f"{limit:g} N): the command was not sent; both tools held", self.system.ticks))
        self._cmd_step_before = self._cmd_step
        self._cmd_step = np.abs(q_cmd - robot.last_sent)
        try:
            robot.send(q_cmd, qd_cmd, res.jaw)
        except HardwareError as e:
            self._hardware_stop(e)
        return ""

    def restart_periods(self) -> None:
        """On the ur backend: the next control period starts the periods' schedule afresh (the
        teleoperation loop anchors its own schedule and calls this, so the two agree)."""
        if self.robot is not None:
            self.robot.restart_periods()

    def _hardware_stop(self, e: HardwareError) -> None:
        """Stop both tools now (`UrBackend.halt`, which keeps the fault until the recovery) and keep
        the fault for `end_step`."""
        self.robot.halt(e)
        self.system.stop()
        if self.hardware_fault is None:
            self.hardware_fault = e
            # the event's message is short (the window's line); info["hardware_stop"] has it whole
            where = f"the {e.arm} arm" if e.arm else "the arms"
            self.events.append(SafetyEvent(HARDWARE_RULE, e.arm or "both", "stop", float("nan"), float("nan"),
                                           f"{e.reason.replace('_', ' ')} on {where}: both tools stopped "
                                           "(what to do: the recorder's prompt, or info['hardware_stop'])",
                                           self.system.ticks))

    def recover(self, guide=None) -> None:
        """The guided recovery after a hardware stop (`UrBackend.recover`); `guide` shows each
        step and waits for the user (default: the terminal). Then `reset` works again."""
        if self.robot is None:
            raise RuntimeError("recover() is for the ur backend: the simulation has no hardware to recover")
        from roboscope_gym.hardware.recovery import TerminalGuide

        self.robot.recover(guide or TerminalGuide())
        self.hardware_fault = None

    def note(self, event: SafetyEvent) -> None:
        """Add an event from outside the command path to this step's (the loop's watchdog)."""
        self.events.append(event)

    @property
    def ticks(self) -> int:
        """Control ticks since the episode's reset."""
        return self.system.ticks

    @property
    def task_event_kinds(self) -> tuple[str, ...]:
        """The kinds of task event (``info["task_events"]``: drops, placements, touches...) this
        env's task reports (`Task.event_kinds`)."""
        return tuple(self.exercise.event_kinds)

    @property
    def safety_rules(self) -> tuple[str, ...]:
        """Names of every rule this env's events can come from (the guard's, the system's own and
        the teleoperation loop's watchdog), in a fixed order: what a recording stores per tick."""
        extra = (TWIN_RULE, HARDWARE_RULE) if self.robot is not None else ()
        return (*self.system.rule_names, WATCHDOG_RULE, *extra)

    # --- speed: one setting per tool, owned by the system --------------------------------------

    @property
    def speeds(self) -> tuple[float, float]:
        """The tools' speed settings (left, right), in the slider's range."""
        return self.system.speed_values()

    def set_speed(self, speed, arm: int | None = None) -> tuple[float, float]:
        """Set tool `arm`'s speed (None: both, one number or a (left, right) pair); raises
        `ValueError` outside the slider's range. Returns both settings."""
        return self.system.set_speed(speed, arm)

    def step_speed(self, steps: tuple[int, int]) -> tuple[float, float]:
        """Move each tool's speed by whole speed steps (the speed keys), stopping at the range's
        ends. Returns both settings."""
        return self.system.step_speed(steps)

    def end_step(self, unstable: str = "", render: bool = True):
        """Finish the step: reward, success, termination and the observation (the Gymnasium
        5-tuple), or a clean truncation when the simulation became unstable. `render=False`
        leaves the cameras out of the observation (see `observation`)."""
        unstable = unstable or self._instability()  # the state itself: once per step
        self.elapsed += self.dt
        self._tip_vel[:] = ((self.tool_tip(0), self.tool_tip(1)) - self._step_tips) / self.dt
        if unstable and self.robot is not None:
            self._hardware_stop(HardwareError("twin_unstable", f"the twin became unstable ({unstable}): it can check "
                                              "no command; both tools stopped"))
        if unstable:
            # end the episode cleanly: a finite observation, no reward, the reason in info
            self.sim.reset(self.system.q)
            obs = self.observation()
            info = self._info(False)
            info["instability"] = unstable
            return obs, 0.0, False, True, info
        reward = float(self.exercise.update(self.view))
        success = bool(self.exercise.success(self.view))
        terminated = bool(self.exercise.done(self.view))
        info = self._info(success)
        truncated = False
        stop, self._stop_event = self._stop_event, None
        if self.hardware_fault is not None:
            # the real arms stopped (a fault, a stale link, a divergence): the episode ends here
            info["hardware_stop"] = self.hardware_fault.to_dict()
            truncated = not terminated
        if stop is not None:
            # a measured violation: the tools were stopped; never silent
            info["safety_stop"] = stop.to_dict()
            if self.safety_stop == "truncate":
                truncated = not terminated
            else:
                reward -= self.safety_penalty
        return self.observation(render), reward, terminated, truncated, info

    def _diverged(self) -> str:
        counts = self.data.warning.number  # a view of MjData's counters (every tick: kept cheap)
        for w in _BAD_WARNINGS:  # MuJoCo resets a diverged simulation and counts it here
            if counts[w] > 0:
                return f"MuJoCo reported {mujoco.mjtWarning(w).name} (the simulation diverged)"
        return ""

    def _instability(self) -> str:
        """The state itself (MuJoCo's divergence flags are read every tick by `control_tick`)."""
        d = self.data
        v = float(np.abs(d.qvel).max())  # NaN fails the comparison below
        if not v <= _MAX_QVEL or not np.isfinite(d.qpos).all():
            return f"simulation state not finite or too fast (|qvel| max {v:.3g}): an exploding contact"
        return ""

    def _info(self, success: bool) -> dict:
        rcm = np.array([self._sim_rcm(k) for k in range(2)])
        return {
            "is_success": success,
            "rcm_error": rcm,
            "safety_events": list(self.events),
            "metrics": self.exercise.metrics(self.view),
            "time": self.elapsed,
            "assess": self.assessment_sample(rcm),
            "task_events": self.exercise.take_events(),
            #: the step's reward by component (`Task.reward`; empty after a reset)
            "reward_terms": dict(self.exercise.reward_terms),
        }

    def assessment_sample(self, rcm: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """What the skill metrics need of this step, measured after it (`roboscope_gym.assessment`):
        both tools' tips and shaft axes (2 x 3, world, m), jaw angles (2, rad), RCM errors (2, m)
        and the step's peak force on each tool from its port and from everything else (2 each, N,
        the maximum over the step's control ticks). The recorder stores them per frame."""
        if rcm is None:
            rcm = np.array([self._sim_rcm(k) for k in range(2)])
        return {
            "tip": np.array([self.tool_tip(0), self.tool_tip(1)]),
            "axis": np.array([self.tool_axis(0), self.tool_axis(1)]),
            "jaw": np.array([self.jaw_angle(0), self.jaw_angle(1)]),
            "rcm_error": rcm,
            "force_port": np.sqrt(self._force_peak[0]),
            "force_tissue": np.sqrt(self._force_peak[1]),
        }

    def _sim_rcm(self, arm: int) -> float:
        idx = self.sim.index[arm]
        R = self.data.site_xmat[idx.flange_site].reshape(3, 3)
        port = self.system.ports[arm]
        return float(geo.rcm_error(R, self.data.site_xpos[idx.flange_site], port))

    def agent_pos(self) -> np.ndarray:
        """The exposed tools' joints and jaws (and, with `velocities`, joint and tip velocities),
        float32, named by `observation_names["agent_pos"]`."""
        return self.agent_pos_for(self.tool_ids, self.velocities)

    def agent_pos_for(self, tool_ids: tuple[int, ...] = (0, 1), velocities: bool = False) -> np.ndarray:
        """`agent_pos` as an env with these options would give it now (`agent_pos_names`): what a
        policy trained on other options than this env's sees (the learned assistance)."""
        s = self.sim.read()
        if tuple(tool_ids) == (0, 1) and not velocities:
            return np.concatenate([s.q.ravel(), s.jaw]).astype(np.float32)
        k = list(tool_ids)
        parts = [s.q[k].ravel(), s.jaw[k]]
        if velocities:
            parts += [s.qd[k].ravel(), self._tip_vel[k].ravel()]
        return np.concatenate(parts).astype(np.float32)

    def environment_state(self) -> np.ndarray:
        """The task's object state (float32, `environment_state` of the observation)."""
        return np.asarray(self.exercise.observe(self.view), dtype=np.float32)

    def observation(self, render: bool = True) -> dict:
        """The observation now; with `render=False` the cameras are left out (``pixels`` absent)
        and can be rendered later from `scene_state()` with `render_scene` (the teleoperation
        loop renders in the slack between control ticks)."""
        keys = OBS_KEYS[self.obs_type]
        obs: dict[str, Any] = {}
        if "pixels" in keys and render:
            obs["pixels"] = self.render_scene(self.scene_state())
        if "agent_pos" in keys:
            obs["agent_pos"] = self.agent_pos()
        if "environment_state" in keys:
            obs["environment_state"] = self.environment_state()
        return obs

    def scene_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What the cameras see, as a copy: (qpos, mocap_pos, mocap_quat). Everything else a
        rendering needs follows from these by kinematics (the model is shared)."""
        d = self.data
        return d.qpos.copy(), d.mocap_pos.copy(), d.mocap_quat.copy()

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
            if self._viewer is None:
                import mujoco.viewer

                self._viewer = mujoco.viewer.launch_passive(self.model, self.data)
                with self._viewer.lock():  # the box's see-through look, as the overview camera has it
                    set_groups(self._viewer.opt, camera_groups("overview"))
            self._viewer.sync()
        return None

    def close(self):
        if self.robot is not None:
            self.robot.close()
            self.robot = None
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
        return self._env.sim.model

    @property
    def data(self) -> mujoco.MjData:
        return self._env.sim.data

    @property
    def cfg(self) -> RoboScopeConfig:
        return self._env.cfg

    @property
    def dt(self) -> float:
        return self._env.dt

    @property
    def time(self) -> float:
        return self._env.elapsed

    @property
    def image_size(self) -> tuple[int, int]:
        return self._env.image_size

    def port(self, arm: int) -> np.ndarray:
        return self._env.system.ports[arm].copy()

    def tool_tip(self, arm: int) -> np.ndarray:
        return self._env.tool_tip(arm)

    def tool_axis(self, arm: int) -> np.ndarray:
        return self._env.tool_axis(arm)

    def jaw_angle(self, arm: int) -> float:
        return self._env.jaw_angle(arm)

    def tip_target(self, arm: int) -> np.ndarray:
        return self._env.system.targets[arm].tip.copy()

    def roll_target(self, arm: int) -> float:
        return float(self._env.system.targets[arm].roll)

    def speed(self, arm: int) -> float:
        return self._env.system.speeds[arm].value
