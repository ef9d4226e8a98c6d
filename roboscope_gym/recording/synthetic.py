"""Recording synthetic trainees: every synthetic subject (`assessment.synthetic`) plays the task's
scenes through a recording session into one labelled LeRobot dataset (`generate_dataset`), with a
per-level summary (`level_summary`) and the terminal's tables (`run_generate`, `roboscope score
generate`). The subjects and their device are the assessment's; recording them is a session's."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

from roboscope_gym.assessment.metrics import ldlj, path_length_m, sparc, task_metrics, tip_speed
from roboscope_gym.assessment.synthetic import SKILL_LEVELS, band_rms, make_subjects, synthetic_device
from roboscope_gym.dataset.writer import check_destination
from roboscope_gym.recording.session import SessionConfig, make_env, record_session
from roboscope_gym.tasks import resolve_task_name


def _safety_counts(safety: dict | None) -> dict[str, int]:
    out = {"warn": 0, "clip": 0, "stop": 0}
    for levels in (safety or {}).values():
        for lvl, n in levels.items():
            out[lvl] = out.get(lvl, 0) + int(n)
    return out


def generate_dataset(task: str, root: Path, subjects_per_level: int, episodes_per_subject: int, seed: int = 0,
                     cameras: tuple[str, ...] = (), image_size: tuple[int, int] = (240, 320),
                     task_kwargs: dict | None = None, episode_time_s: float | None = None,
                     levels: tuple[str, ...] = SKILL_LEVELS, vcodec: str = "h264",
                     on_episode: Callable[[dict], None] | None = None) -> dict:
    """Record every subject (`make_subjects(subjects_per_level, seed, levels)`) into one new
    LeRobot dataset at `root`, `episodes_per_subject` episodes each, non-realtime. Every subject
    plays the same scenes (env seeds seed .. seed + episodes_per_subject - 1), so the differences
    are the subjects'. The trainee of each episode is the subject's id, its labels are
    `SyntheticSubject.labels()`. Returns {"root", "subjects", "episodes": one row per episode
    (outcome, tip path length, smoothness, safety counts, wall time), "wall_s"};
    `on_episode(row)` is called after each saved episode."""
    if episodes_per_subject < 1:
        raise ValueError(f"episodes_per_subject must be >= 1, got {episodes_per_subject}")
    subjects = make_subjects(subjects_per_level, seed, levels)
    root = Path(root)
    check_destination(root)
    base = SessionConfig(task=task, root=root, episodes=episodes_per_subject, device="synthetic", cameras=tuple(cameras),
                         image_size=image_size, realtime=False, reset_time_s=0.0, episode_time_s=episode_time_s,
                         vcodec=vcodec, task_kwargs=task_kwargs)
    env = make_env(base)
    counted = tuple(task_metrics(resolve_task_name(task)))
    rows: list[dict] = []
    t0 = time.perf_counter()
    try:
        for i, subject in enumerate(subjects):
            k0 = i * episodes_per_subject  # the dataset's episodes before this subject's
            # the recorder seeds dataset episode k with cfg.seed + k: the same scenes for everyone
            cfg = replace(base, trainee=subject.id, seed=seed - k0, labels=subject.labels(), resume=k0 > 0)
            dev = synthetic_device(env, subject)
            tips: list[np.ndarray] = []
            clock = [time.perf_counter()]

            def on_frame(k, n, f, tips=tips):
                tips.append(np.stack([env.tool_tip(0), env.tool_tip(1)]))

            def saved(info, subject=subject, tips=tips, clock=clock, dev=dev):
                p = np.asarray(tips)
                speeds = [tip_speed(p[:, a], env.dt) for a in (0, 1)] if len(p) > 2 else []
                now = time.perf_counter()
                row = {"subject": subject.id, "level": subject.level, "skill": subject.skill,
                       "episode_index": info.episode_index, "seed": info.seed, "success": info.success,
                       "duration_s": info.duration_s, "end_reason": info.end_reason,
                       "path_length_m": sum(path_length_m(p[:, a]) for a in (0, 1)) if len(p) > 1 else 0.0,
                       # the smoothness of the busier tool's tip speed (SPARC: nearer 0 is smoother)
                       "sparc": float(sparc(max(speeds, key=lambda s: float(np.sum(s))), env.dt)) if speeds else math.nan,
                       "ldlj": float(ldlj(max(speeds, key=lambda s: float(np.sum(s))), env.dt)) if speeds else math.nan,
                       "tremor_mm_s": band_rms(p, env.dt) if len(p) > 8 else math.nan,
                       # the task's own event counts (its spec's metrics) where its metrics report them
                       "task_counts": {n: float(info.metrics[n]) for n in counted if n in info.metrics},
                       "pauses": sum(e[1] == "pause" for e in dev.trainee.events),
                       "grasp_faults": sum(e[1] in ("late_close", "slip") for e in dev.trainee.events),
                       "jaw_drops": sum(e[1] == "drop" for e in dev.trainee.events),
                       "safety": _safety_counts(info.safety), "wall_s": now - clock[0]}
                clock[0] = now
                tips.clear()
                rows.append(row)
                if on_episode is not None:
                    on_episode(row)

            record_session(cfg, dev, env=env, on_frame=on_frame, on_episode=saved)
    finally:
        env.close()
    return {"root": str(root), "task": task, "subjects": subjects, "episodes": rows, "wall_s": time.perf_counter() - t0}


def level_summary(rows: list[dict], levels: tuple[str, ...] = SKILL_LEVELS) -> dict[str, dict]:
    """Per level: episodes, median duration (s), success rate, median tip path length (both tools,
    m), median SPARC, the task's own counts (drops...), trainee faults and safety event counts (all
    episodes together)."""
    out = {}
    for level in levels:
        rs = [r for r in rows if r["level"] == level]
        if not rs:
            continue
        out[level] = {
            "episodes": len(rs),
            "median_duration_s": float(np.median([r["duration_s"] for r in rs])),
            "success_rate": float(np.mean([r["success"] for r in rs])),
            "median_path_length_m": float(np.median([r["path_length_m"] for r in rs])),
            "median_sparc": float(np.nanmedian([r["sparc"] for r in rs])),
            "median_ldlj": float(np.nanmedian([r["ldlj"] for r in rs])),
            "median_tremor_mm_s": float(np.nanmedian([r["tremor_mm_s"] for r in rs])),
            "end_reasons": {e: sum(r["end_reason"] == e for r in rs) for e in sorted({r["end_reason"] for r in rs})},
            "task_counts": {n: float(sum(r["task_counts"].get(n, 0.0) for r in rs))
                            for n in dict.fromkeys(n for r in rs for n in r["task_counts"])},
            "pauses": int(sum(r["pauses"] for r in rs)),
            "grasp_faults": int(sum(r["grasp_faults"] for r in rs)),
            "safety_warn": int(sum(r["safety"]["warn"] for r in rs)),
            "safety_clip": int(sum(r["safety"]["clip"] for r in rs)),
            "safety_stop": int(sum(r["safety"]["stop"] for r in rs)),
            "median_wall_s": float(np.median([r["wall_s"] for r in rs])),
        }
    return out


def run_generate(task: str, root: Path, subjects_per_level: int, episodes_per_subject: int, seed: int = 0,
                 cameras: tuple[str, ...] = (), task_kwargs: dict | None = None, episode_time_s: float | None = None,
                 vcodec: str = "h264") -> dict:
    """`roboscope score generate`: `generate_dataset` with a progress bar over the episodes, then a
    table of the subjects and one of the levels."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
    from rich.table import Table

    console = Console()
    if not console.is_terminal:  # piped or captured: wide enough for the tables
        console = Console(width=max(console.width, 150))
    subjects = make_subjects(subjects_per_level, seed)
    total = len(subjects) * episodes_per_subject
    console.print(f"recording {len(subjects)} synthetic subjects x {episodes_per_subject} episode(s) of [bold]{task}[/]"
                  f"{' ' + str(task_kwargs) if task_kwargs else ''} into {root}; cameras: "
                  f"{', '.join(cameras) or 'none (kinematics only)'}")
    columns = (TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
               TimeRemainingColumn())
    with Progress(*columns, console=console) as progress:
        bar = progress.add_task("episodes", total=total)

        def on_episode(row):
            progress.update(bar, advance=1, description=f"episodes ({row['subject']})")

        summary = generate_dataset(task, root, subjects_per_level, episodes_per_subject, seed=seed, cameras=cameras,
                                   task_kwargs=task_kwargs, episode_time_s=episode_time_s, vcodec=vcodec,
                                   on_episode=on_episode)
    t = Table(title="synthetic subjects (factors: SkillFactors)")
    for c in ("id", "skill", "speed", "tremor", "pause/s", "detour", "oversh.", "grasp", "drop", "push"):
        t.add_column(c, justify="left" if c == "id" else "right", no_wrap=True)
    for s in subjects:
        f = s.factors
        t.add_row(s.id, f"{s.skill:.2f}", f"{f.speed:.2f}", f"{f.tremor:.3f}", f"{f.hesitation:.2f}",
                  f"{f.path_inefficiency:.2f}", f"{f.overshoot:.2f}", f"{f.grasp_failure:.2f}", f"{f.drop:.2f}",
                  f"{f.excess_force:.2f}")
    console.print(t)
    levels = level_summary(summary["episodes"])
    t = Table(title=f"per level ({task})")
    counts = list(dict.fromkeys(n for v in levels.values() for n in v["task_counts"]))
    cols = ("level", "episodes", "time (s)", "success", "path (m)", "SPARC", "LDLJ", "tremor", *counts, "safety w/c/s",
            "stopped", "wall (s)")
    for c in cols:
        t.add_column(c.replace("_", " "), justify="left" if c == "level" else "right", no_wrap=True)
    for level, v in levels.items():
        t.add_row(level, str(v["episodes"]), f"{v['median_duration_s']:.1f}", f"{v['success_rate']:.0%}",
                  f"{v['median_path_length_m']:.3f}", f"{v['median_sparc']:.2f}", f"{v['median_ldlj']:.1f}",
                  f"{v['median_tremor_mm_s']:.2f}", *(f"{v['task_counts'].get(n, 0.0):.0f}" for n in counts),
                  f"{v['safety_warn']}/{v['safety_clip']}/{v['safety_stop']}",
                  str(v["end_reasons"].get("safety_stop", 0)), f"{v['median_wall_s']:.1f}")
    console.print(t)
    console.print("time, path (both tools' tips), SPARC and LDLJ (the busier tool's tip speed; nearer 0 is smoother), "
                  "tremor (RMS tip velocity in 6-12 Hz, mm/s): medians per episode; the task's own counts, safety events "
                  "(warn/clip/stop per tick) and episodes stopped by a measured violation: totals; wall: median per episode")
    console.print(f"saved {len(summary['episodes'])} episode(s) to {root} in {summary['wall_s']:.0f} s; labels in "
                  f"{Path(root) / 'meta' / 'roboscope_episodes.jsonl'} (field 'labels')")
    summary["levels"] = levels
    return summary
