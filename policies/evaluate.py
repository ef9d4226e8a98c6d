"""Evaluate a policy on a task over seeded episodes: success rate, time, and the task's metrics."""

from __future__ import annotations

import json
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import roboscope_gym.envs  # noqa: F401  (registers the environments)
from policies.experts import make_expert


def evaluate(task: str, policy: str = "expert", episodes: int = 10, seed: int = 0, progress=None) -> dict:
    from tasks import TASKS

    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; choose one of {sorted(TASKS)}")
    if policy != "expert":
        raise ValueError(f"unknown policy {policy!r}; this version evaluates the scripted 'expert'")
    if episodes < 1:
        raise ValueError(f"episodes must be at least 1, got {episodes}")
    env = gym.make(TASKS[task].gym_id)
    agent = make_expert(task)
    rows = []
    t0 = time.perf_counter()
    steps = 0
    for ep in range(episodes):
        obs, info = env.reset(seed=seed + ep)
        agent.reset(env.unwrapped)
        while True:
            obs, _, term, trunc, info = env.step(agent(env.unwrapped, obs))
            steps += 1
            if term or trunc:
                break
        rows.append({"seed": seed + ep, "success": bool(info["is_success"]), "time_s": info["time"],
                     "truncated": bool(trunc), **info["metrics"]})
        if progress is not None:
            progress()
    env.close()
    keys = [k for k in rows[0] if k not in ("seed", "success", "truncated")]
    return {
        "task": task,
        "policy": policy,
        "episodes": episodes,
        "success_rate": float(np.mean([r["success"] for r in rows])),
        "mean": {k: float(np.mean([r[k] for r in rows])) for k in keys},
        "episodes_detail": rows,
        "steps_per_second": steps / (time.perf_counter() - t0),
    }


def run(task: str, policy: str, episodes: int, seed: int, out: Path | None, console=None) -> dict:
    from rich.console import Console
    from rich.progress import Progress
    from rich.table import Table

    console = console or Console()
    with Progress(console=console, transient=True) as bar:
        t = bar.add_task(f"{policy} on {task}", total=episodes)
        res = evaluate(task, policy, episodes, seed, progress=lambda: bar.advance(t))
    table = Table(title=f"{policy} on {task}: {episodes} seeded episodes (seeds {seed}..{seed + episodes - 1})")
    table.add_column("metric")
    table.add_column("value", justify="right")
    table.add_row("success rate", f"{res['success_rate']:.1%}")
    for k, v in res["mean"].items():
        table.add_row(f"mean {k}", f"{v:.4g}")
    table.add_row("env steps / s", f"{res['steps_per_second']:.0f}")
    console.print(table)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        path = out / f"eval_{task}_{policy}.json"
        path.write_text(json.dumps(res, indent=2))
        console.print(f"wrote {path}")
    return res
