"""Gymnasium environments. `import roboscope_gym` registers every task's Gymnasium id
(`roboscope_gym.tasks.register_task`); `make_env` is their entry point: the env behind Gymnasium's
`TimeLimit` at the task's cut-off in *seconds* (`max_episode_steps` is the cut-off times the env's
own step rate, so an env made with ``env_rate_hz=50`` still ends at its cut-off; a step count fixed
at registration could not follow the rate). `gym.make(id, max_episode_steps=N)` still cuts shorter."""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
from gymnasium.wrappers import TimeLimit

from roboscope_gym.envs.base import OBS_TYPES, RoboScopeEnv
from roboscope_gym.envs.goal import RoboScopeGoalEnv
from roboscope_gym.envs.vector import BatchedVectorEnv, make_batched_vector_env
from roboscope_gym.tasks import ENV_IDS, REGISTRY, resolve_task_name


class GoalTimeLimit(TimeLimit):
    """Gymnasium's `TimeLimit` that also offers the goal env's vectorised `compute_reward`
    (HER relabels goals with it; Gymnasium 1.x wrappers forward no attributes)."""

    def compute_reward(self, achieved_goal, desired_goal, info) -> SupportsFloat | Any:
        return self.env.unwrapped.compute_reward(achieved_goal, desired_goal, info)


def make_env(task: str = "trajectory_tracking", **kwargs) -> gym.Env:
    """The env for `task` (a name or Gymnasium id) behind a `TimeLimit` at the task's cut-off:
    ``env.max_episode_steps`` steps, derived from its cut-off (s) and step rate (Hz)."""
    name = resolve_task_name(task)
    if REGISTRY[name].kind == "goal":
        env = RoboScopeGoalEnv(task=name, **kwargs)
        return GoalTimeLimit(env, env.max_episode_steps)
    env = RoboScopeEnv(task=name, **kwargs)
    return TimeLimit(env, env.max_episode_steps)


__all__ = ["ENV_IDS", "OBS_TYPES", "BatchedVectorEnv", "GoalTimeLimit", "RoboScopeEnv", "RoboScopeGoalEnv", "make_batched_vector_env", "make_env"]
