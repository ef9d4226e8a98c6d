"""Views of the environments for other libraries."""

from __future__ import annotations

import gymnasium as gym
from gymnasium.wrappers import FlattenObservation


def make_flat(env_id: str, **kwargs) -> gym.Env:
    """The env with its Dict observation flattened into one float32 Box (stable-baselines3's
    `check_env` rejects nested Dict observations). Only for `obs_type="state"`."""
    if kwargs.get("obs_type", "state") != "state":
        raise ValueError("make_flat flattens state observations only; images need a CNN policy on the Dict")
    return FlattenObservation(gym.make(env_id, **kwargs))
