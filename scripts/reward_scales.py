"""Measure each task's reward scale: the per-step rewards of its scripted expert and of a uniform
random policy, on a few seeds. `reward_mode="normalised"` divides a step's reward by the task's
`Task.reward_scale` (the 99th percentile of |reward| over both policies' steps, rounded) and clips to
[-1, 1]; this script prints the figures the scales were set from, and the share of steps the clip
touches at the scale in the code.

    uv run python scripts/reward_scales.py [--seeds 2] [--random-steps 250]
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import roboscope_gym
from roboscope_gym.tasks import REGISTRY, make_expert


def rewards(env_id: str, seeds: int, random_steps: int) -> tuple[np.ndarray, np.ndarray]:
    env = gym.make(env_id)
    u = env.unwrapped
    out = {"expert": [], "random": []}
    for s in range(seeds):
        obs, _ = env.reset(seed=s)
        ex = make_expert(u.task_name)
        ex.reset(u.view, u.task)
        done = False
        while not done:
            obs, r, term, trunc, _ = env.step(ex(u.view, u.task, obs))
            out["expert"].append(r)
            done = term or trunc
        env.reset(seed=100 + s)
        env.action_space.seed(100 + s)
        for _ in range(random_steps):
            _, r, term, trunc, _ = env.step(env.action_space.sample())
            out["random"].append(r)
            if term or trunc:
                env.reset()
    env.close()
    return np.array(out["expert"]), np.array(out["random"])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--random-steps", type=int, default=250)
    a = ap.parse_args()
    for spec in REGISTRY.values():
        if spec.kind != "plain":
            continue
        ex, rnd = rewards(spec.gym_id, a.seeds, a.random_steps)
        both = np.abs(np.concatenate([ex, rnd]))
        scale = getattr(roboscope_gym.tasks.make_task(spec.name), "reward_scale", float("nan"))
        print(f"{spec.gym_id:34s} expert mean {ex.mean():10.4g} min {ex.min():10.4g} max {ex.max():8.4g} | "
              f"random mean {rnd.mean():10.4g} min {rnd.min():10.4g} max {rnd.max():8.4g} | "
              f"p99|r| {np.percentile(both, 99):9.4g} | scale {scale:8.4g} clipped {np.mean(both > scale):.3%}")


if __name__ == "__main__":
    main()
