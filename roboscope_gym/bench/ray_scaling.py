"""What `roboscope eval --ray` gains: episodes per second and env steps per second of the same
seeded evaluation in one process (`policies.evaluate.evaluate`) and on a local Ray instance with
1, 2, ... workers (`distributed.evaluate.evaluate`), alternating, several rounds, medians.

Two rates per run: **end to end** (the call, from the start: the env and policy built, or the
Ray workers started, imports included; not `ray.init`, which a session pays once) and
**steady** (between the first and the last episode to finish: (n - 1) episodes over that time,
what a long run tends to). Every run's result is checked to be the one-process result.
"""

from __future__ import annotations

import os
import statistics
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import gymnasium as gym
from rich.console import Console
from rich.table import Table

from roboscope_gym.bench.provenance import stamp
from roboscope_gym.distributed import RayOptions, import_ray
from roboscope_gym.distributed import evaluate as distributed
from roboscope_gym.serialize import write_json
from roboscope_gym.tasks import REGISTRY, resolve_task_name

if TYPE_CHECKING:
    from roboscope_gym.envs.base import RoboScopeEnv



def _timed(fn) -> dict:
    """Run `fn(progress)`; its result and the rates from the episodes' finishing times."""
    t0 = time.perf_counter()
    ends: list[float] = []
    res = fn(lambda row: ends.append(time.perf_counter()))
    wall = time.perf_counter() - t0
    n = len(ends)
    out = {"wall_s": wall, "episodes_per_s": n / wall,
           "steady_episodes_per_s": (n - 1) / (ends[-1] - ends[0]) if n > 1 and ends[-1] > ends[0] else None}
    return {"rates": out, "result": res}


def run_all(out_dir: Path, task: str = "target_touch", episodes: int = 8, rounds: int = 3,
            workers: tuple[int, ...] = (1, 2), seed: int = 0, console=None) -> dict:
    # deferred: the evaluation pulls in numba and the experts (~0.6 s) that `roboscope --help`, which imports this
    # module for its options, does not need
    from roboscope_gym.policies.evaluate import evaluate

    console = console or Console()
    task = resolve_task_name(task)
    env = gym.make(REGISTRY[task].gym_id)
    dt = cast("RoboScopeEnv", env.unwrapped).dt
    env.close()
    ray = import_ray()
    t = time.perf_counter()
    ray.init(address="local", num_cpus=max(workers), include_dashboard=False, log_to_driver=False,
             logging_level="ERROR")
    init_s = time.perf_counter() - t
    configs = ["one process", *(f"ray {w}" for w in workers)]
    runs: dict[str, list[dict]] = {c: [] for c in configs}
    reference = None
    try:
        with console.status("timing") as status:
            for r in range(rounds):
                for c in configs:
                    status.update(f"round {r + 1} of {rounds}: {c}, {episodes} episodes")
                    if c == "one process":
                        run = _timed(lambda p: evaluate(task, "expert", episodes, seed, progress=p))
                    else:
                        w = int(c.split()[1])
                        run = _timed(lambda p, w=w: distributed.evaluate(task, "expert", episodes, seed, progress=p,
                                                                          options=RayOptions(workers=w)))
                    res = run["result"]
                    rows = res["episodes_detail"]
                    if reference is None:
                        reference = rows
                    if rows != reference:
                        raise AssertionError(f"{c}: the episodes differ from the first run's")
                    steps = sum(round(row["time_s"] / dt) for row in rows)  # each episode's env steps
                    runs[c].append({**run["rates"], "env_steps_per_s": steps / run["rates"]["wall_s"],
                                    "steady_env_steps_per_s": None if run["rates"]["steady_episodes_per_s"] is None
                                    else run["rates"]["steady_episodes_per_s"] * steps / episodes})
    finally:
        ray.shutdown()

    def median(c: str, key: str) -> float | None:
        values = [x[key] for x in runs[c] if x[key] is not None]
        return statistics.median(values) if values else None

    summary: dict[str,
                  dict[str, Any]] = {c: {k: median(c, k) for k in ("wall_s", "episodes_per_s", "steady_episodes_per_s",
                                                  "env_steps_per_s", "steady_env_steps_per_s")} for c in configs}
    base = summary["one process"]
    for c in configs:
        summary[c]["speedup_end_to_end"] = summary[c]["episodes_per_s"] / base["episodes_per_s"]
        if summary[c]["steady_episodes_per_s"] and base["steady_episodes_per_s"]:
            summary[c]["speedup_steady"] = summary[c]["steady_episodes_per_s"] / base["steady_episodes_per_s"]

    table = Table(title=f"expert on {task}: {episodes} seeded episodes per run, median of {rounds} rounds "
                        f"({os.cpu_count()} CPUs; ray.init {init_s:.1f} s, not counted)")
    for col in ("", "wall (s)", "episodes / s", "env steps / s", "x one process", "steady episodes / s", "x (steady)"):
        table.add_column(col, justify="right")
    for c in configs:
        s = summary[c]
        table.add_row(c, f"{s['wall_s']:.1f}", f"{s['episodes_per_s']:.2f}", f"{s['env_steps_per_s']:.0f}",
                      f"{s['speedup_end_to_end']:.2f}", f"{s['steady_episodes_per_s'] or float('nan'):.2f}",
                      f"{s.get('speedup_steady', float('nan')):.2f}")
    console.print(table)
    result = {"task": task, "policy": "expert", "episodes": episodes, "rounds": rounds, "seed": seed,
              "cpus": os.cpu_count(), "ray_init_s": init_s, "summary": summary, "runs": runs,
              "same_episodes_in_every_run": True}
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "ray_bench.json", stamp(result))
    console.print(f"wrote {out_dir / 'ray_bench.json'}")
    return result
