"""Compiling the control tick's kernels in a second process, so the trainee's window shows the scene
while numba compiles.

The control tick's kernels (`roboscope_gym.kernels`, the safety rules) are compiled by numba on
their first call and cached on disk (``cache=True``). On a fresh clone that first call is the first
step of the first attempt, and it takes 15-30 s on a 2-core machine, in which the window would show
one frozen frame. `start` runs the same control path (a reset and a few steps of the simulated
trainer, driven through the teleoperation loop by the task's scripted expert) in a child process:
it compiles every kernel into numba's cache on the other core, while the session shows the scene
and loads LeRobot. The session's own first step then loads the kernels from the cache (`Warmup.wait`
before it). Nothing in the child touches hardware or the dataset: it is the simulation, always.

`kernels_cached` tells whether there is anything to do: it reads numba's cache index of each kernel
(`library_patches.numba_cache_holds`, numba's private API: an index that numba finds stale is
empty; should the API change, the check answers "not cached" and the warm-up runs, which costs a
few seconds of the other core and nothing else).
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import subprocess
import sys
import time
from types import ModuleType

import numpy as np

from roboscope_gym.library_patches import LibraryPatchError, numba_cache_holds

#: the modules that hold the control tick's compiled kernels
KERNEL_MODULES = ("roboscope_gym.kernels", "roboscope_gym.model.twin", "roboscope_gym.safety.base",
                  "roboscope_gym.safety.measured",
                  "roboscope_gym.safety.program", "roboscope_gym.safety.rules.tilt",
                  "roboscope_gym.safety.rules.collision",
                  "roboscope_gym.safety.rules.configuration", "roboscope_gym.safety.rules.finite",
                  "roboscope_gym.safety.rules.joint_limit", "roboscope_gym.safety.rules.joint_speed",
                  "roboscope_gym.safety.rules.rcm", "roboscope_gym.safety.rules.reach",
                  "roboscope_gym.safety.rules.singularity")
#: steps the child runs: enough for every kernel of the tick to have been called (one would do)
WARMUP_STEPS = 3


def _dispatchers(module: ModuleType) -> list:
    from numba.core.registry import CPUDispatcher  # deferred: numba (~0.8 s) only where its kernels are asked about

    return [v for v in vars(module).values() if isinstance(v, CPUDispatcher)]


def kernel_dispatchers() -> list:
    """Every compiled kernel of the control tick (numba dispatchers)."""
    return [d for name in KERNEL_MODULES for d in _dispatchers(importlib.import_module(name))]


def kernels_cached() -> bool:
    """True when every kernel of the control tick has a compiled version in numba's on-disk cache
    for its current source (then a session's first step loads them in well under a second)."""
    try:
        return all(numba_cache_holds(d) for d in kernel_dispatchers())
    except (LibraryPatchError, OSError, EOFError, ValueError):  # another numba, or a cache file that cannot be read
        return False


class Warmup:
    """The child process compiling the kernels (`start`)."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.proc = proc
        self.started = time.perf_counter()

    def done(self) -> bool:
        return self.proc.poll() is not None

    def elapsed(self) -> float:
        return time.perf_counter() - self.started

    def wait(self, timeout: float | None = None) -> bool:
        """Wait for the child; True if it compiled everything (exit status 0). A failed child costs
        nothing but the time: the session's first step then compiles what is missing itself."""
        try:
            return self.proc.wait(timeout) == 0
        except subprocess.TimeoutExpired:
            return False

    def stop(self) -> None:
        """End the child if it still runs (the session ended first)."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()


def start(task: str, task_kwargs: dict | None = None) -> Warmup | None:
    """Start compiling the kernels in a child process, or None when numba's cache already holds
    them (or numba is switched off, NUMBA_DISABLE_JIT=1)."""
    if os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0") or kernels_cached():
        return None
    cmd = [sys.executable, "-m", "roboscope_gym.recording.warmup", task, json.dumps(task_kwargs or {})]
    # the child's output would interleave with the session's progress bars: kept out of the terminal
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return Warmup(proc)


def compile_kernels(task: str, task_kwargs: dict | None = None, steps: int = WARMUP_STEPS) -> None:
    """Run the control path a session runs (a reset, then `steps` steps of the teleoperation loop
    driven by the task's expert, and `steps` gym steps) in the simulation: numba compiles (and
    caches) every kernel it calls."""
    # deferred: the env, the expert and the loop pull in MuJoCo, Pinocchio and numba (~2 s); the session imports this
    # module before its window shows the loading frame
    from roboscope_gym.envs.base import RoboScopeEnv
    from roboscope_gym.teleop.devices.policy import expert_device
    from roboscope_gym.teleop.loop import TeleopLoop

    env = RoboScopeEnv(task, obs_type="state", cameras=(), task_kwargs=task_kwargs or {})
    try:
        env.reset(seed=0)
        device = expert_device(env)
        device.open()
        device.reset()
        loop = TeleopLoop(env, device, realtime=False)
        loop.start()
        for _ in range(steps):
            loop.run_step([], render=False)
        for _ in range(steps):
            env.step(env.action_space.sample() * 0)
        device.close()
    finally:
        env.close()
    _compile_nearest_pairs()


def _compile_nearest_pairs() -> None:
    """The collision rule's search of MuJoCo's contacts runs only when an arm comes within the warn
    distance of something: never in the steps of `compile_kernels`, and on a fresh clone it would
    compile mid-attempt (a freeze of a second or two). Called here with the array layouts MuJoCo's
    contact list has: one contact gives contiguous arrays, more give strided views."""
    from roboscope_gym.safety.rules.collision import nearest_pairs  # deferred: numba's kernels, as above

    owner = np.zeros(3, np.int64)
    best, pairs = np.full(2, np.inf), np.full((2, 2), -1, np.int64)
    nearest_pairs(np.zeros((1, 2), np.int32), np.zeros(1), owner, best, pairs)  # contiguous
    nearest_pairs(np.zeros((2, 3), np.int32)[:, :2], np.zeros(4)[::2], owner, best, pairs)  # strided


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="compile roboscope-gym's control kernels into numba's cache")
    p.add_argument("task")
    p.add_argument("task_kwargs", nargs="?", default="{}")
    a = p.parse_args(argv)
    compile_kernels(a.task, json.loads(a.task_kwargs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
