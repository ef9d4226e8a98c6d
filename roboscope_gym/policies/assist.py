"""Learned assistance for trainees, on a trained policy: shared control, haptic guidance, a ghost tool.

The assistant runs a policy (a stable-baselines3 baseline's folder, a LeRobot checkpoint, or the
scripted ``expert`` as an oracle reference) on the trainee's own env, whatever options that env has
(`LoadedPolicy.observe` builds the policy's observation from it). Each env step:

- ``shared`` (shared control): the command sent is the trainee's blended with the policy's,
  ``(1 - authority) * trainee + authority * policy`` on the motion and roll of each tool, with one
  rule: **the trainee always wins when pushing against the assistant**. A tool whose trainee motion
  command is above `OPPOSE_MIN` and points against the policy's (negative dot product of the
  in / right / up parts) gets the trainee's command alone, unblended. The jaws are the trainee's:
  the assistant never opens or closes them.
- ``haptic`` (haptic guidance on the Touch): a force on the stylus toward the policy's predicted
  path (the point `lookahead_s` ahead on its `forecast`, refreshed every `refresh_s`), ``gain *
  distance`` in the box frame,
  clamped to `haptic_limit` (at most the Touch's continuous force); the command is the trainee's.
  The Touch device renders it added to the contact force (`TouchDevice.feedback`).
- ``ghost``: the policy's next `horizon_s` (1 s) of tool-tip positions (`forecast`: the policy
  rolled out on a private copy of the simulation, refreshed every `refresh_s`), drawn in the
  endoscope view; the command is the trainee's.
- ``off``: nothing: the trainee's command passes as it came, and the policy is never asked (an env
  with assistance off is bit-identical to one without it; a test holds it).

How a trainee takes guidance or a ghost cannot be known from a scripted trainee; the benefit bench
(`bench_assistance`) models it, named as a model: the hand on the stylus is a spring
(`HAND_STIFFNESS`), so a guidance force moves it by force / stiffness, which the Touch's rate
control turns into a command change; a trainee who sees the ghost turns a fraction `GHOST_UPTAKE` of
their motion command toward it. Shared control needs no model: the blend is the command.
"""

from __future__ import annotations

import copy
import math
import pickle
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, cast

import gymnasium as gym
import numpy as np

from roboscope_gym.config import DEFAULT
from roboscope_gym.policies import sb3
from roboscope_gym.policies.sb3 import is_saved_baseline
from roboscope_gym.rcm.action import ACTION_DIM, GRASP, TOOL_DOF, tip_basis
from roboscope_gym.rcm.system import checked_action
from roboscope_gym.tasks import make_expert, resolve_task_name
from roboscope_gym.teleop.device import InputDevice

if TYPE_CHECKING:
    from roboscope_gym.envs.base import RoboScopeEnv

MODES = ("off", "shared", "haptic", "ghost")
#: the code a recording stores per frame for each mode (``assist.mode``)
MODE_CODE = {m: i for i, m in enumerate(MODES)}
#: a trainee motion command (norm of in / right / up, full scale 1) above this that points against
#: the policy's is the trainee pushing against the assistant: it wins outright
OPPOSE_MIN = 0.15
#: the benefit bench's model of a trainee's response (not measured: see the module docstring)
HAND_STIFFNESS = 300.0  # N/m: a relaxed grip on a stylus
GHOST_UPTAKE = 0.3  # fraction of the motion command turned toward the ghost's direction
MOTION = slice(0, 3)


@dataclass(frozen=True)
class Assistance:
    """What assistance is on: `mode` (`MODES`), the `authority` of shared control (0 = the trainee
    alone, 1 = the policy alone), and the guidance's and the ghost's settings."""

    mode: str = "off"
    authority: float = 0.5
    horizon_s: float = 1.0
    refresh_s: float = 0.2
    lookahead_s: float = 0.3
    haptic_gain: float = 100.0  # N/m of distance from the predicted path
    haptic_limit: float = 0.5  # N on the stylus (the Touch's continuous force is 0.88 N)

    def __post_init__(self):
        if self.mode not in MODES:
            raise ValueError(f"unknown assistance mode {self.mode!r}; choose one of {list(MODES)}")
        if not (isinstance(self.authority, int | float) and 0.0 <= self.authority <= 1.0):
            raise ValueError(f"authority must be a number in [0, 1] (0: the trainee alone, 1: the policy alone), "
                             f"got {self.authority!r}")
        limit = DEFAULT.teleop.touch_force_limit
        if not 0.0 < self.haptic_limit <= limit:
            raise ValueError(f"haptic_limit must be in (0, {limit}] N (the Touch's continuous force), got "
                             f"{self.haptic_limit}")
        for name in ("horizon_s", "refresh_s", "lookahead_s", "haptic_gain"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if self.lookahead_s > self.horizon_s:
            raise ValueError(f"lookahead_s ({self.lookahead_s}) must be within horizon_s ({self.horizon_s})")

    def with_mode(self, mode: str) -> Assistance:
        return type(self)(**{**asdict(self), "mode": mode})

    def with_authority(self, authority: float) -> Assistance:
        return type(self)(**{**asdict(self), "authority": float(min(1.0, max(0.0, authority)))})


def blend(trainee: np.ndarray, policy: np.ndarray, authority: float) -> tuple[np.ndarray, np.ndarray]:
    """Shared control: (the command sent, which tools the trainee won outright). Motion and roll
    are blended, the jaws are the trainee's; a tool whose trainee pushes against the policy
    (`OPPOSE_MIN`) gets the trainee's command unchanged."""
    t = np.asarray(trainee, dtype=float).reshape(2, TOOL_DOF)
    p = np.asarray(policy, dtype=float).reshape(2, TOOL_DOF)
    out = (1.0 - authority) * t + authority * p
    out[:, GRASP] = t[:, GRASP]
    won = np.array([np.linalg.norm(t[k, MOTION]) > OPPOSE_MIN and float(t[k, MOTION] @ p[k, MOTION]) < 0.0
                    for k in range(2)])
    out[won] = t[won]
    return np.clip(out.reshape(ACTION_DIM), -1.0, 1.0), won


def blend_text(trainee: np.ndarray, policy: np.ndarray, authority: float) -> str:
    """The window's line in shared control: per tool, who moves it now. A tool whose trainee pushes
    against the assistant is "yours"; otherwise the assistant's and the trainee's shares of the
    blended motion (in / right / up), ``authority x |policy|`` against ``(1 - authority) x |trainee|``;
    "still" where neither moves it (together below 0.5 % of full scale)."""
    t = np.asarray(trainee, dtype=float).reshape(2, TOOL_DOF)
    p = np.asarray(policy, dtype=float).reshape(2, TOOL_DOF)
    _, won = blend(trainee, policy, authority)
    parts = []
    for k, name in enumerate(("left", "right")):
        mine = (1.0 - authority) * float(np.linalg.norm(t[k, MOTION]))
        theirs = authority * float(np.linalg.norm(p[k, MOTION]))
        if won[k]:
            parts.append(f"{name}: yours (against the assistant)")
        elif mine + theirs < 0.005:
            parts.append(f"{name}: still")
        else:
            share = round(100 * theirs / (mine + theirs))
            parts.append(f"{name}: assistant {share} % / you {100 - share} %")
    return f"shared control {authority:.1f}   " + "   ".join(parts)


def guidance_force(path: np.ndarray, tips: np.ndarray, lookahead: int, gain: float, limit: float) -> np.ndarray:
    """(2, 3) force (N, box frame) pulling each tool toward its predicted path: toward the point
    `lookahead` steps ahead on `path` ((steps, 2, 3), m), `gain` N/m, clamped to `limit` N."""
    k = min(lookahead, len(path)) - 1
    f = gain * (path[k] - tips)
    n = np.linalg.norm(f, axis=1, keepdims=True)
    return np.where(n > limit, f * (limit / np.maximum(n, 1e-12)), f)


# --- the policy behind the assistant -----------------------------------------------------------------


class ExpertPolicy:
    """The task's scripted expert as the assistant's policy: an oracle (it reads the task's ground
    truth), for tests and as the reference a learned policy is compared with."""

    name = "expert"

    def __init__(self, task: str):
        self.expert = make_expert(task)
        self._ready = False

    def command(self, env) -> np.ndarray:
        if not self._ready:  # the script starts at the episode's first command
            self.expert.reset(env.view, env.task)
            self._ready = True
        return np.asarray(self.expert(env.view, env.task, None), dtype=float).reshape(ACTION_DIM)

    def reset(self) -> None:
        self._ready = False

    def fork(self):
        """A copy for a forecast's private simulation: the script's state copied (the experts keep
        numbers, never the env), so the copy goes on where this one is."""
        c = copy.copy(self)
        c.expert = copy.deepcopy(self.expert)
        return c


class BaselinePolicy:
    """A stable-baselines3 baseline (`policies.sb3.load_policy`) as the assistant's policy."""

    def __init__(self, path: Path | str):
        self.loaded = sb3.load_policy(path)
        self.name = Path(path).name

    def command(self, env) -> np.ndarray:
        return self.loaded.command(env)

    def reset(self) -> None:
        self.loaded.reset()

    def fork(self):
        return self  # stateless


class CheckpointPolicy:
    """A LeRobot checkpoint (lerobot-train's ``.../pretrained_model``: a policy imitated from
    recordings, such as the expert's demonstrations) as the assistant's policy. It must be
    state-based (the assistant gives it the env's ``agent_pos`` and ``environment_state``, renders
    nothing) and trained on rate actions (shared control blends rate commands; a checkpoint trained
    on absolute or delta targets is refused, `evaluate.resolve_action_mode` says which it is). Its
    inputs are checked against the trainee's env at the first command (`check_policy_fits`), and,
    where the recording it was trained on is on disk, its task against `task`. Observations go
    through LeRobot's `preprocess_observation` and the checkpoint's processors, as in `roboscope
    eval`; an ACT policy's action queue or temporal ensemble is its state between steps."""

    def __init__(self, path: Path | str, task: str):
        # deferred, as evaluate's: the checkpoint checks and LeRobot's loader, only where a checkpoint assists
        from roboscope_gym.checkpoint import load_checkpoint
        from roboscope_gym.policies.evaluate import resolve_action_mode, trained_on

        path = Path(path)
        mode = resolve_action_mode(str(path))
        if mode["action_mode"] != "rate":
            raise ValueError(f"{path} was trained on {mode['action_mode']} actions ({mode['action_mode_from']}): "
                             "shared control blends rate commands, so the assistant takes a checkpoint trained on "
                             "rates (a recording as `roboscope record` writes it, not one converted by `datasets "
                             "convert-actions`)")
        rec = trained_on(path)
        if rec is not None and rec["tasks"] and rec["tasks"] != [task]:
            raise ValueError(f"the assistant's policy {path} was trained on {rec['root']}, a recording of "
                             f"{', '.join(rec['tasks'])}, not {task}")
        self.ckpt = load_checkpoint(path)
        images = [k for k in self.ckpt.cfg.input_features if k.startswith("observation.images.")]
        if images:
            raise ValueError(f"{path / 'config.json'} takes images ({', '.join(images)}); the assistant runs a "
                             "state-based checkpoint (observation.state and observation.environment_state only)")
        self.policy = self.ckpt.policy
        self.name = path.name if path.name != "pretrained_model" else path.parent.name
        self._checked = False

    def command(self, env) -> np.ndarray:
        # deferred with the checkpoint (it pulls in torch and LeRobot); the expert and baselines need neither
        from roboscope_gym.teleop.devices.policy import check_policy_fits, checkpoint_action

        if not self._checked:
            check_policy_fits(self.ckpt, env)
            self._checked = True
        obs = {"agent_pos": np.asarray(env.agent_pos(), np.float32)}
        return checkpoint_action(self.ckpt, env, obs, self.policy).reshape(ACTION_DIM)

    def reset(self) -> None:
        self.policy.reset()

    def fork(self):
        """A copy for a forecast: the policy's module deep-copied with its state between steps (the
        action queue, the ensemble), so the forecast's steps leave the live policy's as they were."""
        c = copy.copy(self)
        c.policy = copy.deepcopy(self.policy)
        return c


def load_policy(source: str | Path, task: str):
    """The assistant's policy: ``"expert"`` (the scripted oracle), a stable-baselines3 baseline's
    folder (``baseline.json`` + ``policy.safetensors``) trained on `task`, or a state-based LeRobot
    checkpoint trained on `task`'s rate actions (`CheckpointPolicy`)."""
    task = resolve_task_name(task)
    if str(source) == "expert":
        return ExpertPolicy(task)
    if is_saved_baseline(source):
        pol = BaselinePolicy(source)
        trained_on = resolve_task_name(pol.loaded.spec["env_id"])
        if trained_on != task:
            raise ValueError(f"the assistant's policy {source} was trained on {trained_on}, not on {task}")
        return pol
    if (Path(source) / "config.json").is_file():
        return CheckpointPolicy(source, task)
    raise ValueError(f"unknown assistant policy {str(source)!r}: give 'expert', a baseline's folder (baseline.json "
                     "and policy.safetensors, from a script in policies/) or a LeRobot checkpoint folder "
                     "(lerobot-train's .../pretrained_model, with a config.json)")


# --- forecasting the policy's next second -------------------------------------------------------------


class Forecaster:
    """The policy's next steps on a private copy of the simulation: the physics state (MuJoCo's
    data), the command path (controller, targets, speeds) and the task are copied from the trainee's
    env, then the policy drives the copy. Nothing of the trainee's env is touched."""

    def __init__(self, env):
        self.scratch = pickle.loads(pickle.dumps(env))  # EzPickle: the same env, built afresh
        self.scratch.reset(seed=0)
        self.scratch.render_mode = None

    def forecast(self, env, policy, steps: int) -> np.ndarray:
        """(steps, 2, 3) tool tips (m) over the next `steps` env steps of `policy` from `env`'s state."""
        s = self.scratch
        s.runtime.copy_from(env.runtime)
        s.task = copy.deepcopy(env.task)
        pol = policy.fork()
        out = np.zeros((steps, 2, 3))
        rt = s.runtime
        for i in range(steps):
            a, clips = checked_action(pol.command(s), rt.ticks)
            rt.begin_step(clips)
            for _ in range(rt.ticks_per_step):
                if rt.tick(a):
                    break
            s.step_result(render=False)  # no camera is rendered in a forecast
            out[i] = (rt.tool_tip(0), rt.tool_tip(1))
        return out


# --- the assistant ------------------------------------------------------------------------------------


class Assistant:
    """Assistance for one env (unwrapped `RoboScopeEnv`): `apply(trainee_action)` once per env step
    gives the command to send and what the assistance did (for ``info["assist"]``). The mode and
    authority can change at any step (`set`)."""

    def __init__(self, env, policy, settings: Assistance = Assistance()):
        self.env, self.policy, self.settings = env, policy, settings
        self._forecaster: Forecaster | None = None
        self.path: np.ndarray | None = None  # the last forecast, (steps, 2, 3)
        self.force = np.zeros((2, 3))  # the guidance force now (N, box frame)
        self.suggestion: np.ndarray | None = None  # the policy's command this step (shared control)
        self._age = math.inf

    def set(self, settings: Assistance) -> None:
        if settings.mode != self.settings.mode:  # a new mode forecasts afresh (the horizons differ)
            self.path, self.force, self._age = None, np.zeros((2, 3)), math.inf
        self.settings = settings

    def reset(self) -> None:
        self.policy.reset()
        self.path, self.force, self._age = None, np.zeros((2, 3)), math.inf

    @property
    def horizon_steps(self) -> int:
        return max(1, round(self.settings.horizon_s / self.env.dt))

    @property
    def lookahead_steps(self) -> int:
        return max(1, round(self.settings.lookahead_s / self.env.dt))

    def update(self) -> None:
        """Once per env step, at its start: the policy's suggestion (shared control) or the
        forecast (haptic guidance, ghost; refreshed every `refresh_s`). Nothing when off."""
        s = self.settings
        self.suggestion = None
        if s.mode == "shared":
            self.suggestion = self.policy.command(self.env)
        elif s.mode in ("haptic", "ghost"):
            self._age += self.env.dt
            if self.path is None or self._age >= s.refresh_s - 1e-9:
                if self._forecaster is None:
                    self._forecaster = Forecaster(self.env)
                # the guidance pulls toward the point lookahead_s ahead: no need to forecast further
                steps = self.horizon_steps if s.mode == "ghost" else self.lookahead_steps
                self.path = self._forecaster.forecast(self.env, self.policy, steps)
                self._age = 0.0

    def command(self, trainee: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """The command to send for the trainee's `trainee` (every control tick): blended in shared
        control (and which tools the trainee won outright), the trainee's own otherwise."""
        if self.settings.mode == "shared" and self.suggestion is not None:
            return blend(trainee, self.suggestion, self.settings.authority)
        return trainee, None

    def guidance(self) -> np.ndarray:
        """The haptic guidance force now ((2, 3) N, box frame; zeros unless the mode is haptic)."""
        s = self.settings
        if s.mode != "haptic" or self.path is None:
            return np.zeros((2, 3))
        tips = np.array([self.env.tool_tip(0), self.env.tool_tip(1)])
        self.force = guidance_force(self.path, tips, self.lookahead_steps, s.haptic_gain, s.haptic_limit)
        return self.force

    def apply(self, trainee: np.ndarray) -> tuple[np.ndarray, dict]:
        """`update`, then `command` for one env step's trainee action (the env wrapper's step):
        (the command, what the assistance did, for ``info["assist"]``)."""
        s = self.settings
        if s.mode == "off":
            return trainee, {"mode": "off", "authority": s.authority}
        self.update()
        info: dict = {"mode": s.mode, "authority": s.authority}
        action, won = self.command(trainee)
        if s.mode == "shared":
            info |= {"policy_action": self.suggestion, "trainee_won": won}
        else:
            info["path"] = self.path
            if s.mode == "haptic":
                info["force"] = self.guidance().copy()
        return action, info


# --- the assistant between a trainee's device and the command path (teleoperation, recording) -------------

#: episode-control events that switch the assistance (the keyboard's F5, F6 and F7)
ASSIST_MODE, AUTHORITY_DOWN, AUTHORITY_UP = "assist_mode", "authority_down", "authority_up"
ASSIST_EVENTS = (ASSIST_MODE, AUTHORITY_DOWN, AUTHORITY_UP)
AUTHORITY_STEP = 0.1


class AssistedDevice(InputDevice):
    """A trainee's input device with the assistant between it and the command path, for the
    teleoperation loop and the recorder (which see an ordinary device): every tick the trainee's
    command is passed through `Assistant.command` (the blend in shared control), once per env step
    the assistant updates (on `observe`), and the Touch's force is the contact force plus the
    guidance (`feedback`, within the device's limits). The events `ASSIST_MODE` (cycle the
    modes), `AUTHORITY_DOWN` and `AUTHORITY_UP` (by `AUTHORITY_STEP`) switch it during a session.
    `trainee_action` is the trainee's own command at the last tick: what the recorder stores."""

    def __init__(self, inner, env, policy, settings: Assistance = Assistance()):
        if not isinstance(inner, InputDevice):
            raise TypeError(f"AssistedDevice wraps an InputDevice, got {type(inner).__name__}")
        self.inner = inner
        self.name = inner.name
        self.owns_session = inner.owns_session
        pol = load_policy(policy, env.task_name) if isinstance(policy, str | Path) else policy
        self.policy_name = str(policy) if isinstance(policy, str | Path) else getattr(policy, "name", "policy")
        self.assistant = Assistant(env, pol, settings)
        self.trainee_action: np.ndarray = np.zeros(ACTION_DIM)

    @property
    def settings(self) -> Assistance:
        return self.assistant.settings

    def open(self) -> None:
        self.inner.open()

    def close(self) -> None:
        self.inner.close()

    def reset(self) -> None:
        self.inner.reset()
        self.assistant.reset()
        self.trainee_action = np.zeros(ACTION_DIM)

    def observe(self, obs: dict) -> None:
        self.inner.observe(obs)
        self.assistant.update()  # the start of the next env step

    def poll(self, view=None):
        inp = self.inner.poll(view)
        if inp.events:
            mine = [e for e in inp.events if e in ASSIST_EVENTS]
            for e in mine:
                s = self.settings
                if e == ASSIST_MODE:
                    self.assistant.set(s.with_mode(MODES[(MODES.index(s.mode) + 1) % len(MODES)]))
                else:
                    step = AUTHORITY_STEP if e == AUTHORITY_UP else -AUTHORITY_STEP
                    self.assistant.set(s.with_authority(round(s.authority + step, 6)))
            if mine:
                inp = replace(inp, events=tuple(e for e in inp.events if e not in ASSIST_EVENTS))
        self.trainee_action = np.asarray(inp.action, dtype=float)
        if self.settings.mode != "shared":
            return inp
        cmd, _ = self.assistant.command(self.trainee_action)
        return replace(inp, action=cmd)

    def feedback(self, forces: np.ndarray) -> None:
        scale = self.assistant.env.cfg.teleop.touch_force_scale
        # the guidance is a stylus force; the device scales contact forces by touch_force_scale
        self.inner.feedback(np.asarray(forces) + self.assistant.guidance() / scale)



# --- the bench's models of a trainee's response ---------------------------------------------------------


def hand_response(action: np.ndarray, force: np.ndarray, env, stiffness: float = HAND_STIFFNESS) -> np.ndarray:
    """A modelled trainee on a Touch feeling guidance force `force` ((2, 3) N, box frame): the hand
    is a spring of `stiffness` N/m, so the stylus moves by force / stiffness, which the Touch's rate
    control (`touch_rate_gain` per metre) adds to the tip-rate command, in the tool's in / right / up
    directions. A model, not a measurement (see the module docstring)."""
    a = np.asarray(action, dtype=float).reshape(2, TOOL_DOF).copy()
    gain = env.cfg.teleop.touch_rate_gain
    for k in range(2):
        axis = env.tool_axis(k)
        dv = gain * force[k] / stiffness  # box frame, in full-rate units
        a[k, MOTION] += tip_basis(axis).T @ dv
    return np.clip(a.reshape(ACTION_DIM), -1.0, 1.0)


def ghost_response(action: np.ndarray, path: np.ndarray, env, uptake: float = GHOST_UPTAKE,
                   lookahead: int = 8) -> np.ndarray:
    """A modelled trainee who sees the ghost: each tool's motion command keeps its size and turns a
    fraction `uptake` toward the direction from its tip to the ghost `lookahead` steps ahead. A
    model, not a measurement (see the module docstring)."""
    a = np.asarray(action, dtype=float).reshape(2, TOOL_DOF).copy()
    k = min(lookahead, len(path)) - 1
    for t in range(2):
        m = a[t, MOTION]
        size = float(np.linalg.norm(m))
        to = tip_basis(env.tool_axis(t)).T @ (path[k, t] - env.tool_tip(t))
        d = float(np.linalg.norm(to))
        if size < 1e-9 or d < 1e-4:  # the trainee is not moving this tool, or is on the ghost
            continue
        turned = (1.0 - uptake) * m / size + uptake * to / d
        a[t, MOTION] = size * turned / max(float(np.linalg.norm(turned)), 1e-12)
    return np.clip(a.reshape(ACTION_DIM), -1.0, 1.0)




# --- drawing the ghost -----------------------------------------------------------------------------------


def project(env, camera: str, points: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Pixel coordinates (n, 2: column, row; NaN behind the camera) of world `points` (n, 3) in the
    pinhole `camera` of `env`'s scene at image `size` (height, width), as MuJoCo renders it."""
    m, d = env.model, env.data
    cam = m.camera(camera).id
    R = d.cam_xmat[cam].reshape(3, 3)
    v = (np.asarray(points, float) - d.cam_xpos[cam]) @ R  # camera frame: x right, y up, looking along -z
    h, w = size
    f = 0.5 * h / math.tan(math.radians(m.cam_fovy[cam]) / 2)
    z = -v[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        px = np.where(z[:, None] > 1e-6, np.column_stack([w / 2 + f * v[:, 0] / z, h / 2 - f * v[:, 1] / z]), np.nan)
    return px


#: the ghost's colour per tool (RGB): the left tool's orange, the right tool's violet
GHOST_RGB = ((255, 170, 40), (200, 120, 255))


def draw_ghost(image: np.ndarray, env, camera: str, path: np.ndarray) -> np.ndarray:
    """`image` (H x W x 3 uint8, of `camera`) with the forecast `path` ((steps, 2, 3)) drawn on it: a
    line per tool that moves, ending in a ring where the policy's tip will be in `horizon_s`."""
    # deferred: OpenCV (~25 ms, and a thread of its own OpenBLAS) only draws the ghost; the assistance needs none
    import cv2

    out = np.ascontiguousarray(image).copy()
    size = (out.shape[0], out.shape[1])
    for k in range(2):
        pts = project(env, camera, np.vstack([env.tool_tip(k), path[:, k]]), size)
        ok = np.isfinite(pts).all(axis=1)
        if ok.sum() < 2 or float(np.linalg.norm(path[-1, k] - env.tool_tip(k))) < 5e-4:
            continue  # behind the camera, or the policy keeps this tool still
        poly = np.round(pts[ok]).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(out, [poly], False, GHOST_RGB[k], 2, cv2.LINE_AA)
        cv2.circle(out, tuple(int(c) for c in poly[-1, 0]), 6, GHOST_RGB[k], 2, cv2.LINE_AA)
    return out


# --- the env wrapper -----------------------------------------------------------------------------------


class AssistedEnv(gym.Wrapper):
    """A RoboScope env with learned assistance: ``step(trainee_action)`` sends the assistant's
    command (`Assistant.apply`) and adds ``info["assist"]`` (mode, authority and what the
    assistance did); with mode ``off`` it is the env itself, step for step. The ghost is drawn on
    the observation's endoscope image when the mode is ``ghost``. `set_assistance` switches the
    mode or the authority between steps. `policy`: ``"expert"``, a baseline's folder, or an object
    with ``command(env)``, ``reset()`` and ``fork()``."""

    def __init__(self, env: gym.Env, policy="expert", assistance: Assistance = Assistance()):
        super().__init__(env)
        base = cast("RoboScopeEnv", env.unwrapped)
        if base.tool_ids != (0, 1):
            raise ValueError("assistance takes the trainee's full 10-number command: make the env with "
                             "tools='both' (the default)")
        pol = load_policy(policy, base.task_name) if isinstance(policy, str | Path) else policy
        self.assistant = Assistant(base, pol, assistance)

    @property
    def assistance(self) -> Assistance:
        return self.assistant.settings

    def set_assistance(self, assistance: Assistance) -> None:
        self.assistant.set(assistance)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.assistant.reset()
        info["assist"] = {"mode": self.assistance.mode, "authority": self.assistance.authority}
        return obs, info

    def step(self, action):
        cmd, ainfo = self.assistant.apply(action)
        obs, r, term, trunc, info = self.env.step(cmd)
        info["assist"] = ainfo
        if ainfo["mode"] == "ghost" and isinstance(obs, dict) and "endoscope" in obs.get("pixels", {}):
            obs["pixels"]["endoscope"] = draw_ghost(obs["pixels"]["endoscope"], self.env.unwrapped, "endoscope",
                                                    ainfo["path"])
        return obs, r, term, trunc, info


__all__ = [
    "ASSIST_EVENTS",
    "ASSIST_MODE",
    "AUTHORITY_DOWN",
    "AUTHORITY_UP",
    "GHOST_UPTAKE",
    "HAND_STIFFNESS",
    "MODES",
    "MODE_CODE",
    "OPPOSE_MIN",
    "Assistance",
    "Assistant",
    "AssistedDevice",
    "AssistedEnv",
    "BaselinePolicy",
    "ExpertPolicy",
    "Forecaster",
    "blend",
    "draw_ghost",
    "ghost_response",
    "guidance_force",
    "hand_response",
    "load_policy",
    "project",
]
