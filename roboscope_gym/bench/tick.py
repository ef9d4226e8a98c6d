"""Speed of one control tick for both arms (controller + safety guard), and what it is made of.

Runs the keyboard-like teleoperation sequence of the RCM bench through `RCMSystem.tick` and times
every tick; then times the parts on the same states: the targets, each controller step, the
guard's arm kinematics, its collision query and its compiled rule passes. Medians and p99 of one run; the machine is shared, so compare
figures from the same run only.
"""

from __future__ import annotations

import platform
import time
from pathlib import Path

import numpy as np

from roboscope_gym.bench.provenance import stamp
from roboscope_gym.bench.rcm import teleop_actions
from roboscope_gym.config import DEFAULT, RoboScopeConfig
from roboscope_gym.rcm.controllers import DEFAULT_CONTROLLER
from roboscope_gym.rcm.system import RCMSystem
from roboscope_gym.safety import program
from roboscope_gym.serialize import write_json


def _stats(samples_s: list[float]) -> dict[str, float]:
    us = np.asarray(samples_s) * 1e6
    return {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)), "mean_us": float(us.mean())}


def time_ticks(controller: str = DEFAULT_CONTROLLER, seconds: float = 30.0, cfg: RoboScopeConfig = DEFAULT,
               warmup: int = 200, progress=None) -> dict:
    system = RCMSystem(controller, cfg)
    system.reset()
    actions = teleop_actions(seconds, 1.0 / system.dt, seed=1)
    for a in actions[:warmup]:  # compile the kernels, fill caches
        system.tick(a)
    system.reset()
    total, targets, ctl, guard = [], [], [], []
    g = system.guard
    parts_s: dict[str, list[float]] = {"arm kinematics + metrics": [], "collision query": [], "compiled clip pass": [],
                                       "compiled check pass": []}
    pc = time.perf_counter
    for a in actions:
        t0 = pc()
        system.tick(a)
        total.append(pc() - t0)
        if progress is not None:
            progress()
    # the parts, on the states of a second pass (each timed alone, so their sum exceeds the tick)
    system.reset()
    for a in actions[: len(actions) // 3]:
        q_prev = system.q.copy()
        t0 = pc()
        for i, tgt in enumerate(system.targets):
            tgt.apply(a[5 * i : 5 * i + 5], system.speeds[i].value, system.dt)
        t1 = pc()
        q_new = np.array([c.step(t.tip, t.roll, system.dt) for c, t in zip(system.controllers, system.targets)])
        t2 = pc()
        # the guard's parts on copies of its state (the compiled rules run as one pass each phase)
        prev, has, q = g._prev.copy(), g._has.copy(), q_new.copy()
        flags = np.zeros_like(g._flags)
        s0 = pc()
        program.clip_pass(g._fast_clip, g._params, q_prev, q, system.dt, g._events, 0, flags)
        s1 = pc()
        g._evaluate(q, collisions=False)
        s2 = pc()
        if g._collision is not None:
            g._collision._key = None  # time the real collision query, not the cached answer
        g._nearest(q)
        s3 = pc()
        program.check_pass(g._fast_check, g._params, g.metrics, prev, has, q_prev, q, g._events, 0, flags, g._accept)
        s4 = pc()
        for k, v in zip(parts_s, (s2 - s1, s3 - s2, s1 - s0, s4 - s3)):
            parts_s[k].append(v)
        t3 = pc()
        res = g.check(q_prev, q_new, system.dt)
        guard.append(pc() - t3)
        targets.append(t1 - t0)
        ctl.append(t2 - t1)
        # keep the system consistent with what the guard decided
        for i in range(2):
            system.controllers[i].sync(res.q_cmd[i])
        system.q = res.q_cmd
    parts = {
        "targets (both tools)": _stats(targets),
        f"controller {controller} (both arms)": _stats(ctl),
        "guard (all rules, both arms)": _stats(guard),
        **{f"guard: {k}": _stats(v) for k, v in parts_s.items()},
    }
    return {"controller": controller, "ticks": len(total), "tick": _stats(total), "parts": parts}


def run_all(out_dir: Path, seconds: float = 30.0, console=None) -> dict:
    from rich.console import Console
    from rich.progress import Progress
    from rich.table import Table

    console = console or Console()
    runs = []
    with Progress(console=console, transient=True) as bar:
        for ctl in ("closed_loop", "paper"):
            task = bar.add_task(f"timing {ctl}", total=int(seconds * DEFAULT.control.rate_hz))
            runs.append(time_ticks(ctl, seconds, progress=lambda t=task: bar.advance(t)))
    table = Table(title="One control tick, both arms (controller + safety guard), this machine")
    for col in ("what", "median (us)", "p99 (us)"):
        table.add_column(col, justify="right")
    for r in runs:
        table.add_row(f"[b]tick, {r['controller']}[/]", f"{r['tick']['median_us']:.1f}", f"{r['tick']['p99_us']:.1f}")
        for name, st in r["parts"].items():
            table.add_row(f"  {name}", f"{st['median_us']:.1f}", f"{st['p99_us']:.1f}")
    console.print(table)
    main = runs[0]
    dominant = max((k for k in main["parts"] if not k.startswith("guard:")),
                   key=lambda k: main["parts"][k]["median_us"])
    ok_med = main["tick"]["median_us"] <= 200.0
    ok_p99 = main["tick"]["p99_us"] <= 1000.0
    console.print(f"  {'[green]met[/]' if ok_med else '[red]MISSED[/]'} median <= 200 us; "
                  f"{'[green]met[/]' if ok_p99 else '[red]MISSED[/]'} p99 <= 1000 us; "
                  f"periods: UR e-Series 2000 us, CB3 8000 us; largest part: {dominant}")
    result = {
        "machine": {"python": platform.python_version(), "processor": platform.processor() or platform.machine(),
                    "cpus": __import__("os").cpu_count()},
        "runs": runs,
        "targets_us": {"median": 200.0, "p99": 1000.0},
        "met": {"median": ok_med, "p99": ok_p99},
        "largest_part": dominant,
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "tick_bench.json", stamp(result))
    console.print(f"wrote {out_dir / 'tick_bench.json'}")
    return result
