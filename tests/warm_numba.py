"""Fill numba's on-disk cache with the kernels the tests run, before any test runs.

tests/conftest.py runs this once per test run, in a process of its own, while the test processes
start; no test runs before it has finished. In a fresh clone the kernels compile here, once
(about 20 s of one core); with the cache filled it only loads them (about 3 s). Two test
processes therefore never compile the same kernel side by side, and no test's time includes a
compilation.

What runs is what the tests run, so that the kernels compile with the argument types the tests
give them: every environment's reset and a few steps (the controllers, the command guard's
passes, the measured guard's pass, the kinematics), under each controller, and the few kernels
that tests call directly with argument types of their own."""

from __future__ import annotations

import os
import sys
import time
import traceback

os.environ.setdefault("MUJOCO_GL", "egl")


def _environments() -> None:
    import gymnasium as gym

    import roboscope_gym
    from roboscope_gym.rcm.controllers import controller_names

    for k, env_id in enumerate(roboscope_gym.ENV_IDS):
        for controller in controller_names() if k == 0 else [None]:
            env = gym.make(env_id, disable_env_checker=True, **({"controller": controller} if controller else {}))
            env.reset(seed=0)
            for _ in range(5):
                _, _, terminated, truncated, _ = env.step(env.action_space.sample())
                if terminated or truncated:
                    env.reset()
            env.close()


def _direct_calls() -> None:
    """Kernels called with other array layouts or arguments than the environments give them."""
    import numpy as np

    from roboscope_gym import kernels
    from roboscope_gym.safety.rules.collision import nearest_pairs

    lim = np.full(6, 0.01)
    # the default for rcm_only left out (tests/rcm/test_controllers.py)
    kernels.closed_loop_step(np.eye(6), np.zeros(6), np.ones(4), 0.0, np.zeros(6), -np.ones(6), np.ones(6), -lim, lim)
    owner, best, pairs = np.zeros(4, dtype=np.int64), np.zeros(2), np.zeros((2, 2), dtype=np.int64)
    # contiguous arrays (tests/safety/test_safety_kernels.py) and MuJoCo's strided contact arrays (an env
    # whose tools touch something)
    nearest_pairs(np.zeros((2, 2), dtype=np.int32), np.zeros(2), owner, best, pairs)
    nearest_pairs(np.zeros((2, 4), dtype=np.int32)[:, ::2], np.zeros(4)[::2], owner, best, pairs)


def main() -> int:
    failed = 0
    for step in (_environments, _direct_calls):
        t0 = time.perf_counter()
        try:
            step()
        except Exception:  # noqa: BLE001 - reported; the tests then show the error where it belongs
            failed += 1
            traceback.print_exc()
        print(f"{step.__name__.strip('_')}: {time.perf_counter() - t0:.1f} s", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
