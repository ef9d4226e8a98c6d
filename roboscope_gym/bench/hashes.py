"""Fingerprints of the simulation: has a change moved the physics, the control or the images?

Each stream is a SHA-256 (first 16 hex digits) of exactly what the code computes, in float64:

- ``tick_q``, ``tick_events``: 30 s (3750 ticks) of the keyboard-like teleoperation sequence
  (`bench.rcm.teleop_actions`, seed 1) through `RCMSystem.tick` alone: the joint commands, their
  velocities, the jaws, the RCM errors and the holds; and every safety event's rule, tool, level,
  value and limit.
- ``expert:<Task>``: each task's scripted expert for its spec's `hash_steps` env steps (300; the
  peg transfer 1500) from seed 7 (episodes restart at seeds 8, 9, ...): the observations, rewards,
  flags, RCM errors and MuJoCo's qpos and qvel after every step.
- ``random:<Task>``: 300 steps of uniform random actions (seed 3) on each task: qpos, qvel and the
  reward (the guard's limits and the contacts).
- ``pixels:<Task>``: the endoscope and overview images after 25 expert steps from seed 5, each task.

Every registered task is fingerprinted (its spec: `roboscope_gym.tasks`), the goal-conditioned
ones with their own observation; a stream's key is the task's Gymnasium id without its namespace.

The simulation is deterministic on one machine and build: run `roboscope bench hashes` before and
after a change and compare; a stream that changes needs a reason.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import gymnasium as gym
import numpy as np

from roboscope_gym.bench.rcm import teleop_actions
from roboscope_gym.rcm.system import RCMSystem
from roboscope_gym.serialize import write_json
from roboscope_gym.tasks import REGISTRY
from roboscope_gym.teleop.devices.policy import expert_device


class _Stream:
    """A SHA-256 fed as the run goes (MuJoCo's arrays are views: they are read when added)."""

    def __init__(self):
        self._h = hashlib.sha256()

    def add(self, *parts) -> None:
        for a in parts:
            self._h.update(a if isinstance(a, bytes) else np.ascontiguousarray(np.asarray(a, dtype=np.float64)).tobytes())

    def digest(self) -> str:
        return self._h.hexdigest()[:16]


def tick_streams(seconds: float = 30.0, seed: int = 1) -> dict[str, str]:
    s = RCMSystem()
    s.reset()
    q, ev = _Stream(), _Stream()
    for a in teleop_actions(seconds, 125.0, seed=seed):
        r = s.tick(a)
        q.add(r.q, r.qd, r.jaw, r.rcm_error, r.held)
        ev.add(*(f"{e.rule}|{e.arm}|{e.level}|{e.value!r}|{e.limit!r}".encode() for e in r.events))
    return {"tick_q": q.digest(), "tick_events": ev.digest()}


def _make(env_id: str, **kwargs) -> gym.Env:
    """The env of `env_id`; a goal env keeps its own observation (it has no `obs_type="state"` view)."""
    goal = next(s for s in REGISTRY.values() if s.gym_id == env_id).kind == "goal"
    return gym.make(env_id, **({} if goal else kwargs))


def expert_stream(env_id: str, steps: int) -> str:
    env = _make(env_id, obs_type="state")
    u = env.unwrapped
    dev = expert_device(u)
    obs, info = env.reset(seed=7)
    dev.reset()
    h = _Stream()
    for t in range(steps):
        obs, r, term, trunc, info = env.step(dev.policy(obs))
        h.add(*(obs[k] for k in sorted(obs)))
        h.add([r, float(term), float(trunc), float(info["is_success"])], info["rcm_error"], u.data.qpos, u.data.qvel)
        if term or trunc:
            obs, info = env.reset(seed=8 + t)
            dev.reset()
    env.close()
    return h.digest()


def random_stream(env_id: str, steps: int = 300) -> str:
    env = _make(env_id, obs_type="state")
    n = env.action_space.shape[0]
    u = env.unwrapped
    rng = np.random.default_rng(3)
    env.reset(seed=3)
    h = _Stream()
    for t in range(steps):
        _, r, term, trunc, _ = env.step(rng.uniform(-1, 1, n))
        h.add(u.data.qpos, u.data.qvel, [r])
        if term or trunc:
            env.reset(seed=4 + t)
    env.close()
    return h.digest()


def pixel_stream(env_id: str) -> str:
    env = gym.make(env_id, cameras=("endoscope", "overview"))
    u = env.unwrapped
    dev = expert_device(u)
    obs, _ = env.reset(seed=5)
    dev.reset()
    for _ in range(25):
        obs, *_ = env.step(dev.policy(obs))
    pixels = u.render_scene(u.scene_state())
    env.close()
    h = _Stream()
    h.add(*(pixels[c].tobytes() for c in sorted(pixels)))
    return h.digest()


def run_all(out_dir: Path | None = None, console=None) -> dict[str, str]:
    from rich.console import Console

    console = console or Console()
    out: dict[str, str] = {}
    specs = sorted(REGISTRY.values(), key=lambda s: s.gym_id)
    with console.status("control ticks") as status:
        out.update(tick_streams())
        for spec in specs:
            status.update(f"expert on {spec.gym_id}")
            out[f"expert:{spec.gym_id.split('/')[1]}"] = expert_stream(spec.gym_id, spec.hash_steps)
        for spec in specs:
            status.update(f"random actions on {spec.gym_id}")
            out[f"random:{spec.gym_id.split('/')[1]}"] = random_stream(spec.gym_id)
        for spec in specs:
            status.update(f"images of {spec.gym_id}")
            out[f"pixels:{spec.gym_id.split('/')[1]}"] = pixel_stream(spec.gym_id)
    for k, v in out.items():
        console.print(f"{k:32s} {v}")
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        console.print(f"wrote {write_json(out_dir / 'sim_hashes.json', out)}")
    return out
