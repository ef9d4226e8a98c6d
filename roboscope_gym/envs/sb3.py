"""A `BatchedVectorEnv` as a stable-baselines3 `VecEnv`: several envs per worker process for SB3's
algorithms, with SB3's conventions: `dones = terminated | truncated`, an env that ends resets in
the same step (its final observation in `infos[i]["terminal_observation"]`, its reset info in
`reset_infos[i]`), `infos[i]["TimeLimit.truncated"]`, seeds and options taken at the next `reset`.

    from stable_baselines3 import PPO
    venv = make_sb3_batched_vec_env("RoboScope/TargetTouch-v1", 8, num_workers=2)
    PPO("MultiInputPolicy", venv).learn(100_000)

It is the `BatchedVectorEnv` (in Gymnasium's same-step autoreset mode) underneath, so each env's
info is the env's own dict, as SB3's `DummyVecEnv` and `SubprocVecEnv` give it.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from roboscope_gym.envs.vector import BatchedVectorEnv, _call_env, _set_env_attr


def _is_wrapped(env, wrapper_class) -> bool:
    while isinstance(env, gym.Wrapper):
        if isinstance(env, wrapper_class):
            return True
        env = env.env
    return False


class BatchedSB3VecEnv(VecEnv):
    """stable-baselines3's `VecEnv` over a `BatchedVectorEnv` of `env_fns` in `num_workers`
    processes (keyword arguments: `BatchedVectorEnv`'s, but its autoreset mode is same-step)."""

    def __init__(self, env_fns: Sequence[Callable[[], gym.Env]], num_workers: int = 2, **vector_kwargs):
        if "autoreset_mode" in vector_kwargs:
            raise ValueError("BatchedSB3VecEnv sets autoreset_mode itself (SB3 resets an env in the step it ends)")
        self.venv = BatchedVectorEnv(env_fns, num_workers, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP,
                                     **vector_kwargs)
        self.render_mode = self.venv.render_mode
        super().__init__(self.venv.num_envs, self.venv.single_observation_space, self.venv.single_action_space)
        self._actions = None

    def reset(self):
        obs, records = self.venv._reset_records(list(self._seeds), list(self._options))
        self.reset_infos = [{} for _ in range(self.num_envs)]
        for i, info in records:
            self.reset_infos[i] = info
        self._reset_seeds()
        self._reset_options()
        return _sb3_obs(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        obs, rewards, terms, truncs, records = self.venv._step_records(self._actions)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        seen = [0] * self.num_envs
        for i, info in records:  # an env that ended: its final step's record, then its reset's
            if not (terms[i] or truncs[i]):
                infos[i] = info
                info["TimeLimit.truncated"] = False
            elif seen[i] == 0:  # as DummyVecEnv: TimeLimit.truncated, then terminal_observation
                infos[i] = dict(info["final_info"])
                infos[i]["TimeLimit.truncated"] = bool(truncs[i] and not terms[i])
                infos[i]["terminal_observation"] = info["final_obs"]
            else:
                self.reset_infos[i] = info
            seen[i] += 1
        for i in range(self.num_envs):
            infos[i].setdefault("TimeLimit.truncated", False)  # an env that returned no info
        return _sb3_obs(obs), rewards.astype(np.float32), terms | truncs, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self.venv.map_envs(_get_env_attr, attr_name, indices=self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        self.venv.map_envs(_set_env_attr, attr_name, value, indices=self._get_indices(indices))

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        return self.venv.map_envs(_call_env, method_name, *method_args, indices=self._get_indices(indices),
                                  **method_kwargs)

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return self.venv.map_envs(_is_wrapped, wrapper_class, indices=self._get_indices(indices))

    def get_images(self) -> Sequence[np.ndarray | None]:
        return list(self.venv.render())


def _sb3_obs(obs):  # SB3's vec envs give a Dict space's observations as an OrderedDict
    return OrderedDict(obs) if isinstance(obs, dict) else obs


def _get_env_attr(env, name):
    return env.get_wrapper_attr(name)


def make_sb3_batched_vec_env(env_id: str, num_envs: int, num_workers: int = 2, vector_kwargs: dict | None = None,
                             **env_kwargs) -> BatchedSB3VecEnv:
    """`num_envs` copies of `env_id` (made with `env_kwargs`) as an SB3 `VecEnv` of `num_workers` processes."""
    if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
        raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
    return BatchedSB3VecEnv([lambda: gym.make(env_id, **env_kwargs) for _ in range(num_envs)], num_workers,
                            **(vector_kwargs or {}))
