"""The goal-conditioned view of a task (Gymnasium-Robotics style, for HER): observations
{observation, achieved_goal, desired_goal} and a vectorised `compute_reward`."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from roboscope_gym.envs.base import RoboScopeEnv

#: obs_type of the goal env -> what its observation holds besides the three goal keys
GOAL_OBS_TYPES = ("state", "pixels")


def goal_observation(env: RoboScopeEnv, agent_pos: np.ndarray) -> dict[str, np.ndarray]:
    """The goal view's observation of `env` (a goal task's env, this class or the plain one) with
    the given `agent_pos`: {observation, achieved_goal, desired_goal}."""
    tip = env.environment_state()
    return {
        "observation": np.concatenate([agent_pos, tip]).astype(np.float32),
        "achieved_goal": tip,
        "desired_goal": env.task.goal.astype(np.float32),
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
        super().__init__(task=task, obs_type="state" if obs_type == "state" else "pixels_agent_pos_state", **kwargs)
        EzPickle.__init__(self, task=task, obs_type=obs_type, **kwargs)  # pickles as this class, with its arguments
        if not hasattr(self.task, "compute_reward"):
            raise ValueError(f"task {task!r} has no goal: use RoboScopeEnv for it")
        self.goal_obs_type = obs_type
        n = self.task.state_size()
        goal = spaces.Box(-np.inf, np.inf, (n,), np.float32)
        parts = {"observation": spaces.Box(-np.inf, np.inf, (len(self.observation_names["agent_pos"]) + n,), np.float32),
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
        return self.task.compute_reward(achieved_goal, desired_goal, info)
