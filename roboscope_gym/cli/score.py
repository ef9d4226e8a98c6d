"""`roboscope score ...`: expert references, synthetic trainees and the learned scorer; for a person
at a terminal, progress bars, tables and files written whole or not at all. The work is in
`assessment` (`synthetic`, `scores`, `reference`, `scorer`) and `recording.synthetic`."""

# heavy imports (the assessment loads MuJoCo, torch) inside the commands: `roboscope --help` stays fast

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from roboscope_gym.cli.options import (
    Cameras,
    Episodes,
    EpisodeTime,
    NewRoot,
    Out,
    Seed,
    Task,
    TaskKwargs,
    TaskOfData,
    UserError,
    Vcodec,
    out_dir,
    parse_task_kwargs,
    progress_bars,
    recording_errors,
    refuse_inside_datasets,
    user_errors,
)
from roboscope_gym.recording.settings import SessionConfig
from roboscope_gym.tasks import resolve_task_name, task_class

app = typer.Typer(help="Skill assessment: expert references, synthetic trainees, the learned scorer.",
                  no_args_is_help=True)
#: torch's threads for the scorer: a small network on short batches; with torch's default (one per core)
#: the threads spin against the machine's other work (a leave-one-subject-out of 14 s on a quiet
#: 2-core machine took 1244 s with the default under load: docs/assessment.md)
Threads = Annotated[int, typer.Option("--threads", min=1, help="Torch threads (1: fastest for this small model on a "
                                      "busy machine).")]
Data = Annotated[list[Path], typer.Argument(help="Dataset folders that `roboscope record` or `roboscope score "
                                            "generate` wrote.")]


@app.command("generate")
def generate_cmd(
    task: Task,
    subjects_per_level: Annotated[int, typer.Option(min=1, help="Synthetic subjects of each level (novice, "
                                                    "intermediate, expert).")] = 2,
    episodes_per_subject: Annotated[int, typer.Option(min=1, help="Episodes each subject records (the same scenes "
                                                      "for every subject).")] = 2,
    root: NewRoot = ...,  # type: ignore[assignment]  # typer: a required option
    seed: Annotated[int, typer.Option(min=0, help="Seed of the first subject of each level and of the first "
                                      "scene.")] = 0,
    camera: Cameras = None,
    task_kwargs: TaskKwargs = None,
    objects: Annotated[int | None, typer.Option(min=1, max=6, help="peg_transfer: objects to transfer, one way "
                                                "(n_objects=N, round_trip=false).")] = None,
    episode_time: EpisodeTime = None,
    vcodec: Vcodec = SessionConfig.vcodec,
) -> None:
    """Record synthetic trainees (the scripted expert degraded by per-subject skill factors) of
    every level into one LeRobot dataset, with each episode's true skill and factors in
    meta/roboscope_episodes.jsonl; print the subjects and per-level figures.

    Kinematics only, unless --camera names the cameras to record."""
    from roboscope_gym.recording import synthetic

    with user_errors(*recording_errors()):
        name = resolve_task_name(task)
        kwargs = parse_task_kwargs(task_kwargs)
        if objects is not None:
            if name != "peg_transfer":
                raise UserError(f"--objects is peg_transfer's; {name} has none (use --task-kwargs)")
            kwargs.update(n_objects=objects, round_trip=False)
        try:
            task_class(name)(**kwargs)  # its arguments, checked before anything is written
        except TypeError as e:
            raise UserError(f"--task-kwargs {kwargs}: {e}") from None
        synthetic.run_generate(name, root, subjects_per_level, episodes_per_subject, seed=seed,
                               cameras=tuple(dict.fromkeys(camera or ())), task_kwargs=kwargs or None,
                               episode_time_s=episode_time, vcodec=vcodec)


@app.command("reference")
def reference_cmd(
    task: Task,
    episodes: Episodes = 8,
    seed: Seed = 7331,
    data: Annotated[list[Path] | None, typer.Option("--data", help="Expert recordings to take the reference from "
                                                    "instead (repeat for several datasets).")] = None,
    out: Annotated[Path | None, typer.Option("--out", "-o", help="JSON to write (default: the package's reference for "
                                             "the task, which the scores and the report use).")] = None,
    task_kwargs: TaskKwargs = None,
) -> None:
    """The expert reference of a task (median time and score, each metric's 10th-90th percentile
    band): from the scripted experts by default (--episodes of them, seeds from --seed), or from
    recordings of real experts (--data).

    The package's references are of the tasks' default options: a reference of other options
    (--task-kwargs) goes to --out."""
    with user_errors(*recording_errors()):
        refuse_inside_datasets(out, data)
        if out is not None and out.is_dir():
            raise UserError(f"--out {out} is a folder: give the JSON file to write")
        reference(task, episodes, seed, out, data or None, parse_task_kwargs(task_kwargs) or None)


@app.command("train")
def train_cmd(
    data: Data,
    task: TaskOfData = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="New folder for the scorer (weights, config, model "
                                      "card).")] = ...,  # type: ignore[assignment]  # typer: a required option
    epochs: Annotated[int, typer.Option(min=1, help="Training epochs.")] = 100,
    seed: Annotated[int, typer.Option(help="Seed of the initial weights and the batch order.")] = 0,
    threads: Threads = 1,
) -> None:
    """Train the learned skill scorer on labelled episodes (synthetic trainees, or real recordings
    with skill labels)."""
    with user_errors(*recording_errors()):
        refuse_inside_datasets(out, data)
        train(data, resolve_task_name(task) if task else None, out, epochs, seed, threads)


@app.command("eval")
def eval_cmd(
    data: Data,
    task: TaskOfData = None,
    out: Out = Path("results"),
    epochs: Annotated[int, typer.Option(min=1, help="Training epochs of each fold's scorer.")] = 100,
    seed: Annotated[int, typer.Option(help="Seed of each fold's initial weights and batch order.")] = 0,
    reference: Annotated[Path | None, typer.Option("--reference", help="Reference JSON of the baseline's score "
                                                        "(default: the package's).")] = None,
    threads: Threads = 1,
) -> None:
    """Leave-one-subject-out: a scorer trained without each subject judges that subject's episodes,
    against the metric-score baseline; prints accuracy and rank correlation, writes loso.json and
    loso.png."""
    with user_errors(*recording_errors()):
        refuse_inside_datasets(out, data)
        out_dir(out)
        evaluate(data, resolve_task_name(task) if task else None, out, epochs, seed, reference, threads)


@app.command("summary")
def summary_cmd(
    results: Annotated[list[Path], typer.Argument(help="loso.json files that `roboscope score eval` wrote (one per "
                                                  "task, in the order to draw them).")],
    out: Annotated[Path, typer.Option("--out", "-o", help="The PNG to write.")] = Path("results/loso_all_tasks.png"),
) -> None:
    """Several tasks' leave-one-subject-out results side by side: the learned scorer's and the
    metric-score baseline's accuracy and rank correlation per task, with their 95 % intervals over
    subjects (the figure of docs/assessment.md), and their table."""
    from roboscope_gym.assessment.scorer import plot_loso_summary  # deferred: torch (~2 s) and matplotlib
    from roboscope_gym.serialize import read_json

    with user_errors(*recording_errors()):
        figures = []
        for f in results:
            doc = read_json(f, error=UserError)
            if not isinstance(doc, dict) or not {"task", "subjects", "episodes", "scorer", "baseline"} <= set(doc):
                raise UserError(f"{f} is not a loso.json of `roboscope score eval` (it lacks task, subjects, episodes, "
                                "scorer or baseline)")
            figures.append(doc)
        if out.suffix.lower() != ".png":
            raise UserError(f"--out {out} must name a .png file")
        plot_loso_summary(figures, out)
    table = Table(title="learned scorer against the metric-score baseline (leave-one-subject-out)")
    for col in ("task", "subjects x episodes", "scorer accuracy [95 % CI]", "baseline accuracy [95 % CI]",
                "lead [95 % CI]"):
        table.add_column(col)
    def ci(x: dict, key: str = "accuracy_boot95") -> str:
        lo, hi = x.get(key, [math.nan, math.nan])
        return f"[{lo:.2f}, {hi:.2f}]"

    for d in figures:
        lead = d.get("scorer_minus_baseline", {})
        table.add_row(d["task"], f"{d['subjects']} x {d['episodes'] // max(d['subjects'], 1)}",
                      f"{d['scorer']['accuracy']:.3f} {ci(d['scorer'])}", f"{d['baseline']['accuracy']:.3f} "
                      f"{ci(d['baseline'])}", f"{lead.get('accuracy', math.nan):+.2f} {ci(lead)}")
    console = Console()
    console.print(table)
    console.print(f"wrote {out}")


@app.command("levels")
def levels_cmd(
    data: Data,
    task: TaskOfData = None,
    out: Out = Path("results"),
) -> None:
    """The synthetic trainees' level differences (time, path length, economy of motion, force) as
    ratios to the expert level, with 95 % intervals over subjects, beside the published box-trainer
    differences (`assessment.validity`); writes levels_<task>.json and .png."""
    with user_errors(*recording_errors()):
        refuse_inside_datasets(out, data)
        out_dir(out)
        levels(data, resolve_task_name(task) if task else None, out)


def reference(task: str, episodes: int, first_seed: int, out: Path | None, data: list[Path] | None = None,
              task_kwargs: dict | None = None) -> dict:
    """The expert reference of `task`: from the scripted experts (`episodes` seeds from
    `first_seed`) or from expert recordings `data`; written to `out` (default: the package's)."""
    from roboscope_gym.assessment.episode import AssessmentError, load_many
    from roboscope_gym.assessment.reference import make_reference
    from roboscope_gym.assessment.scores import reference_from_episodes, shipped_reference_path

    console = Console()
    task = resolve_task_name(task)
    if data:
        eps = load_many(data, task=task)
        ref = reference_from_episodes(eps, ", ".join(str(d) for d in data),
                                      synthetic=all(bool((e.labels or {}).get("synthetic")) for e in eps))
        path = Path(out) if out is not None else shipped_reference_path(task)
        tmp = path.with_suffix(".json.tmp")
        tmp.write_text(ref.to_json() + "\n")
        tmp.replace(path)
    else:
        if episodes < 1:
            raise AssessmentError(f"--episodes must be at least 1, got {episodes}")
        with progress_bars(console) as bar:
            job = bar.add_task(f"{task}: scripted expert", total=episodes)
            ref, path = make_reference(task, range(first_seed, first_seed + episodes), out,
                                       progress=lambda ep: bar.advance(job), task_kwargs=task_kwargs)
    t = Table(title=f"expert reference: {task}")
    for c in ("episodes", "median time (s)", "proficiency (s)", "median raw score (s)", "source"):
        t.add_column(c)
    t.add_row(str(ref.episodes), f"{ref.time_s:.1f}", f"{ref.proficiency_time_s:.1f}", f"{ref.raw_score:.1f}",
              ref.source)
    console.print(t)
    console.print(f"wrote {path}")
    return {"path": str(path), "time_s": ref.time_s, "raw_score": ref.raw_score}


def _labelled(data: list[Path], task: str | None):
    from roboscope_gym.assessment.episode import AssessmentError, load_many

    eps = load_many(data, task=task)
    tasks = sorted({e.task for e in eps})
    if task is None and len(tasks) > 1:
        raise AssessmentError(f"the data holds {', '.join(tasks)} episodes; a scorer is trained per task: add --task")
    return eps


def _torch_threads(n: int) -> None:
    import torch  # deferred: torch (~2 s) only to train or judge with the scorer

    torch.set_num_threads(int(n))


def train(data: list[Path], task: str | None, out: Path, epochs: int, seed: int, threads: int = 1) -> dict:
    """Train a scorer on all labelled episodes of `data` and save it to `out`."""
    _torch_threads(threads)
    from roboscope_gym.assessment.episode import AssessmentError
    from roboscope_gym.assessment.scorer import ScorerConfig
    from roboscope_gym.assessment.scorer import train as train_scorer

    console = Console()
    eps = _labelled(data, task)
    if Path(out).exists() and any(Path(out).iterdir()):
        raise AssessmentError(f"{out} exists and is not empty; nothing was written. Choose a new --out")
    with progress_bars(console) as bar:
        job = bar.add_task(f"training on {len(eps)} episodes", total=epochs)
        model = train_scorer(eps, ScorerConfig(epochs=epochs, seed=seed), progress=lambda e, loss: bar.update(
            job, advance=1, description=f"training on {len(eps)} episodes, loss {loss:.3f}"))
    model.card["data"] = [str(d) for d in data]
    model.save(out)
    console.print(f"wrote {out} (task {model.cfg.task}, {len(eps)} episodes, {model.card['subjects']} subjects"
                  + (", synthetic" if model.card["synthetic"] else "") + ")")
    return model.card


def evaluate(data: list[Path], task: str | None, out: Path, epochs: int, seed: int,
             reference_path: Path | None = None, threads: int = 1) -> dict:
    """Leave-one-subject-out on `data`: the scorer against the metric-score baseline; writes
    ``loso.json`` and ``loso.png`` into `out` and prints the table."""
    _torch_threads(threads)
    from roboscope_gym.assessment.scorer import ScorerConfig, loso, plot_loso
    from roboscope_gym.assessment.scores import load_reference

    console = Console()
    eps = _labelled(data, task)
    ref = load_reference(eps[0].task, reference_path)
    subjects = sorted({(e.labels or {}).get("subject", e.trainee) for e in eps})
    with progress_bars(console) as bar:
        job = bar.add_task(f"leave-one-subject-out, {len(subjects)} subjects", total=len(subjects))
        result = loso(eps, ref, ScorerConfig(epochs=epochs, seed=seed), progress=lambda s: bar.advance(job))
    f = result.figures()
    f["synthetic"] = all(bool((e.labels or {}).get("synthetic")) for e in eps)
    f["data"] = [str(d) for d in data]
    f["torch_threads"] = threads
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / "loso.json.tmp"
    tmp.write_text(json.dumps(f, indent=1) + "\n")
    tmp.replace(out / "loso.json")
    plot_loso(result, out / "loso.png")
    t = Table(title=f"{f['task']}: leave-one-subject-out, {f['subjects']} subjects, {f['episodes']} episodes"
                    + (" (synthetic trainees)" if f["synthetic"] else ""))
    for c in ("", "accuracy [95 % CI over subjects]", "Spearman vs true skill [95 % CI]"):
        t.add_column(c)

    def cell(v, ci):
        return f"{v:.3f} [{ci[0]:.3f}, {ci[1]:.3f}]"

    for name, k in (("learned scorer", "scorer"), ("metric-score baseline", "baseline")):
        t.add_row(name, cell(f[k]["accuracy"], f[k]["accuracy_boot95"]),
                  cell(f[k]["spearman_vs_skill"], f[k]["spearman_boot95"]))
    d = f["scorer_minus_baseline"]
    t.add_row("scorer - baseline (paired)", cell(d["accuracy"], d["accuracy_boot95"]),
              cell(d["spearman"], d["spearman_boot95"]))
    console.print(t)
    console.print(f"wall time {f['wall_s']:.0f} s; wrote {out / 'loso.json'} and {out / 'loso.png'}")
    return f


def levels(data: list[Path], task: str | None, out: Path) -> dict:
    """`assessment.validity.level_ratios` of `data`, printed, written (JSON) and drawn (PNG)."""
    from roboscope_gym.assessment.validity import FIGURES, PUBLISHED, level_ratios, plot_ratios

    console = Console()
    eps = _labelled(data, task)
    r = level_ratios(eps)
    r["data"] = [str(d) for d in data]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / f"levels_{r['task']}.json.tmp"
    tmp.write_text(json.dumps(r, indent=1) + "\n")
    tmp.replace(out / f"levels_{r['task']}.json")
    plot_ratios([r], out / f"levels_{r['task']}.png")
    t = Table(title=f"{r['task']}: synthetic levels, ratio to the experts' median (95 % CI over subjects); "
                    f"subjects {r['subjects']}, {r['episodes']} episodes")
    t.add_column("figure")
    for lv in ("novice", "intermediate", "expert"):
        t.add_column(lv)
    t.add_column("published novice / expert")
    for k, name in FIGURES.items():
        cells = []
        for lv in ("novice", "intermediate", "expert"):
            e = r["levels"][lv][k]
            ratio = e["ratio_to_expert"]
            cells.append(f"{e['median']:.3g}" + ("" if lv == "expert" else " (no ratio: the experts' is 0)"
                                                 if not math.isfinite(ratio) else
                                                 f" (x{ratio:.2f} [{e['ratio_ci95'][0]:.2f}, "
                                                 f"{e['ratio_ci95'][1]:.2f}])"))
        pub = "; ".join(f"{p.source}: " + (f"x{p.ratio:.2f}" if p.ratio is not None else p.note)
                        for p in PUBLISHED if p.figure == k)
        t.add_row(name, *cells, pub or "-")
    console.print(t)
    console.print(f"wrote {out / ('levels_' + r['task'])}.json and .png")
    return r
