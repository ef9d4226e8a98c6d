"""Gymnasium environments. `import roboscope_gym` registers every task's Gymnasium id
(`roboscope_gym.tasks.register_task`) with ``max_episode_steps``: the task's cut-off (s) at the
default 25 Hz step, so `gym.spec(id).max_episode_steps` is what an episode is truncated at, and
`gym.make` puts that one `TimeLimit` on (``gym.make(id, max_episode_steps=N)`` replaces it, ``-1``
leaves it off, as Gymnasium documents). `registered_env` is the entry point: the env alone.

A registered limit is a step count, so it cannot follow another step rate: an env made by
`gym.make` with ``env_rate_hz=50`` is still cut at the registered count (half the cut-off in
seconds) unless `gym.make` is also given ``max_episode_steps=env.unwrapped.max_episode_steps``
(the entry point warns). `make_env(task, **kwargs)` (no registry) puts the `TimeLimit` on at the
cut-off at the env's own rate."""

from __future__ import annotations

import warnings
from typing import Any, SupportsFloat, cast

import gymnasium as gym
from gymnasium.wrappers import TimeLimit

from roboscope_gym.config import DEFAULT
from roboscope_gym.envs.base import OBS_TYPES, RoboScopeEnv
from roboscope_gym.envs.goal import RoboScopeGoalEnv
from roboscope_gym.envs.vector import BatchedVectorEnv, make_batched_vector_env
from roboscope_gym.tasks import ENV_IDS, REGISTRY, registered_steps, resolve_task_name


class GoalTimeLimit(TimeLimit):
    """Gymnasium's `TimeLimit` that also offers the goal env's vectorised `compute_reward`
    (HER relabels goals with it; Gymnasium 1.x wrappers forward no attributes)."""

    def compute_reward(self, achieved_goal, desired_goal, info) -> SupportsFloat | Any:
        return cast(RoboScopeGoalEnv, self.env.unwrapped).compute_reward(achieved_goal, desired_goal, info)


class GoalRewardAccess(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """The goal env's outermost wrapper under `gym.make` (registered as an additional wrapper, after
    Gymnasium's `TimeLimit`): it offers the goal env's vectorised `compute_reward`, which HER and
    SB3's check_env call on the made env (Gymnasium 1.x wrappers forward no attributes)."""

    def __init__(self, env: gym.Env):
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)

    def compute_reward(self, achieved_goal, desired_goal, info) -> SupportsFloat | Any:
        return cast(RoboScopeGoalEnv, self.env.unwrapped).compute_reward(achieved_goal, desired_goal, info)


def _bare(name: str, kwargs: dict) -> RoboScopeEnv:
    if REGISTRY[name].kind == "goal":
        return RoboScopeGoalEnv(task=name, **kwargs)
    return RoboScopeEnv(task=name, **kwargs)


def registered_env(task: str = "trajectory_tracking", **kwargs) -> gym.Env:
    """The registered ids' entry point: the env for `task` alone, for `gym.make` to put the
    registered `TimeLimit` on (one, at ``gym.spec(id).max_episode_steps`` or the
    ``max_episode_steps`` given to `gym.make`). A task registered without a cut-off keeps a
    `TimeLimit` of its own (`make_env`). At a step rate whose cut-off is another step count than
    the registered one, a warning says what to pass."""
    name = resolve_task_name(task)
    registered = registered_steps(REGISTRY[name])
    if registered is None:
        return make_env(name, **kwargs)
    env = _bare(name, kwargs)
    if env.max_episode_steps != registered:
        warnings.warn(f"{REGISTRY[name].gym_id} at {1 / env.dt:g} steps/s: the registered max_episode_steps "
                      f"({registered}, the {env.task.cutoff_time:g} s cut-off at "
                      f"{DEFAULT.control.env_rate_hz:g} steps/s) ends an episode after "
                      f"{registered * env.dt:g} s; give gym.make max_episode_steps={env.max_episode_steps} "
                      "for the cut-off at this rate (or use roboscope_gym.envs.make_env)", stacklevel=2)
    return env


def make_env(task: str = "trajectory_tracking", **kwargs) -> gym.Env:
    """The env for `task` (a name or Gymnasium id) behind a `TimeLimit` at the task's cut-off at
    its own step rate: ``env.max_episode_steps`` steps, its cut-off (s) times its step rate (Hz);
    without the registry (`gym.make` uses `registered_env`)."""
    name = resolve_task_name(task)
    env = _bare(name, kwargs)
    if REGISTRY[name].kind == "goal":
        return GoalTimeLimit(env, env.max_episode_steps)
    return TimeLimit(env, env.max_episode_steps)


__all__ = ["ENV_IDS", "OBS_TYPES", "BatchedVectorEnv", "GoalRewardAccess", "GoalTimeLimit", "RoboScopeEnv",
           "RoboScopeGoalEnv", "make_batched_vector_env", "make_env", "registered_env"]
