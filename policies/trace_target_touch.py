"""Trace a policy on one TargetTouch episode beside the scripted expert: per step, the active tip's
horizontal error and height above its target, the jaw-floor force, the policy's command for the
active tool and the expert's command at the same state (the expert is asked, never executed).

    uv run python policies/trace_target_touch.py CHECKPOINT --seed 2000001 --seconds 45 --out trace.json
    (--task-kwargs '{"near_scale": 0.003}': the task options the checkpoint's recording was made with)

Prints every 5th step near the target (within 12 mm horizontally) or while pressing (over 0.3 N),
and each switch of the active target; writes every step to --out. What it shows, on the funnel
expert's ACT (policies/README.md): where the policy stalls off a target and what the expert would
have commanded there.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from roboscope_gym.policies.evaluate import make_agent
from roboscope_gym.tasks import make_expert
from roboscope_gym.tasks.base import contact_force


def trace(policy: str, seed: int, seconds: float, task_kwargs: dict | None = None) -> list[dict]:
    env, act, reset = make_agent("target_touch", policy, task_kwargs, torch_threads=1)
    obs, _ = env.reset(seed=seed)
    reset()
    u = env.unwrapped
    task, view = u.task, u.view
    expert = make_expert("target_touch")
    expert.reset(view, task)
    rows: list[dict] = []
    for k in range(round(seconds / u.dt)):
        wanted = expert(view, task)  # asked at this state, before the policy's action moves it
        a = np.asarray(act(obs), float).reshape(10)
        active = min(task.active, task.n - 1)
        arm = task.arm_of(active)
        tip, target = view.tool_tip(arm), task.targets[active]
        force = max(contact_force(view.model, view.data, jaws, task._floor) for jaws in task._jaws)
        rows.append({"t": round(k * u.dt, 3), "active": int(task.active), "arm": arm,
                     "error_xy_mm": float(np.linalg.norm(tip[:2] - target[:2]) * 1e3),
                     "height_mm": float((tip[2] - target[2]) * 1e3), "floor_force_N": float(force),
                     "policy": a[5 * arm:5 * arm + 3].round(3).tolist(),
                     "expert": wanted[5 * arm:5 * arm + 3].round(3).tolist()})
        obs, _, term, trunc, info = env.step(a)
        if term or trunc:
            rows[-1]["end"] = "done" if term else f"truncated {info.get('safety_stop', '')}"
            break
    rows[-1]["touched"] = int(task.active)  # after the last step
    return rows


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("policy", help="a LeRobot checkpoint folder (.../pretrained_model), or 'expert'")
    p.add_argument("--seed", type=int, default=2_000_001, help="the episode's seed (a selection seed by default)")
    p.add_argument("--seconds", type=float, default=45.0)
    p.add_argument("--out", type=Path, default=None, help="JSON of every step")
    p.add_argument("--task-kwargs", type=json.loads, default={},
                   help="the task's options as JSON, those the checkpoint's recording was made with "
                        "(e.g. '{\"near_scale\": 0.003}')")
    args = p.parse_args(argv)
    rows = trace(args.policy, args.seed, args.seconds, args.task_kwargs)
    if args.out:
        args.out.write_text(json.dumps(rows))
    prev = None
    for i, r in enumerate(rows):
        if r["active"] != prev or (i % 5 == 0 and (r["error_xy_mm"] < 12 or r["floor_force_N"] > 0.3)):
            print(f"{r['t']:6.2f} s target {r['active']} (arm {r['arm']}): off {r['error_xy_mm']:5.1f} mm, "
                  f"{r['height_mm']:5.1f} mm up, floor {r['floor_force_N']:4.1f} N; policy {r['policy']} "
                  f"expert {r['expert']}")
        prev = r["active"]
    print(f"end: {rows[-1].get('end', 'time')}, targets touched {rows[-1]['touched']}, peak floor force "
          f"{max(r['floor_force_N'] for r in rows):.1f} N")


if __name__ == "__main__":
    main()
