"""The leaderboard page (docs/leaderboard.md, generated at build time) from docs/leaderboard.json: a
copy of what `roboscope benchmark` wrote (``results/benchmark/leaderboard.json``), committed so that
a fresh clone builds the page without running the benchmark. The table's cells are rendered by the
command's own code (`roboscope_gym.bench.leaderboard.markdown`), so the page and the command's
``leaderboard.md`` cannot drift apart.

Beside it, as context, what other suites' papers and code report for their baselines, on *their*
tasks (`CONTEXT`): only figures read in a source named in docs/sources.md.
"""

from __future__ import annotations

import json
from pathlib import Path

JSON = Path(__file__).resolve().parents[1] / "leaderboard.json"

#: other suites' baselines, on other tasks: (suite, task, method, figure, where it is reported)
CONTEXT = [
    ("ALOHA sim (gym-aloha)", "transfer cube", "ACT, 50 scripted demonstrations", "about 90 %",
     "the ACT repository's README (Zhao, tonyzhaozh/act), *Simulated experiments*"),
    ("ALOHA sim (gym-aloha)", "bimanual insertion", "ACT, 50 scripted demonstrations", "about 50 %",
     "the ACT repository's README (Zhao, tonyzhaozh/act), *Simulated experiments*"),
    ("ALOHA sim (gym-aloha)", "transfer cube", "LeRobot's ACT, human demonstrations", "87.6 % of 500 episodes",
     "LeRobot's model card `lerobot/act_aloha_sim_transfer_cube_human`, *Evaluation*"),
    ("ALOHA sim (gym-aloha)", "transfer cube", "ACT from the original repository, same data and evaluation",
     "68.0 % of 500 episodes", "the same model card"),
]

#: what was looked for and not confirmed: said on the page instead of a number
NOT_CONFIRMED = [
    ("**ALOHA paper** (Zhao, Kumar, Levine, Finn, *Learning Fine-Grained Bimanual Manipulation with Low-Cost "
    "Hardware*, RSS 2023): its table of simulated success rates (ACT against the other baselines, scripted and "
    "human data) could not be read in a source available here; the two ACT figures above are its code's README, "
    "not its table."),
    ("**SurRoL** (Xu, Li, Lu, Liu, Dou, Heng, *SurRoL: An Open-source Reinforcement Learning Centered and dVRK "
    "Compatible Platform for Surgical Robot Learning*, IROS 2021): only its abstract could be read here (RL "
    "baselines evaluated in simulation on ten tasks and deployed on a real dVRK); no per-task figure is quoted."),
    ("**LapGym** (Scheikl, Gyenes, Younis, Haas, Neumann, Wagner, Mathis-Ullrich, *LapGym - An Open Source "
    "Framework for Reinforcement Learning in Robot-Assisted Laparoscopic Surgery*, JMLR 24(368), 2023): only its "
    "abstract could be read here (PPO as the model-free baseline on 12 environments); no per-environment figure "
    "is quoted."),
]


def _context() -> str:
    rows = ["| suite | task | method | success | reported in |", "|---|---|---|---|---|"]
    rows += [f"| {s} | {t} | {m} | {f} | {w} |" for s, t, m, f, w in CONTEXT]
    return "\n".join(rows)


def _same_protocol(doc: dict, run: dict) -> None:
    """Refuse a run whose rows were measured by another protocol than the table's."""
    same = ("episodes", "seeds", "benchmark_seed", "episode_time_s")
    if any(doc.get(k) != run.get(k) for k in same):
        raise ValueError(f"the run's protocol differs: {[(k, doc.get(k), run.get(k)) for k in same]}")


def _with_update(doc: dict, rows: list[dict], run: dict, task: str, new: list[dict], reason: str, **extra) -> dict:
    """`doc` with `rows`, and the run's provenance (which rows, why, the command, commit and
    machine load) appended to ``updates``."""
    update = {"task": task, "methods": [r["method"] for r in new], "reason": reason, **extra,
              **{k: run.get(k) for k in ("command", "commit", "date", "wall_s", "load_average")}}
    return {**doc, "rows": rows, "updates": [*(doc.get("updates") or []), update]}


def update_rows(doc: dict, rerun: dict, task: str, reason: str) -> dict:
    """`doc` (the committed leaderboard) with its rows of `task` replaced by those of `rerun` (a
    `roboscope benchmark` run of that task's rows by the same protocol: the same seeds, episodes
    and cut-off), in their place, and the run's provenance added to ``updates`` with `reason`."""
    _same_protocol(doc, rerun)
    new = [r for r in rerun["rows"] if r["task"] == task]
    if not new:
        raise ValueError(f"the re-run has no {task} row")
    rows, placed = [], False
    for r in doc["rows"]:
        if r["task"] != task:
            rows.append(r)
        elif not placed:
            rows += new
            placed = True
    if not placed:
        rows += new
    return _with_update(doc, rows, rerun, task, new, reason)


def add_rows(doc: dict, run: dict, reason: str) -> dict:
    """`doc` with the rows of `run` (a `roboscope benchmark` run of new methods, e.g. a checkpoint
    shipped after the table was made, by the same protocol) added after their task's rows; a
    method the table already has for that task is refused (`update_rows` runs a task again). The
    run's provenance goes to ``updates`` with `reason`, marked as an addition."""
    _same_protocol(doc, run)
    rows = list(doc["rows"])
    for new in run["rows"]:
        key = (new["task"], json.dumps(new.get("task_kwargs") or {}, sort_keys=True))
        same_task = [i for i, r in enumerate(rows)
                     if (r["task"], json.dumps(r.get("task_kwargs") or {}, sort_keys=True)) == key]
        if any(rows[i]["method"] == new["method"] for i in same_task):
            raise ValueError(f"the table already has {new['method']} on {new['task']}: run the task again "
                             "(update_rows) instead")
        rows.insert(same_task[-1] + 1 if same_task else len(rows), new)
    tasks = ", ".join(sorted({r["task"] for r in run["rows"]}))
    return _with_update(doc, rows, run, tasks, run["rows"], reason, added=True)


def page(path: Path = JSON) -> str:
    """The page's Markdown; a missing or unreadable results file is said so, and the build goes on."""
    from roboscope_gym.bench.leaderboard import BENCHMARK_SEED, DEFAULT_EPISODES, MAX_EPISODES, markdown

    seed0 = f"{BENCHMARK_SEED:,}".replace(",", " ")
    head = ("# Leaderboard\n\n"
            "Every shipped checkpoint (`policies/checkpoints/`) on fixed held-out seeds, beside each task's "
            "scripted expert (the ceiling) and two floors: uniform random actions and zero actions (the tools "
            "stay where they start). Made by\n\n"
            "```bash\nuv run roboscope benchmark --episodes 50      # every shipped checkpoint\n"
            "uv run roboscope benchmark --checkpoint PATH  # and another (repeatable)\n"
            "cp results/benchmark/leaderboard.json docs/   # this page's source\n```\n\n"
            "## The protocol\n\n"
            f"- **Seeds**: episode *k* of every row runs with seed {seed0} + *k* (at most "
            f"{MAX_EPISODES} episodes; {DEFAULT_EPISODES} by default). No shipped checkpoint's files record a seed "
            "in this block (training, the learning curve, selection, evaluation); `tests/bench/test_leaderboard.py` "
            "reads them and holds the block apart.\n"
            "- **Episode time**: each task's own cut-off for every row of it (the same for learned rows and "
            "references); a checkpoint's own `roboscope.json` may record a shorter time for its figures, which "
            "the benchmark does not use. `--episode-time` cuts every row shorter, for a quick look only.\n"
            "- **Rows**: through `roboscope eval`'s own code (an SB3 baseline on its own env, a LeRobot checkpoint "
            "on the env it was recorded on). The references run the task's plain env with the same task options "
            "and the full 10-number command; an SB3 baseline trained on one tool acts on that tool only.\n"
            "- **Columns**: success with its 95 % Wilson interval; mean episode time (a failed episode runs to "
            "the cut-off); the task's own measure (the mean of one of its metrics); *share done*, the mean of the "
            "task's outcome fraction (0-1: targets touched of 4, the path's share followed; for the reach, "
            "reached or not); safety stops per episode (the share of episodes a measured violation ended). "
            "TrajectoryTracking's path runs on the clock, so every row there follows it to its end (share done "
            "1.00) and the tracking error tells the rows apart.\n"
            "- **Kept as it runs**: each episode is appended to `results/benchmark/episodes/*.jsonl` as it ends; "
            "a rerun with the same options runs only the missing seeds.\n\n")
    try:
        doc = json.loads(Path(path).read_text())
    except (OSError, ValueError) as e:
        return head + f"## Results\n\n*No results: {Path(path).name} cannot be read ({e}).*\n"
    load = doc.get("load_average")
    machine = doc.get("machine") or {}
    commit = str(doc.get("commit") or "?")
    commit = commit[:12] + ("+dirty" if commit.endswith("+dirty") else "")
    run = (f"Measured on {doc.get('date', '?')}, commit `{commit}`, "
           f"{machine.get('cpus', '?')} CPUs ({machine.get('processor', '?')}), shared with other work "
           f"(load average {', '.join(f'{x:.1f}' for x in load) if load else '?'} at the end); "
           f"`{doc.get('command', '')}`, {doc.get('wall_s', 0) / 60:.0f} min wall.")
    resumed = sum(int(r.get("episodes_resumed") or 0) for r in doc.get("rows", []))
    if resumed:
        total = sum(int(r.get("episodes") or 0) for r in doc.get("rows", []))
        run += (f" {resumed} of the {total} episodes were run by an earlier invocation of the same protocol and "
                "read back from its episode files; the wall time above is this invocation's only.")
    for u in doc.get("updates") or []:  # rows run again later, by the same protocol (`update_rows`)
        c = str(u.get("commit") or "?")
        c = c[:12] + ("+dirty" if c.endswith("+dirty") else "")
        what = "were added" if u.get("added") else "were run again"
        run += (f" **The {u.get('task', '?')} rows ({', '.join(u.get('methods') or [])}) {what}** on "
                f"{u.get('date', '?')}, commit `{c}`, `{u.get('command', '')}`, {u.get('wall_s', 0) / 60:.0f} min "
                f"wall (load average {', '.join(f'{x:.1f}' for x in u.get('load_average') or []) or '?'}): "
                f"{u.get('reason', '')}")
    short = ("" if doc.get("episodes", 0) >= DEFAULT_EPISODES else
             f" **{doc.get('episodes')} episodes per row, not {DEFAULT_EPISODES}**: the run had to fit the "
             "time the machine was free; the intervals are wide accordingly.")
    return (head + "## Results\n\n" + run + short + "\n\n" + markdown(doc) + "\n\n"
            "## Context: other suites' baselines, on OTHER tasks\n\n"
            "!!! warning \"Not comparable with the table above\"\n"
            "    These are other tasks, robots and simulators, with other success tests and evaluation "
            "protocols. They say what a baseline reaches elsewhere, not what one should reach here.\n\n"
            + _context() + "\n\n" + "\n".join(f"- {s}" for s in NOT_CONFIRMED)
            + "\n\nThe sources are listed in [Sources](sources.md#leaderboard-context).\n")
