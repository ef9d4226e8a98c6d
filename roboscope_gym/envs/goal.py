"""The goal-conditioned view of a task (Gymnasium-Robotics style, for HER): observations
{observation, achieved_goal, desired_goal} and a vectorised `compute_reward`."""

from __future__ import annotations

from typing import Protocol, cast

import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from roboscope_gym.config import DomainRandomisation
from roboscope_gym.envs.base import RoboScopeEnv


class GoalTask(Protocol):
    """What a goal task (``kind="goal"``, TargetReach) has beyond a `Task`."""

    goal: np.ndarray  # the target (m)

    def compute_reward(self, achieved: np.ndarray, desired: np.ndarray, info) -> np.ndarray: ...

#: obs_type of the goal env -> what its observation holds besides the three goal keys
GOAL_OBS_TYPES = ("state", "pixels")


def goal_observation(env: RoboScopeEnv, agent_pos: np.ndarray) -> dict[str, np.ndarray]:
    """The goal view's observation of `env` (a goal task's env, this class or the plain one) with
    the given `agent_pos`: {observation, achieved_goal, desired_goal}."""
    tip = env.environment_state()
    return {
        "observation": np.concatenate([agent_pos, tip]).astype(np.float32),
        "achieved_goal": tip,
        "desired_goal": cast(GoalTask, env.task).goal.astype(np.float32),
    }


class RoboScopeGoalEnv(RoboScopeEnv):
    """For tasks with `goal` and `compute_reward` (TargetReach): observation = agent_pos (14, or
    what `tools` and `velocities` make it) and the tip (3); achieved goal = the tip (m); desired
    goal = the target (m).

    ``obs_type="pixels"`` adds each camera's image as a top-level key ``pixels_<camera>``
    (uint8 H x W x 3): stable-baselines3's `MultiInputPolicy` (and HER's replay buffer) takes
    images only at the top level of a Dict observation, and module names cannot hold a dot."""

    def __init__(self, task: str = "target_reach", obs_type: str = "state", **kwargs):
        if obs_type not in GOAL_OBS_TYPES:
            raise ValueError(f"unknown obs_type {obs_type!r} for the goal env; choose one of {list(GOAL_OBS_TYPES)}")
        # the goal view's reward is its task's (`compute_reward`, which HER recomputes), and its observation its own
        for k, off in (("reward_mode", "dense"), ("depth", False), ("segmentation", False)):
            if kwargs.get(k, off) != off:
                raise ValueError(f"{k}={kwargs[k]!r} is for the plain envs: the goal env's reward is its task's "
                                 "compute_reward (reward_type= in task_kwargs) and its observation the goal view's")
        dr = kwargs.get("randomise")
        noisy = dr.agent_pos_noise or dr.state_noise if isinstance(dr, DomainRandomisation) else (
            isinstance(dr, dict) and (dr.get("agent_pos_noise") or dr.get("state_noise")))
        if noisy:
            raise ValueError("the goal env takes no observation noise (agent_pos_noise, state_noise): its achieved "
                             "goal is what compute_reward judges; the model knobs and action_latency work")
        super().__init__(task=task, obs_type="state" if obs_type == "state" else "pixels_agent_pos_state", **kwargs)
        EzPickle.__init__(self, task=task, obs_type=obs_type, **kwargs)  # pickles as this class, with its arguments
        if not hasattr(self.task, "compute_reward"):
            raise ValueError(f"task {task!r} has no goal: use RoboScopeEnv for it")
        self.goal_obs_type = obs_type
        n = self.task.state_size()
        goal = spaces.Box(-np.inf, np.inf, (n,), np.float32)
        n_obs = len(self.observation_names["agent_pos"]) + n
        parts: dict[str, spaces.Space] = {"observation": spaces.Box(-np.inf, np.inf, (n_obs,), np.float32),
                                          "achieved_goal": goal, "desired_goal": goal}
        if obs_type == "pixels":
            h, w = self.image_size
            parts |= {f"pixels_{c}": spaces.Box(0, 255, (h, w, 3), np.uint8) for c in self.cameras}
        self.observation_space = spaces.Dict(parts)

    def observation(self, render: bool = True) -> dict:
        obs = goal_observation(self, self.agent_pos())
        if self.goal_obs_type == "pixels" and render:
            obs |= {f"pixels_{c}": img for c, img in self.render_scene(self.scene_state()).items()}
        return obs

    def compute_reward(self, achieved_goal, desired_goal, info):
        return cast(GoalTask, self.task).compute_reward(achieved_goal, desired_goal, info)
