"""`roboscope datasets`: the standard demonstration datasets made (`recording.standard`), recordings
merged into one (`dataset.merge`), a recording's actions in another mode (`dataset.convert`)."""

# heavy imports (LeRobot) inside the functions: `roboscope --help` stays fast

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from roboscope_gym.cli.options import (
    Cameras,
    EpisodeTime,
    Seed,
    TaskKwargs,
    UserError,
    checked_task_kwargs,
    progress_bars,
    recording_errors,
    refuse_inside_datasets,
    user_errors,
)

app = typer.Typer(help="Datasets: the standard demonstration datasets, recordings merged, a recording's actions in "
                  "another action mode.", no_args_is_help=True)


@app.command("make")
def make_cmd(
    task: Annotated[str, typer.Argument(help="The task (its name or Gymnasium id, e.g. TargetTouch-v1).")],
    episodes: Annotated[int, typer.Option("--episodes", "-n", min=1, help="Episodes to record.")] = 50,
    seed: Seed = 0,
    dart: Annotated[float | None, typer.Option(
        "--dart", min=0.0, max=1.0, help="DART's noise (of the [-1, 1] command) on the tip rates, executed and not "
        "recorded; 0: the clean expert. Default: the task's standard (TargetTouch 0.3, where it was measured to help "
        "ACT; the others 0).")] = None,
    camera: Cameras = None,
    task_kwargs: TaskKwargs = None,
    episode_time: EpisodeTime = None,
    out: Annotated[Path | None, typer.Option("--out", "-o", help="New folder for the dataset (default: "
                                             "datasets/<task>_expert_..._<N>ep, named by the recipe).")] = None,
) -> None:
    """Write a task's standard demonstration dataset: the scripted expert on seeds --seed, --seed + 1, ...,
    recorded as fast as the machine goes (state only unless --camera), with a dataset card (README.md: the
    recipe, the successes, the versions, the command that makes it again). The same command writes the
    same frames on any machine with the same versions; nothing is downloaded or pushed."""
    from roboscope_gym.recording.standard import DEFAULT_DART, Recipe, make_dataset  # deferred: LeRobot (~9 s)
    from roboscope_gym.tasks import task_spec

    with user_errors(*recording_errors()):
        gym_id = task_spec(task).gym_id.rpartition("/")[2]
        kwargs = checked_task_kwargs(task, task_kwargs) if task_kwargs else {}
        recipe = Recipe(task=gym_id, episodes=episodes, seed=seed,
                        dart=DEFAULT_DART.get(gym_id, 0.0) if dart is None else dart,
                        cameras=tuple(dict.fromkeys(camera or ())), task_kwargs=kwargs, episode_time_s=episode_time)
        root = out if out is not None else Path("datasets") / recipe.name()
        if root.exists() and any(root.iterdir()):
            raise UserError(f"{root} exists and is not empty: a standard dataset is written into a new folder; give "
                            "another --out (nothing was written)")
        console = Console()
        console.print(f"making [bold]{root}[/]: {recipe.task}'s expert, {episodes} episode(s) from seed {seed}, "
                      f"DART {recipe.dart:g}, {', '.join(recipe.cameras) or 'state only'}")
        with progress_bars(console, bold=True) as progress:
            bar = progress.add_task("episodes", total=episodes)

            def on_episode(info) -> None:
                progress.advance(bar)
                if not info.success:
                    progress.console.print(f"[yellow]episode {info.episode_index} (seed {info.seed}) did not succeed "
                                           f"({info.end_reason}); it is kept, as the card counts it")

            s = make_dataset(recipe, root, on_episode=on_episode)
    console.print(f"wrote {s['root']}: {s['episodes']} episode(s), {s['successes']} successful, {s['frames']} frames; "
                  f"its card is {Path(s['root']) / 'README.md'}")


@app.command("merge")
def merge_cmd(
    sources: Annotated[list[Path], typer.Argument(help="The datasets to merge, in the order their episodes go.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="New folder for the merged dataset.")],
) -> None:
    """Merge recorded datasets of the same task and features into a new one (LeRobot's aggregate_datasets,
    with the recordings' own metadata: seeds, labels, DART or DAgger), e.g. demonstrations and the
    expert-labelled states of `roboscope record --device policy --dagger`. The sources are only read."""
    from roboscope_gym.dataset.durability import default_repo_id
    from roboscope_gym.dataset.merge import merge_datasets  # deferred: LeRobot (~9 s)

    with user_errors(*recording_errors()):
        refuse_inside_datasets(out, sources)
        if out.exists():
            raise UserError(f"{out} exists: the merge is written into a new folder; give another --out (nothing was "
                            "written)")
        staging = out.parent / f".{out.name}.merging"
        s = merge_datasets(sources, out, default_repo_id(out), staging)
        if staging.is_dir() and not any(staging.iterdir()):  # left empty by the rename; a failed merge's stays
            staging.rmdir()
    Console().print(f"wrote {out}: {s['episodes']} episode(s), {s['frames']} frames, from "
                    + ", ".join(f"{p} ({n})" for p, n in s["sources"]))


@app.command("convert-actions")
def convert_actions_cmd(
    root: Annotated[Path, typer.Argument(help="The recorded dataset (rate actions, as `roboscope record` writes).")],
    to: Annotated[str, typer.Option("--to", help="The action mode to write: absolute (the tools' targets in port "
                                    "coordinates) or delta (the targets less a reference).")],
    out: Annotated[Path, typer.Option("--out", "-o", help="New folder for the converted dataset.")],
    horizon: Annotated[int, typer.Option("--horizon", min=0, help="delta: the reference is the targets at every "
                                         "this many frames from each episode's start (0: its first frame only); an "
                                         "env with action_mode='delta', delta_horizon=N acts the same.")] = 1,
) -> None:
    """Write a recording with its actions in another action mode (RoboScopeEnv(action_mode=...)),
    from the tool targets every recording stores; the rate action is kept as tool.rate_action."""
    from roboscope_gym.dataset.convert import convert_actions  # deferred: LeRobot (~9 s)

    with user_errors(*recording_errors()):
        refuse_inside_datasets(out, [root])
        s = convert_actions(root, to, out, horizon)
    extra = f", horizon {s['delta_horizon']}" if s["action_mode"] == "delta" else ""
    Console().print(f"wrote {s['out']}: {s['episodes']} episode(s), {s['frames']} frames, {s['action_mode']} "
                    f"actions{extra}")
