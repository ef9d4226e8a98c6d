"""What `roboscope score reference / train / eval` do for a person at a terminal: progress bars,
tables, files written whole or not at all. The work is in `scores`, `reference` and `scorer`."""

from __future__ import annotations

import json
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from roboscope_gym.assessment.episode import AssessmentError, load_many


def _progress(console: Console) -> Progress:
    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                    TimeRemainingColumn(), console=console, transient=False)


def reference(task: str, episodes: int, first_seed: int, out: Path | None, data: list[Path] | None = None,
              task_kwargs: dict | None = None) -> dict:
    """The expert reference of `task`: from the scripted experts (`episodes` seeds from
    `first_seed`) or from expert recordings `data`; written to `out` (default: the package's)."""
    from roboscope_gym.assessment.reference import make_reference
    from roboscope_gym.assessment.scores import reference_from_episodes, shipped_reference_path
    from roboscope_gym.tasks import resolve_task_name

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
        with _progress(console) as bar:
            job = bar.add_task(f"{task}: scripted expert", total=episodes)
            ref, path = make_reference(task, range(first_seed, first_seed + episodes), out,
                                       progress=lambda ep: bar.advance(job), task_kwargs=task_kwargs)
    t = Table(title=f"expert reference: {task}")
    for c in ("episodes", "median time (s)", "proficiency (s)", "median raw score (s)", "source"):
        t.add_column(c)
    t.add_row(str(ref.episodes), f"{ref.time_s:.1f}", f"{ref.proficiency_time_s:.1f}", f"{ref.raw_score:.1f}", ref.source)
    console.print(t)
    console.print(f"wrote {path}")
    return {"path": str(path), "time_s": ref.time_s, "raw_score": ref.raw_score}


def _labelled(data: list[Path], task: str | None):
    eps = load_many(data, task=task)
    tasks = sorted({e.task for e in eps})
    if task is None and len(tasks) > 1:
        raise AssessmentError(f"the data holds {', '.join(tasks)} episodes; a scorer is trained per task: add --task")
    return eps


def train(data: list[Path], task: str | None, out: Path, epochs: int, seed: int) -> dict:
    """Train a scorer on all labelled episodes of `data` and save it to `out`."""
    from roboscope_gym.assessment.scorer import ScorerConfig
    from roboscope_gym.assessment.scorer import train as train_scorer

    console = Console()
    eps = _labelled(data, task)
    if Path(out).exists() and any(Path(out).iterdir()):
        raise AssessmentError(f"{out} exists and is not empty; nothing was written. Choose a new --out")
    with _progress(console) as bar:
        job = bar.add_task(f"training on {len(eps)} episodes", total=epochs)
        model = train_scorer(eps, ScorerConfig(epochs=epochs, seed=seed), progress=lambda e, loss: bar.update(
            job, advance=1, description=f"training on {len(eps)} episodes, loss {loss:.3f}"))
    model.card["data"] = [str(d) for d in data]
    model.save(out)
    console.print(f"wrote {out} (task {model.cfg.task}, {len(eps)} episodes, {model.card['subjects']} subjects"
                  + (", synthetic" if model.card["synthetic"] else "") + ")")
    return model.card


def evaluate(data: list[Path], task: str | None, out: Path, epochs: int, seed: int,
             reference_path: Path | None = None) -> dict:
    """Leave-one-subject-out on `data`: the scorer against the metric-score baseline; writes
    ``loso.json`` and ``loso.png`` into `out` and prints the table."""
    from roboscope_gym.assessment.scorer import ScorerConfig, loso, plot_loso
    from roboscope_gym.assessment.scores import load_reference

    console = Console()
    eps = _labelled(data, task)
    ref = load_reference(eps[0].task, reference_path)
    subjects = sorted({(e.labels or {}).get("subject", e.trainee) for e in eps})
    with _progress(console) as bar:
        job = bar.add_task(f"leave-one-subject-out, {len(subjects)} subjects", total=len(subjects))
        result = loso(eps, ref, ScorerConfig(epochs=epochs, seed=seed), progress=lambda s: bar.advance(job))
    f = result.figures()
    f["synthetic"] = all(bool((e.labels or {}).get("synthetic")) for e in eps)
    f["data"] = [str(d) for d in data]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / "loso.json.tmp"
    tmp.write_text(json.dumps(f, indent=1) + "\n")
    tmp.replace(out / "loso.json")
    plot_loso(result, out / "loso.png")
    t = Table(title=f"{f['task']}: leave-one-subject-out, {f['subjects']} subjects, {f['episodes']} episodes"
                    + (" (synthetic trainees)" if f["synthetic"] else ""))
    for c in ("", "accuracy", "Spearman vs true skill"):
        t.add_column(c)
    for name, k in (("learned scorer", "scorer"), ("metric-score baseline", "baseline")):
        t.add_row(name, f"{f[k]['accuracy']:.3f}", f"{f[k]['spearman_vs_skill']:.3f}")
    console.print(t)
    console.print(f"wall time {f['wall_s']:.0f} s; wrote {out / 'loso.json'} and {out / 'loso.png'}")
    return f
