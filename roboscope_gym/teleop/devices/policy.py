"""The policy device: a scripted expert (`expert_device`) or a trained policy (`lerobot_policy_device`)
driving the same loop as a trainee.

The policy acts at the environment rate (25 Hz) on the observation the loop hands over after each
step (`InputDevice.observe`); its action is held for the step's control ticks, as `env.step` holds
an action. Its samples are always fresh, so the watchdog never fires for it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from roboscope_gym.checkpoint import Checkpoint, CheckpointError, load_checkpoint
from roboscope_gym.rcm.action import ACTION_DIM
from roboscope_gym.tasks import make_expert
from roboscope_gym.teleop.device import DeviceInput, DeviceUnavailable, InputDevice, ToolView


class PolicyDevice(InputDevice):
    """`policy(obs) -> action` (10 numbers in [-1, 1]) as an input device."""

    name = "policy"
    #: the synthetic trainee behind a "synthetic" device (`assessment.synthetic.synthetic_device`), whose
    #: events a synthetic recording counts; None for the others
    trainee: Any = None

    def __init__(self, policy: Callable[[dict], np.ndarray], name: str = "policy",
                 on_reset: Callable[[], None] | None = None):
        self.policy = policy
        self.name = name
        self._on_reset = on_reset
        self._obs: dict | None = None
        self._action = np.zeros(ACTION_DIM)
        self._event_time = 0.0

    def observe(self, obs: dict) -> None:
        self._obs = obs

    def poll(self, view: ToolView | None = None) -> DeviceInput:
        now = time.perf_counter()
        if self._obs is not None:  # a new observation: act on it (once per environment step)
            self._action = np.asarray(self.policy(self._obs), dtype=float).reshape(ACTION_DIM)
            self._obs = None
            self._event_time = now
        return DeviceInput(self._action.copy(), now, self._event_time)

    def reset(self) -> None:
        self._obs = None
        self._action = np.zeros(ACTION_DIM)
        if self._on_reset is not None:
            self._on_reset()


#: the command elements DART's noise goes into: each tool's tip rates (in, right, up); roll and jaw
#: stay as the expert commands them (a noisy roll or jaw the experts never correct would drift)
DART_ELEMENTS = (0, 1, 2, 5, 6, 7)


class DartDevice(PolicyDevice):
    """A policy device that executes its action with Gaussian noise added (DART, Laskey et al.
    2017): `sigma` (command units, of [-1, 1]) on the tip rates (`DART_ELEMENTS`), drawn once per
    environment step from a generator seeded with `seed`, the sum clipped to [-1, 1]. The action
    it was asked for, without the noise, is `recorded_action`: a recording stores that one as the
    frame's ``action`` (what a policy learns: the expert's correction from the state the noise led
    to), and the executed one in ``tick_commands``."""

    def __init__(self, policy: Callable[[dict], np.ndarray], sigma: float, seed: int, name: str = "policy",
                 on_reset: Callable[[], None] | None = None):
        if not sigma > 0.0:
            raise ValueError(f"DART's noise must be above 0 (command units, of [-1, 1]), got {sigma}")
        super().__init__(policy, name=name, on_reset=on_reset)
        self.sigma = float(sigma)
        self._rng = np.random.default_rng(seed)
        self.recorded_action: np.ndarray = np.zeros(ACTION_DIM)
        self._noisy: np.ndarray = np.zeros(ACTION_DIM)

    def poll(self, view: ToolView | None = None) -> DeviceInput:
        fresh = self._obs is not None
        inp = super().poll(view)
        if fresh:  # a new step: a new draw, held over the step's ticks as its action is
            self.recorded_action = self._action.copy()
            noisy = self._action.copy()
            noisy[list(DART_ELEMENTS)] += self._rng.normal(0.0, self.sigma, len(DART_ELEMENTS))
            self._noisy = np.clip(noisy, -1.0, 1.0)
        return replace(inp, action=self._noisy.copy())

    def reset(self) -> None:
        super().reset()
        self.recorded_action = np.zeros(ACTION_DIM)
        self._noisy = np.zeros(ACTION_DIM)

    def reseed(self, seed: int) -> None:
        """Draw the noise from here on from a generator seeded with `seed` (a recording: the episode's)."""
        self._rng = np.random.default_rng(seed)


class DaggerDevice(PolicyDevice):
    """DAgger's data collection (Ross, Gordon and Bagnell 2011, with its mixing weight 0): `driver`
    (a trained policy) acts, and at every state it reaches `label` (the scripted expert) is asked
    what it would command there, without being executed. The expert's answer is `recorded_action`,
    which a recording stores as the frame's ``action`` (the correction from the states the learner
    itself drifts into, which no demonstration holds); the executed command is in ``tick_commands``.
    Both are asked once per environment step, on the same observation, in that order."""

    def __init__(self, driver: Callable[[dict], np.ndarray], label: Callable[[dict], np.ndarray],
                 name: str = "policy", on_reset: Callable[[], None] | None = None, driver_path: str = ""):
        super().__init__(driver, name=name, on_reset=on_reset)
        self.label = label
        #: where the driving checkpoint came from, as given (the recording's labels name it)
        self.driver_path = str(driver_path)
        self.recorded_action: np.ndarray = np.zeros(ACTION_DIM)

    def poll(self, view: ToolView | None = None) -> DeviceInput:
        obs = self._obs
        inp = super().poll(view)
        if obs is not None:  # a new step: the expert's label of the state the driver acted on
            self.recorded_action = np.asarray(self.label(obs), dtype=float).reshape(ACTION_DIM)
        return inp

    def reset(self) -> None:
        super().reset()
        self.recorded_action = np.zeros(ACTION_DIM)


def expert_device(env, dart_sigma: float = 0.0, seed: int = 0, options: dict | None = None) -> PolicyDevice:
    """The task's scripted expert (`tasks.make_expert`) as an input device for `env` (unwrapped, a
    `RoboScopeEnv`): it sees the env's `TaskView` and its task, and acts through the command like
    any device. With `dart_sigma` > 0, a `DartDevice`: the expert's action is executed with that
    noise (seeded with `seed`) and recorded without it. `options` go to the expert's constructor
    (`tasks.make_expert`); the device keeps them as `expert_options` (a recording's labels)."""
    expert = make_expert(env.task_name, **(options or {}))
    view, task = env.view, env.task
    dev: PolicyDevice
    if dart_sigma:
        dev = DartDevice(lambda obs: expert(view, task, obs), dart_sigma, seed, name="expert",
                         on_reset=lambda: expert.reset(view, task))
    else:
        dev = PolicyDevice(lambda obs: expert(view, task, obs), name="expert",
                           on_reset=lambda: expert.reset(view, task))
    dev.expert_options = dict(options or {})  # type: ignore[attr-defined]
    return dev


def check_policy_fits(ckpt: Checkpoint, env) -> None:
    """A `CheckpointError` unless the policy's inputs and output are what `env` (unwrapped) gives
    and takes: ``observation.state`` its ``agent_pos`` size, ``observation.environment_state``
    the task's state size, images of the env's cameras only (`lerobot_policy_device` says which
    to add), nothing else, and an ``action`` of the 10-number command. A policy of other shapes
    would fail at its first step, or act on the wrong numbers."""
    file = ckpt.path / "config.json"
    sizes = {"observation.state": int(np.asarray(env.agent_pos()).size),
             "observation.environment_state": int(env.task.state_size())}
    for key, feat in ckpt.cfg.input_features.items():
        if key.startswith("observation.images."):
            continue
        if key not in sizes:
            raise CheckpointError(f"{file}: input feature {key!r} is not an observation of this env; it gives "
                                  f"{[*sizes, 'observation.images.<camera>']}")
        if tuple(feat.shape) != (sizes[key],):
            raise CheckpointError(f"{file}: input feature {key!r} has shape {list(feat.shape)}; on {env.task_name} "
                                  f"this env gives [{sizes[key]}]: the policy was trained on another env or task")
    for key, feat in ckpt.cfg.output_features.items():
        if key != "action" or tuple(feat.shape) != (ACTION_DIM,):
            raise CheckpointError(f"{file}: output feature {key!r} of shape {list(feat.shape)}: the env takes one "
                                  f"'action' of shape [{ACTION_DIM}] (5 numbers per tool)")


def checkpoint_action(ckpt: Checkpoint, env, obs: dict, policy=None) -> np.ndarray:
    """The 10-number action of a loaded LeRobot checkpoint for `env` (unwrapped) in the state of
    `obs` (its ``agent_pos`` and images; the task's ``environment_state`` is read from `env` where
    the policy takes it): LeRobot's own `preprocess_observation`, the checkpoint's pre- and
    post-processors, as `lerobot-eval` does; the task string is the env's instruction. `policy`:
    the module to ask (default the checkpoint's; a copy keeps its own action queue)."""
    # deferred: torch and LeRobot (~9 s), loaded with the checkpoint already; the scripted expert needs neither
    import torch
    from lerobot.envs.utils import preprocess_observation

    o = dict(obs)
    if "observation.environment_state" in ckpt.cfg.input_features:
        o["environment_state"] = env.environment_state()
    batch = preprocess_observation(o)
    batch["task"] = [env.task_description]
    batch = ckpt.preprocessor(batch)
    with torch.inference_mode():
        action = ckpt.postprocessor((policy or ckpt.policy).select_action(batch))
    return np.asarray(action.squeeze(0).cpu().numpy(), dtype=float)


def lerobot_policy_device(env, path, device: str = "cpu") -> PolicyDevice:
    """A LeRobot policy checkpoint (`lerobot-train`'s ``.../pretrained_model``, or a `Checkpoint`
    that `roboscope_gym.checkpoint.load_checkpoint` loaded) as a device for `env`
    (unwrapped, with the cameras the policy was trained on). The folder is loaded by
    `load_checkpoint`, which refuses processor steps that are not LeRobot's own and weights that
    are not safetensors (a checkpoint must not run code). Observations go through LeRobot's own
    `preprocess_observation` and the checkpoint's pre- and post-processors, as `lerobot-eval`
    does (`checkpoint_action`); the task string is the env's instruction."""
    ckpt = path if isinstance(path, Checkpoint) else load_checkpoint(path, device)
    wants = set(ckpt.cfg.input_features)
    missing = [k.split(".")[-1] for k in wants if k.startswith("observation.images.")
               and k.split(".")[-1] not in env.cameras]
    if missing:
        raise DeviceUnavailable(f"the policy needs camera(s) {missing} that this session does not render; add --camera")
    check_policy_fits(ckpt, env)

    return PolicyDevice(lambda obs: checkpoint_action(ckpt, env, obs), name="policy", on_reset=ckpt.policy.reset)


def dagger_device(env, path, device: str = "cpu") -> DaggerDevice:
    """The checkpoint at `path` drives `env` (unwrapped) as `lerobot_policy_device` does, and the
    task's scripted expert labels every state it reaches (`DaggerDevice`). The recorder's
    `open_device` has checked that the checkpoint was trained on rate actions, the ones the
    expert labels with."""
    driver = lerobot_policy_device(env, path, device)
    expert = make_expert(env.task_name)
    view, task = env.view, env.task

    def reset() -> None:
        driver.reset()
        expert.reset(view, task)

    return DaggerDevice(driver.policy, lambda obs: expert(view, task, obs), name="policy (expert-labelled)",
                        on_reset=reset, driver_path=str(path))
