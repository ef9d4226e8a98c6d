"""The safety guard under adversarial actions: does the simulated robot stay safe, measured?

Drives every environment with the action patterns a learning policy or a careless trainee produces
(uniform random, bang-bang, every element held at +1 or -1, one axis held, roll only, and the
families of issue 27: random holds switched at four rates, continuous holds, withdrawn with the
lateral signs flipped, the tilt limit then a full-speed roll, huge actions, sinusoids, roll
reversals) and reads MuJoCo's own state after every *physics step* (two per control tick) through
`probe.PhysicsProbe`, independent of the guard: the shaft's distance from its port, how far any
joint is past its limit, the force on each tool. The goals (docs/safety.md): the shaft never more
than 1.0 mm off its port axis, no joint past its limit, every physics step over the force limit
or past the measured RCM stop reported in its step's events, and `safety_stop="penalty"` never
locked (the bench runs the default "truncate"; the tests run penalty mode too).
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


def _holds(rng: np.random.Generator, n: int, every: int, values) -> np.ndarray:
    """n x 10 actions held `every` steps at a time, each hold drawn by `values(rng, shape)`."""
    return np.repeat(values(rng, (n // every + 1, 10)), every, axis=0)[:n]


def patterns(rng: np.random.Generator, n: int) -> Iterator[tuple[str, np.ndarray]]:
    """(name, n x 10 actions) for every adversarial pattern: the first set (random, bang-bang,
    held, one axis, roll only, mixed holds) and the families of issue 27 (holds switched at
    several rates, continuous holds, withdrawn with the lateral signs flipped, the tilt limit then
    a full-speed roll, huge actions, sinusoids) with the bench's own (roll reversals)."""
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
    # switching between random holds in {-1, 0, 1}: long mixed runs, at four rates
    for every in (10, 25, 50, 100):
        yield f"holds_{every}", _holds(rng, n, every, lambda r, shape: r.choice([-1.0, 0.0, 1.0], shape))
    yield "uniform_holds_25", _holds(rng, n, 25, lambda r, shape: r.uniform(-1.0, 1.0, shape))
    # withdrawn (in_out -1), the lateral and up/down signs flipped every 15 steps
    a = np.zeros((n, 10))
    a[:, 0] = a[:, 5] = -1.0
    flips = np.where((np.arange(n) // 15) % 2 == 0, 1.0, -1.0)
    a[:, 1] = a[:, 6] = flips
    a[:, 2] = a[:, 7] = -flips
    yield "withdrawn_flips_15", a
    # pushed sideways to the tilt limit, then rolled at full speed (and back, every 60 steps)
    a = np.zeros((n, 10))
    a[:, 1], a[:, 6] = 1.0, -1.0
    t = np.arange(n)
    rolling = t >= min(n // 4, 100)
    a[rolling, 3] = a[rolling, 8] = np.where(((t[rolling] // 60) % 2) == 0, 1.0, -1.0)
    yield "tilt_then_roll", a
    # actions far out of range (clipped to +-1 and reported): every 25 steps new signs
    for size in (1e9, 1e300):
        yield f"huge_{size:.0e}", _holds(rng, n, 25, lambda r, shape, s=size: r.choice([-s, s], shape))
    # sinusoids on each axis at 0.5-5 Hz (the env steps at 25 Hz)
    tt = np.arange(n)[:, None] / DEFAULT.control.env_rate_hz
    freq = np.linspace(0.5, 5.0, 10)[rng.permutation(10)]
    yield "sinusoids", np.sin(2 * np.pi * freq * tt + rng.uniform(0, 2 * np.pi, 10))
    # the bench's own: full-speed roll reversed every 10 steps while the tools move in and out
    a = np.zeros((n, 10))
    a[:, 3] = a[:, 8] = np.where((np.arange(n) // 10) % 2 == 0, 1.0, -1.0)
    a[:, 0] = a[:, 5] = np.where((np.arange(n) // 35) % 2 == 0, 1.0, -1.0)
    yield "roll_reversals", a


#: the families of issue 27 and the bench's own (each a pattern of `patterns`)
FAMILIES = ("holds_10", "holds_25", "holds_50", "holds_100", "uniform_holds_25", "withdrawn_flips_15",
            "tilt_then_roll", "huge_1e+09", "huge_1e+300", "sinusoids", "roll_reversals")


def stress(task: str, actions: np.ndarray, seed: int = 0, **env_kwargs) -> dict:
    """Run `actions` on `task` (resetting whenever an episode ends) and return the maxima measured
    after every physics step by `probe.PhysicsProbe` (raw MuJoCo state, independent of the guard),
    with the excursions (a physics step over the force limit or past the measured RCM stop) and
    those the step's events did not report."""
    # deferred: the env and the probe pull in MuJoCo, Pinocchio and numba (~1 s) that `roboscope --help`, which
    # imports this module for its options, does not need
    from roboscope_gym.bench.probe import PhysicsProbe
    from roboscope_gym.envs.base import RoboScopeEnv

    env = RoboScopeEnv(task, **env_kwargs)
    rt = env.runtime
    probe = PhysicsProbe(rt.twin.model, rt.twin.data, env.cfg).attach(rt.twin)
    s = env.cfg.safety
    env.reset(seed=seed)
    probe.take()
    out: dict[str, Any] = {"task": task, "steps": len(actions), "ticks": 0, "physics_steps": 0, "rcm_max_m": 0.0,
                           "joint_past_limit_max_rad": -np.inf, "force_max_N": 0.0, "contact_force_max_N": 0.0,
                           "info_rcm_max_m": 0.0, "ticks_over_force_limit": 0, "unreported_over_limit": 0,
                           "steps_past_rcm_stop": 0, "unreported_past_rcm_stop": 0, "episodes_ended": 0,
                           "stopped_run_max": 0, "safety_stops": {}, "measured_events": {}}
    stopped_run = 0
    for t, a in enumerate(actions):
        _, _, terminated, truncated, info = env.step(a)
        rows = probe.take()
        out["ticks"] += rt.ticks_per_step
        out["physics_steps"] += len(rows)
        if len(rows):
            out["rcm_max_m"] = max(out["rcm_max_m"], float(rows[:, 0].max()))
            out["joint_past_limit_max_rad"] = max(out["joint_past_limit_max_rad"], float(rows[:, 1].max()))
            out["force_max_N"] = max(out["force_max_N"], float(rows[:, 2].max()))
            out["contact_force_max_N"] = max(out["contact_force_max_N"], float(rows[:, 3].max()))
        out["info_rcm_max_m"] = max(out["info_rcm_max_m"], float(np.max(info["rcm_error"])))
        events = info["safety_events"]
        over = int((rows[:, 2].max(axis=1) > s.force_limit).sum()) if len(rows) else 0
        if over:
            out["ticks_over_force_limit"] += over
            if not any(e.rule == "tool_force" and e.level in ("clip", "stop") for e in events):
                out["unreported_over_limit"] += over
        past = int((rows[:, 0].max(axis=1) > s.rcm_measured_stop).sum()) if len(rows) else 0
        if past:
            out["steps_past_rcm_stop"] += past
            # reported: a stop, or (a shaft that stays past the stop, no worse) a warning past it
            if not any(e.rule == "rcm_measured" and e.value >= s.rcm_measured_stop for e in events):
                out["unreported_past_rcm_stop"] += past
        for e in events:
            if e.rule in MEASURED_RULES:
                key = f"{e.rule}.{e.level}"
                out["measured_events"][key] = out["measured_events"].get(key, 0) + 1
        if "safety_stop" in info:
            rule = info["safety_stop"]["rule"]
            out["safety_stops"][rule] = out["safety_stops"].get(rule, 0) + 1
            stopped_run += 1
            out["stopped_run_max"] = max(out["stopped_run_max"], stopped_run)
        else:
            stopped_run = 0
        if terminated or truncated:
            out["episodes_ended"] += 1
            env.reset(seed=seed + t + 1)
            probe.take()
    env.close()
    return out


def run_all(out: Path, steps: int = 2000, tasks: tuple[str, ...] | None = None, seed: int = 0,
            only: tuple[str, ...] | None = None) -> dict:
    """Every task under every pattern (or the patterns `only` names) for `steps` steps: print a
    table, write guard.json and guard.png to `out`. Returns the results."""
    tasks = tasks or tuple(REGISTRY)
    names = [name for name, _ in patterns(np.random.default_rng(seed), 1)]
    unknown = sorted(set(only or ()) - set(names))
    if unknown:
        raise ValueError(f"unknown action pattern(s) {unknown}; choose from {names}")
    names = [n for n in names if only is None or n in only]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    console = Console()
    results = []
    with Progress(console=console, transient=True) as bar:
        job = bar.add_task("guard bench", total=len(tasks) * len(names))
        for task in tasks:
            for name, actions in patterns(np.random.default_rng(seed), steps):
                if name not in names:
                    continue
                r = stress(task, actions, seed)
                r["pattern"] = name
                results.append(r)
                bar.advance(job)
                if not console.is_terminal:  # the bar shows nothing in a log: a line per run
                    console.print(f"[{len(results)}/{len(tasks) * len(names)}] {task} {name}: shaft "
                                  f"{r['rcm_max_m'] * 1e3:.3f} mm, joints "
                                  f"{r['joint_past_limit_max_rad'] * 1e3:+.1f} mrad, force {r['force_max_N']:.1f} N",
                                  highlight=False)
    s = DEFAULT.safety
    summary = {
        "rcm_max_m": max(r["rcm_max_m"] for r in results),
        "joint_past_limit_max_rad": max(r["joint_past_limit_max_rad"] for r in results),
        "force_max_N": max(r["force_max_N"] for r in results),
        "ticks": sum(r["ticks"] for r in results),
        "physics_steps": sum(r["physics_steps"] for r in results),
        "ticks_over_force_limit": sum(r["ticks_over_force_limit"] for r in results),
        "unreported_over_limit": sum(r["unreported_over_limit"] for r in results),
        "steps_past_rcm_stop": sum(r["steps_past_rcm_stop"] for r in results),
        "unreported_past_rcm_stop": sum(r["unreported_past_rcm_stop"] for r in results),
        "goals": {"rcm_max_m": RCM_GOAL, "joint_past_limit_max_rad": JOINT_GOAL, "force_limit_N": s.force_limit},
    }
    summary["met"] = bool(summary["rcm_max_m"] <= RCM_GOAL and summary["joint_past_limit_max_rad"] <= JOINT_GOAL
                          and summary["unreported_over_limit"] == 0 and summary["unreported_past_rcm_stop"] == 0)
    table = Table(title=f"safety guard, {steps} steps per task and pattern (raw MuJoCo state after every physics "
                        "step)")
    for col in ("task", "pattern", "RCM max mm", "joint vs limit mrad (<0 inside)", "force max N",
                "steps > force limit (unreported)", "steps past RCM stop (unreported)", "stops"):
        table.add_column(col)
    for r in results:
        table.add_row(r["task"], r["pattern"], f"{r['rcm_max_m'] * 1e3:.2f}",
                      f"{r['joint_past_limit_max_rad'] * 1e3:.1f}",
                      f"{r['force_max_N']:.1f}", f"{r['ticks_over_force_limit']} ({r['unreported_over_limit']})",
                      f"{r['steps_past_rcm_stop']} ({r['unreported_past_rcm_stop']})",
                      ", ".join(f"{k} {v}" for k, v in r["safety_stops"].items()) or "-")
    console.print(table)
    console.print(f"worst: shaft {summary['rcm_max_m'] * 1e3:.2f} mm off its port (goal <= {RCM_GOAL * 1e3:.1f}), "
                  f"{_joints(summary['joint_past_limit_max_rad'])}, "
                  f"force {summary['force_max_N']:.1f} N; {summary['ticks_over_force_limit']} of "
                  f"{summary['physics_steps']} physics steps over the {s.force_limit:.0f} N limit, "
                  f"{summary['unreported_over_limit']} of them unreported; {summary['steps_past_rcm_stop']} past the "
                  f"measured RCM stop, {summary['unreported_past_rcm_stop']} of them unreported. "
                  f"Goals {'met' if summary['met'] else 'NOT met'}.")
    data = {"steps": steps, "seed": seed, "patterns": names, "machine": platform.platform(), "summary": summary,
            "runs": results}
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
        ("shaft off its port axis, max over the physics steps (mm)", lambda r: r["rcm_max_m"] * 1e3,
         [(RCM_GOAL * 1e3, "goal 1.0 mm"), (s.rcm_measured_stop * 1e3, "stop")]),
        ("net force on a tool, max over the physics steps (N)", lambda r: r["force_max_N"],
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
    fig.suptitle(f"safety guard under adversarial actions ({steps} steps each, MuJoCo state after every physics step)")
    fig.savefig(path, dpi=100)
    plt.close(fig)
