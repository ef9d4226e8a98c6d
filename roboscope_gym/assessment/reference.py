"""The scripted experts' references (``reference.json`` in each task's folder): made by `roboscope
score reference` (`make_reference`), reproducible from the seeds each file records."""

from __future__ import annotations

from pathlib import Path

from roboscope_gym.assessment.scores import Reference, expert_episodes, reference_from_episodes, shipped_reference_path
from roboscope_gym.tasks import resolve_task_name

#: seeds of the shipped references: 8 episodes per task
DEFAULT_SEEDS = tuple(range(7331, 7339))


def make_reference(task: str, seeds=DEFAULT_SEEDS, out: Path | None = None, progress=None,
                   task_kwargs: dict | None = None) -> tuple[Reference, Path]:
    """Run the task's scripted expert on `seeds`, compute its reference and write it to `out`
    (default: the task's shipped reference, which `load_reference` reads)."""
    task = resolve_task_name(task)
    eps = expert_episodes(task, seeds, progress=progress, task_kwargs=task_kwargs)
    ref = reference_from_episodes(eps, "scripted experts", synthetic=True)
    if out is None and task_kwargs:
        raise ValueError("a reference with task options is not the package's default: give it a file (--out)")
    out = Path(out) if out is not None else shipped_reference_path(task)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".json.tmp")
    tmp.write_text(ref.to_json() + "\n")
    tmp.replace(out)
    return ref, out
