"""Trace a policy on one single-object PegTransfer episode: per step, each tool's distance to the
point where it grips the object's fin (`grip_point`, what the expert aims at), its jaw opening,
the policy's grasp and tip commands, which tools' jaws touch the object, the object's height over
the board and its distance from the target peg, and the task's grasp counters.

    uv run python policies/trace_peg_transfer.py CHECKPOINT --seed 2000000 --seconds 30 --out trace.json

The PegTransfer expert is a script (a generator that keeps its place in the transfer), so unlike
`trace_target_touch.py` it cannot be asked what it would command at a state it did not reach
itself; run with 'expert' as CHECKPOINT for the expert's own trace on the same seed, to set the
two side by side. Prints every 5th step while a tool is within 15 mm of its fin, the object is off
the board, or a grasp command is non-zero, and every change of the grasp counters; writes every
step to --out.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from roboscope_gym.policies.evaluate import make_agent
from roboscope_gym.tasks.peg_transfer.task import board_top, grip_point, peg_top

TASK_KWARGS = {"n_objects": 1, "round_trip": False}


def trace(policy: str, seed: int, seconds: float) -> list[dict]:
    env, act, reset = make_agent("peg_transfer", policy, torch_threads=1, task_kwargs=TASK_KWARGS)
    obs, _ = env.reset(seed=seed)
    reset()
    u = env.unwrapped
    task, view = u.task, u.view
    k, _, to, _, _ = task.legs[0]
    peg = np.array([*task.pegs[to], peg_top()])
    jaw_open = view.cfg.tool.jaw_open
    roll0 = [view.roll_target(arm) for arm in (0, 1)]  # the expert rolls both tools +90 degrees first
    rows: list[dict] = []
    for i in range(round(seconds / u.dt)):
        a = np.asarray(act(obs), float).reshape(10)
        p, R = task.position(view, k), task.rotation(view, k)
        _, _, touch = task._contacts(view)
        rows.append({
            "t": round(i * u.dt, 3),
            "grip_mm": [round(float(np.linalg.norm(grip_point(p, R, arm) - view.tool_tip(arm))) * 1e3, 2)
                        for arm in (0, 1)],
            "to_grip_mm": [((grip_point(p, R, arm) - view.tool_tip(arm)) * 1e3).round(1).tolist() for arm in (0, 1)],
            "tip_up_mm": [round(float(view.tool_tip(arm)[2] - board_top()) * 1e3, 1) for arm in (0, 1)],
            "opening": [round(view.jaw_angle(arm) / jaw_open, 3) for arm in (0, 1)],
            "grasp_cmd": [round(float(a[5 * arm + 4]), 3) for arm in (0, 1)],
            "tip_cmd": [a[5 * arm:5 * arm + 3].round(3).tolist() for arm in (0, 1)],
            "roll_cmd": [round(float(a[5 * arm + 3]), 3) for arm in (0, 1)],
            "roll_deg": [round(float(np.degrees(view.roll_target(arm) - roll0[arm])), 1) for arm in (0, 1)],
            "touch": [bool(touch[k, 0]), bool(touch[k, 1])],
            "obj_up_mm": round(float(p[2] - board_top()) * 1e3, 1),
            "to_peg_mm": round(float(np.linalg.norm(p[:2] - peg[:2])) * 1e3, 1),
            "grasps": int(task.grasps), "failed": int(task.failed_grasps),
        })
        obs, _, term, trunc, info = env.step(a)
        if term or trunc:
            rows[-1]["end"] = "done" if term else f"truncated {info.get('safety_stop', '')}"
            break
    rows[-1]["placed"] = int(task.placed)
    return rows


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("policy", help="a LeRobot checkpoint folder (.../pretrained_model), or 'expert'")
    p.add_argument("--seed", type=int, default=2_000_000, help="the episode's seed (a selection seed by default)")
    p.add_argument("--seconds", type=float, default=30.0)
    p.add_argument("--out", type=Path, default=None, help="JSON of every step")
    args = p.parse_args(argv)
    rows = trace(args.policy, args.seed, args.seconds)
    if args.out:
        args.out.write_text(json.dumps(rows))
    prev = None
    for i, r in enumerate(rows):
        counters = (r["grasps"], r["failed"])
        near = min(r["grip_mm"]) < 15 or r["obj_up_mm"] > 3 or any(abs(g) > 0.05 for g in r["grasp_cmd"])
        if counters != prev or (i % 5 == 0 and near):
            print(f"{r['t']:6.2f} s grip L {r['grip_mm'][0]:5.1f} R {r['grip_mm'][1]:5.1f} mm, opening "
                  f"{r['opening'][0]:.2f}/{r['opening'][1]:.2f}, grasp cmd {r['grasp_cmd'][0]:+.2f}/"
                  f"{r['grasp_cmd'][1]:+.2f}, touch {''.join('LR'[a] for a in (0, 1) if r['touch'][a]) or '-'}, "
                  f"object {r['obj_up_mm']:4.1f} mm up, {r['to_peg_mm']:5.1f} mm from its peg; grasps "
                  f"{r['grasps']} failed {r['failed']}; roll {r['roll_deg'][0]:+.0f}/{r['roll_deg'][1]:+.0f} deg, cmd "
                  f"{r['roll_cmd'][0]:+.2f}/{r['roll_cmd'][1]:+.2f}; tip cmd L {r['tip_cmd'][0]} R {r['tip_cmd'][1]}")
        prev = counters
    print(f"end: {rows[-1].get('end', 'time')}, placed {rows[-1]['placed']}, grasps {rows[-1]['grasps']}, "
          f"failed grasps {rows[-1]['failed']}")


if __name__ == "__main__":
    main()
