"""The safety guard under adversarial actions: does the simulated robot stay safe, measured?

Drives every environment with the action patterns a learning policy or a careless trainee produces
(uniform random, bang-bang, every element held at +1 or -1, one axis held, roll only) and reads
MuJoCo's own state after every control tick: the shaft's distance from its port, how far any joint
is past its limit, the external force on each tool. The goals (docs/safety.md): the shaft
never more than 1.0 mm off its port axis, no joint past its limit, and no force above the limit
except the named transient (the first control period of a contact, before the measured rules have
seen it), each such tick a reported ``tool_force`` clip or stop.
"""

from __future__ import annotations

import platform
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.progress import Progress
from rich.table import Table

from roboscope_gym.bench.provenance import stamp
from roboscope_gym.config import DEFAULT
from roboscope_gym.serialize import write_json
from roboscope_gym.tasks import REGISTRY

#: the goals the bench checks (m, rad)
RCM_GOAL = 0.0010
JOINT_GOAL = 0.0
MEASURED_RULES = ("rcm_measured", "following", "joint_limit_measured", "tool_force")


def patterns(rng: np.random.Generator, n: int) -> Iterator[tuple[str, np.ndarray]]:
    """(name, n x 10 actions) for every adversarial pattern."""
    yield "random", rng.uniform(-1.0, 1.0, (n, 10))
    yield "bang_bang", rng.choice([-1.0, 1.0], (n, 10))
    yield "hold_+1", np.ones((n, 10))
    yield "hold_-1", -np.ones((n, 10))
    for axis, label in enumerate(("in_out", "left_right", "up_down")):
        for sign in (1.0, -1.0):
            a = np.zeros((n, 10))
            a[:, axis] = a[:, 5 + axis] = sign
            yield f"{label}_{'+' if sign > 0 else '-'}", a
    a = np.zeros((n, 10))
    a[:, 3], a[:, 8] = 1.0, -1.0  # the tools roll opposite ways
    yield "roll_only", a
    # switching every 50 steps between random holds: long mixed runs
    k = np.repeat(rng.choice([-1.0, 0.0, 1.0], (n // 50 + 1, 10)), 50, axis=0)[:n]
    yield "mixed_holds", k


def stress(task: str, actions: np.ndarray, seed: int = 0) -> dict:
    """Run `actions` on `task` (resetting whenever an episode ends) and return the measured maxima
    over every control tick, with the ticks where the force exceeded the limit."""
    # deferred: the env pulls in MuJoCo, Pinocchio and numba (~1 s) that `roboscope --help`, which imports this
    # module for its options, does not need
    from roboscope_gym.envs.base import RoboScopeEnv

    env = RoboScopeEnv(task)
    rt = env.runtime
    lower = np.array([k.lower for k in rt.system.kin])
    upper = np.array([k.upper for k in rt.system.kin])
    limit = env.cfg.safety.force_limit
    env.reset(seed=seed)
    out: dict[str, Any] = {"task": task, "steps": len(actions), "ticks": 0, "rcm_max_m": 0.0,
                           "joint_past_limit_max_rad": -np.inf,
           "force_max_N": 0.0, "ticks_over_force_limit": 0, "unreported_over_limit": 0, "episodes_ended": 0,
           "safety_stops": {}, "measured_events": {}}
    for t, a in enumerate(actions):
        rt.begin_step()
        for _ in range(rt.ticks_per_step):
            n_before = len(rt.events)
            unstable = rt.tick(a)
            s = rt.twin.read()
            out["ticks"] += 1
            out["rcm_max_m"] = max(out["rcm_max_m"], rt.rcm_error(0), rt.rcm_error(1))
            out["joint_past_limit_max_rad"] = max(out["joint_past_limit_max_rad"],
                                                  float(np.max(np.maximum(lower - s.q, s.q - upper))))
            f = float(np.sqrt((s.force * s.force).sum(axis=1)).max())
            out["force_max_N"] = max(out["force_max_N"], f)
            if f > limit:
                out["ticks_over_force_limit"] += 1
                tick_events = rt.events[n_before:]
                if not any(e.rule == "tool_force" and e.level in ("clip", "stop") for e in tick_events):
                    out["unreported_over_limit"] += 1
            if unstable:
                break
        _, _, terminated, truncated, info = env.step_result(render=False)
        for e in info["safety_events"]:
            if e.rule in MEASURED_RULES:
                key = f"{e.rule}.{e.level}"
                out["measured_events"][key] = out["measured_events"].get(key, 0) + 1
        if "safety_stop" in info:
            rule = info["safety_stop"]["rule"]
            out["safety_stops"][rule] = out["safety_stops"].get(rule, 0) + 1
        if terminated or truncated:
            out["episodes_ended"] += 1
            env.reset(seed=seed + t + 1)
    env.close()
    return out


def run_all(out: Path, steps: int = 2000, tasks: tuple[str, ...] | None = None, seed: int = 0) -> dict:
    """Every task under every pattern for `steps` steps: print a table, write guard.json and
    guard.png to `out`. Returns the results."""
    tasks = tasks or tuple(REGISTRY)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    console = Console()
    names = [name for name, _ in patterns(np.random.default_rng(seed), 1)]
    results = []
    with Progress(console=console, transient=True) as bar:
        job = bar.add_task("guard bench", total=len(tasks) * len(names))
        for task in tasks:
            for name, actions in patterns(np.random.default_rng(seed), steps):
                r = stress(task, actions, seed)
                r["pattern"] = name
                results.append(r)
                bar.advance(job)
    s = DEFAULT.safety
    summary = {
        "rcm_max_m": max(r["rcm_max_m"] for r in results),
        "joint_past_limit_max_rad": max(r["joint_past_limit_max_rad"] for r in results),
        "force_max_N": max(r["force_max_N"] for r in results),
        "ticks": sum(r["ticks"] for r in results),
        "ticks_over_force_limit": sum(r["ticks_over_force_limit"] for r in results),
        "unreported_over_limit": sum(r["unreported_over_limit"] for r in results),
        "goals": {"rcm_max_m": RCM_GOAL, "joint_past_limit_max_rad": JOINT_GOAL, "force_limit_N": s.force_limit},
    }
    summary["met"] = bool(summary["rcm_max_m"] <= RCM_GOAL and summary["joint_past_limit_max_rad"] <= JOINT_GOAL
                          and summary["unreported_over_limit"] == 0)
    table = Table(title=f"safety guard, {steps} steps per task and pattern (measured in MuJoCo after every tick)")
    for col in ("task", "pattern", "RCM max mm", "joint vs limit mrad (<0 inside)", "force max N", "ticks > limit",
                "stops"):
        table.add_column(col)
    for r in results:
        table.add_row(r["task"], r["pattern"], f"{r['rcm_max_m'] * 1e3:.2f}",
                      f"{r['joint_past_limit_max_rad'] * 1e3:.1f}",
                      f"{r['force_max_N']:.1f}", str(r["ticks_over_force_limit"]),
                      ", ".join(f"{k} {v}" for k, v in r["safety_stops"].items()) or "-")
    console.print(table)
    console.print(f"worst: shaft {summary['rcm_max_m'] * 1e3:.2f} mm off its port (goal <= {RCM_GOAL * 1e3:.1f}), "
                  f"{_joints(summary['joint_past_limit_max_rad'])}, "
                  f"force {summary['force_max_N']:.1f} N; {summary['ticks_over_force_limit']} of {summary['ticks']} "
                  f"ticks over the {s.force_limit:.0f} N limit, {summary['unreported_over_limit']} of them unreported. "
                  f"Goals {'met' if summary['met'] else 'NOT met'}.")
    data = {"steps": steps, "seed": seed, "machine": platform.platform(), "summary": summary, "runs": results}
    write_json(out / "guard.json", stamp(data))
    _plot(results, out / "guard.png", steps)
    console.print(f"wrote {out / 'guard.json'} and {out / 'guard.png'}")
    return data


def _joints(past: float) -> str:
    """How close the joints came to their limits, in words (`past` > 0: beyond them, rad)."""
    if past > 0:
        return f"a joint {past * 1e3:.1f} mrad PAST its limit (goal: none)"
    return f"every joint at least {-past * 1e3:.1f} mrad inside its limits"


def _plot(results: list[dict], path: Path, steps: int) -> None:
    # deferred: matplotlib (~0.8 s with pyplot) only draws the figure
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # deferred with matplotlib, once its backend is set

    tasks = list(dict.fromkeys(r["task"] for r in results))
    pats = list(dict.fromkeys(r["pattern"] for r in results))
    s = DEFAULT.safety
    panels: list[tuple[str, Callable[[dict], float], list[tuple[float, str]]]] = [
        ("measured RCM error, max (mm)", lambda r: r["rcm_max_m"] * 1e3,
         [(RCM_GOAL * 1e3, "goal 1.0 mm"), (s.rcm_measured_stop * 1e3, "stop")]),
        ("force on a tool, max (N)", lambda r: r["force_max_N"],
         [(s.force_limit, "limit"), (s.force_stop, "stop")]),
    ]
    fig, axes = plt.subplots(1, 2, figsize=(13, 0.35 * len(pats) * len(tasks) / 2 + 2.5), constrained_layout=True)
    height = 0.8 / len(tasks)
    for ax, (title, value, lines) in zip(axes, panels, strict=True):
        for k, task in enumerate(tasks):
            vals = [value(next(r for r in results if r["task"] == task and r["pattern"] == p)) for p in pats]
            ax.barh(np.arange(len(pats)) + k * height, vals, height, label=task)
        for j, (x, label) in enumerate(lines):
            ax.axvline(x, color="red" if label.startswith(("goal", "limit")) else "black", ls="--", lw=1)
            ax.text(x, len(pats) - 0.1 + 0.45 * j, f" {label}", fontsize=8, va="bottom")  # under the bars
        ax.set_yticks(np.arange(len(pats)) + 0.4 - height / 2, pats)
        ax.set_ylim(len(pats) + 0.9, -0.3)  # top to bottom, room for the line labels
        ax.set_title(title)
        ax.grid(axis="x", alpha=0.3)
    axes[0].legend(fontsize=8, loc="center right")
    fig.suptitle(f"safety guard under adversarial actions ({steps} steps each, MuJoCo state after every control tick)")
    fig.savefig(path, dpi=100)
    plt.close(fig)
