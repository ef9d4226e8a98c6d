"""Gymnasium environments; importing this registers ``RoboScope/<Task>-v0`` for every task."""

from __future__ import annotations

import gymnasium as gym

from roboscope_gym.envs.base import OBS_TYPES, RoboScopeEnv


def register_all() -> list[str]:
    from tasks import TASKS

    ids = []
    for name, cls in TASKS.items():
        goal = hasattr(cls, "compute_reward")
        if cls.gym_id not in gym.registry:
            gym.register(
                id=cls.gym_id,
                entry_point="roboscope_gym.envs.goal:RoboScopeGoalEnv" if goal else "roboscope_gym.envs.base:RoboScopeEnv",
                max_episode_steps=int(round(cls.cutoff_time * 25.0)),
                kwargs={"task": name},
            )
        ids.append(cls.gym_id)
    return ids


ENV_IDS = register_all()

__all__ = ["ENV_IDS", "OBS_TYPES", "RoboScopeEnv", "register_all"]
