"""Gymnasium's AsyncVectorEnv with workers that wait for their next command awake.

A worker of `gymnasium.vector.AsyncVectorEnv` sleeps in `pipe.recv()` between steps, while the
main process gathers every worker's result and sends the next actions. On this project's 2-core
VM an idle CPU comes back slow: a step taken right after a 0.5 ms sleep costs 1.1-1.3 x one taken
back to back (`roboscope bench env` measures it), and the lock-step exchange makes every worker
sleep like that every step. `SpinWorker` is Gymnasium's own worker (`_async_worker`, through the
documented `worker=` hook) reading from a pipe that polls for up to `spin_s` (yielding the CPU to
anything else runnable, such as the main process) before it blocks. It buys speed with CPU time:
a waiting worker keeps its core busy for at most `spin_s`, then sleeps as before, so a main process
that takes longer between steps (a policy update) costs little. Results are identical to the
default worker's (tested). Use it where cores are few and steps short; elsewhere the default is fine.

    envs = make_async_vector_env("RoboScope/PegTransfer-v0", 2)            # spinning workers
    envs = gym.make_vec("RoboScope/PegTransfer-v0", 2, vectorization_mode="async",
                        vector_kwargs={"worker": SpinWorker()})            # the same through Gymnasium
"""

from __future__ import annotations

import os
import time

import gymnasium as gym
from gymnasium.vector.async_vector_env import _async_worker

DEFAULT_SPIN_S = 0.002


class SpinningPipe:
    """A worker's end of the command pipe whose `recv` polls for up to `spin_s` before blocking."""

    def __init__(self, pipe, spin_s: float = DEFAULT_SPIN_S):
        self._pipe = pipe
        self.spin_s = float(spin_s)

    def recv(self):
        pipe = self._pipe
        if self.spin_s > 0 and not pipe.poll(0):
            end = time.perf_counter() + self.spin_s
            while not pipe.poll(0) and time.perf_counter() < end:
                os.sched_yield()  # the main process, if it shares this core, runs first
        return pipe.recv()

    def __getattr__(self, name):  # send, poll, close: the pipe's own
        return getattr(self._pipe, name)


class SpinWorker:
    """An `AsyncVectorEnv(worker=...)`: Gymnasium's worker on a `SpinningPipe`. Picklable, so
    `context="spawn"` works too."""

    def __init__(self, spin_s: float = DEFAULT_SPIN_S):
        if not spin_s >= 0:
            raise ValueError(f"spin_s must be a number of seconds >= 0, got {spin_s!r}")
        self.spin_s = float(spin_s)

    def __call__(self, index, env_fn, pipe, *rest):  # the rest: parent pipe, shared memory, error queue, ...
        return _async_worker(index, env_fn, SpinningPipe(pipe, self.spin_s), *rest)


def make_async_vector_env(env_id: str, num_envs: int, spin_s: float = DEFAULT_SPIN_S,
                          vector_kwargs: dict | None = None, **env_kwargs) -> gym.vector.AsyncVectorEnv:
    """`num_envs` copies of `env_id` (made with `env_kwargs`) in an AsyncVectorEnv whose workers
    spin for `spin_s` before sleeping (`spin_s=0`: Gymnasium's default worker)."""
    if not isinstance(num_envs, int) or num_envs < 1:
        raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
    kwargs = dict(vector_kwargs or {})
    if spin_s:
        kwargs["worker"] = SpinWorker(spin_s)
    return gym.vector.AsyncVectorEnv([lambda: gym.make(env_id, **env_kwargs) for _ in range(num_envs)], **kwargs)
