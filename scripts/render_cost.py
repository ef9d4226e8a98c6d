"""Render time per frame of the in-box cameras, as the recorder's render thread draws them: the
median over `--frames` (200) frames of `render_cameras` for each task's scene (the scripted expert
`--steps` steps into an episode, so the tools are in the box), 240 x 320 like the dataset's images.

    uv run python scripts/render_cost.py                # every task, the endoscope
    uv run python scripts/render_cost.py --cameras endoscope endoscope_fisheye

Run it on a commit before and after a change of the scene's lights or markers, on the same machine;
the figures in docs/twin.md ("The endoscope's light") are from this script. It prints one line per
task and camera: the median and the 90th percentile (ms).
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import mujoco
import numpy as np

import roboscope_gym  # noqa: F401 - registers the tasks
from roboscope_gym.model.cameras import make_renderer, render_cameras
from roboscope_gym.tasks import REGISTRY
from roboscope_gym.teleop.devices.policy import expert_device


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--steps", type=int, default=60, help="expert steps into the episode before timing")
    ap.add_argument("--cameras", nargs="+", default=["endoscope"])
    ap.add_argument("--size", type=int, nargs=2, default=(240, 320), metavar=("H", "W"))
    ap.add_argument("--tasks", nargs="*", default=None)
    args = ap.parse_args()
    print(f"render time per frame, {args.size[0]} x {args.size[1]}, median (p90) of {args.frames} frames, mujoco "
          f"{mujoco.__version__}")
    for name, spec in REGISTRY.items():
        if args.tasks and name not in args.tasks:
            continue
        env = gym.make(spec.gym_id, **({} if spec.kind == "goal" else {"obs_type": "state"}))
        u = env.unwrapped
        dev = expert_device(u)
        obs, _ = env.reset(seed=5)
        dev.reset()
        for _ in range(args.steps):
            obs, _, term, trunc, _ = env.step(dev.policy(obs))
            if term or trunc:
                break
        state = u.scene_state()  # with the task's markers where the code has them
        m = u.model
        renderer = make_renderer(m, *args.size)
        data = mujoco.MjData(m)
        for cam in args.cameras:
            render_cameras(renderer, m, data, state, (cam,))  # warm up (the lens's tables, GL state)
            ts = []
            for _ in range(args.frames):
                t0 = time.perf_counter()
                render_cameras(renderer, m, data, state, (cam,))
                ts.append(time.perf_counter() - t0)
            print(f"{name:22s} {cam:18s} {1e3 * statistics.median(ts):6.2f} ms ({1e3 * np.percentile(ts, 90):.2f})")
        renderer.close()
        env.close()


if __name__ == "__main__":
    main()
