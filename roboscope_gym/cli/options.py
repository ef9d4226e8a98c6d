"""The options that several `roboscope` commands take, each defined once as a typer `Annotated`
alias (a command gives its own default where the option has one), and the checks of their values:
a `UserError` says what is wrong and what to do; `user_errors` prints it as one "error:" line.

A recording session's defaults are `SessionConfig`'s (recording.settings, which imports nothing
heavy): the commands read them from there, so that the command line and the Python API agree.
"""

from __future__ import annotations

import json
import math
import os
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer

from roboscope_gym.assessment.questionnaires import QuestionnaireError, parse_names
from roboscope_gym.dataset.durability import RecordingError
from roboscope_gym.distributed import RayOptions, RayUnavailable
from roboscope_gym.hardware.errors import HardwareError
from roboscope_gym.tasks import REGISTRY, resolve_task_name, task_class

# the ids' versions are the registry's
TASK_HELP = ("Task: its name (peg_transfer, target_touch, trajectory_tracking, ...) or its Gymnasium id "
             f"({REGISTRY['peg_transfer'].gym_id.removeprefix('RoboScope/')}, {REGISTRY['target_touch'].gym_id}, ...).")
Task = Annotated[str, typer.Option("--task", "-t", help=TASK_HELP)]
#: --task of the commands that read recorded episodes: a filter
TaskOfData = Annotated[str | None, typer.Option("--task", "-t", help="Only this task's episodes (its name or its "
                                                "Gymnasium id); needed where the data holds several tasks.")]
TaskKwargs = Annotated[str | None, typer.Option(
    "--task-kwargs", help='The task\'s options as JSON, e.g. \'{"n_objects": 1, "round_trip": false}\' (default: the '
    "task's own; a recording stores them with every episode).")]
#: the results folder of the benchmarks and `score eval`
Out = Annotated[Path, typer.Option("--out", "-o", help="Folder for the JSON results and plots.")]

Episodes = Annotated[int, typer.Option("--episodes", "-n", min=1, help="Episodes to run or record.")]
Seed = Annotated[int, typer.Option("--seed", min=0, help="Seed of the first episode (episode k uses seed + k; "
                                                         "0 or more, as Gymnasium takes).")]
EpisodeTime = Annotated[float | None, typer.Option("--episode-time", min=0.1,
                                                   help="Longest episode (s); default: the task's cut-off.")]
Rate = Annotated[float | None, typer.Option("--rate", help="Control rate (Hz): 125 (UR3 CB3, the default) or 500 "
                                                          "(e-Series).")]
Backend = Annotated[str, typer.Option("--backend", help="sim (the MuJoCo twin) or ur (the real UR3s through ur_rtde, "
                                                        "or their stand-in; needs --rig).")]
Rig = Annotated[Path | None, typer.Option("--rig", help="With --backend ur: the trainer's rig file (roboscope rig init "
                                                        "writes a template).")]

# a recording's dataset
NewRoot = Annotated[Path, typer.Option("--root", help="New folder for the LeRobot dataset (e.g. datasets/peg_alice).")]
Dataset = Annotated[Path, typer.Option("--root", help="The dataset folder.")]
RepoId = Annotated[str | None, typer.Option("--repo-id", help="Dataset id (default: local/<folder name>).")]
Cameras = Annotated[list[str] | None, typer.Option("--camera", "-c", help="Camera to record (repeat for several).")]
Vcodec = Annotated[str, typer.Option("--vcodec", help="Video codec of the camera streams (h264 plays everywhere; "
                                                      "libsvtav1, AV1, is LeRobot's default).")]
Trainee = Annotated[str, typer.Option("--trainee", help="Trainee id stored with every episode.")]
Resume = Annotated[bool, typer.Option("--resume", help="Add episodes to an existing dataset at --root.")]
Questionnaire = Annotated[str | None, typer.Option(
    "--questionnaire", metavar="sus,tlx", help="At the session's end ask the trainee the usability study's "
    "questionnaires: sus (System Usability Scale), tlx (NASA-TLX, raw), or sus,tlx; stored with the dataset "
    "(meta/roboscope_questionnaires.jsonl), summarised by `roboscope report`. Default: none.")]
TwinFps = Annotated[float, typer.Option("--twin-fps", min=1.0, max=30.0,
                                        help="Frames per second of each page's twin view (rendered on the server: on a "
                                             "machine without a GPU each one costs CPU).")]

# learned assistance
ASSIST_POLICY_HELP = ("The assistant's policy: a baseline's folder (a policies/ script's output), a state-based "
                      "LeRobot checkpoint trained on rate actions (lerobot-train's .../pretrained_model) or "
                      "'expert' (the scripted oracle).")
#: the default is `policies.assist.Assistance`'s (that module loads MuJoCo: tests/cli/test_cli.py checks the two agree)
AUTHORITY = 0.5
Authority = Annotated[float, typer.Option("--authority", help="Shared control's authority: 0 = the trainee alone, "
                                                              "1 = the policy.")]

# Ray (the ray extra)
Ray = Annotated[bool, typer.Option(
    "--ray", help="Run the episodes on Ray workers: a local Ray instance on this machine, or the cluster at "
    "--ray-address (needs the ray extra: pip install 'roboscope-gym\\[ray]').")]
RayAddress = Annotated[str | None, typer.Option(
    "--ray-address", metavar="ADDRESS", help="With --ray (implied): a running Ray cluster to join, HOST:6379 "
    "(`ray start --head` on HOST), ray://HOST:10001 or auto; default: start a local instance.")]
Workers = Annotated[int | None, typer.Option(
    "--workers", "-w", min=1, help="With --ray: Ray workers running episodes at once (one CPU each; default: every CPU "
    "of the local instance or the cluster).")]
#: fault injection for the tests: the first attempt at this episode (0-based) kills its Ray worker
RayKillEpisode = Annotated[int | None, typer.Option("--ray-kill-episode", hidden=True)]

def progress_bars(console, bold: bool = False):
    """A progress display (`rich.progress.Progress`) over a command's steps or episodes: the
    description (bold for a recording's episodes), a bar, n of m, time taken and left."""
    # rich.progress takes 50 ms to import, which `roboscope --help` need not pay
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    return Progress(TextColumn("[bold]{task.description}" if bold else "{task.description}"), BarColumn(),
                    MofNCompleteColumn(), TimeElapsedColumn(), TimeRemainingColumn(), console=console)


class UserError(Exception):
    """A mistake in the command's input that the user can fix: `user_errors` prints it."""


@contextmanager
def user_errors(*errors: type[BaseException]):
    """`UserError` and `errors`, the errors a user can act on: their message in red on stderr and
    exit status 2, no traceback."""
    caught: tuple[type[BaseException], ...] = (UserError, *errors)
    try:
        yield
    except caught as e:
        text = f"{e.strerror}: {e.filename}" if isinstance(e, OSError) and e.strerror and e.filename else str(e)
        typer.secho(f"error: {text}", fg="red", err=True)
        raise typer.Exit(2) from None


def recording_errors() -> tuple[type[BaseException], ...]:
    """The errors of a recording (or of reading one) that a user can act on. OSError last: the
    recorder turns the ones it expects (a full disk, a read-only folder) into RecordingErrors that
    say what was kept; any other (a file it cannot read) is still the disk's, not a bug."""
    from roboscope_gym.teleop.device import DeviceUnavailable  # loads numba's kernels: not at `roboscope --help`

    return (RecordingError, DeviceUnavailable, ValueError, FileExistsError, OSError, HardwareError)


def refuse_inside_datasets(out: Path | None, datasets, option: str = "--out") -> None:
    """No command writes inside a dataset it reads, unless that is its job (`record`, `recover`):
    a `UserError` if `out` is one of `datasets` or inside one (``report DS --out DS/meta/info.json``
    overwrote the recording's metadata with a page). Links are followed; checked before anything
    is read or written."""
    if out is None:
        return
    o = Path(out).resolve()
    for d in datasets or ():
        if d is None:
            continue
        dr = Path(d).resolve()
        if o.is_relative_to(dr):
            raise UserError(f"{option} {out} is inside the dataset {d}, which this command reads: it writes nothing "
                            "into a dataset (it would overwrite or add to the recording's files). Give a path outside "
                            "it; nothing was written")


def out_dir(path: Path, option: str = "--out") -> Path:
    """`path` as a folder to write results into, made now, before any long work: a `UserError`
    that says why not (a file of that name, a folder that cannot be made or written)."""
    if path.exists() and not path.is_dir():
        raise UserError(f"{option} {path} is a file, not a folder: give a folder to write the results into")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise UserError(f"{option} {path}: cannot make the folder ({e.strerror or e}); "
                        "give a folder you can write into") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise UserError(f"{option} {path}: this user cannot write into the folder; give a folder you can write into")
    return path


def parse_task_kwargs(text: str | None) -> dict:
    """--task-kwargs: a JSON object of the task's options ({} when not given), or a `UserError`."""
    if not text:
        return {}
    try:
        kwargs = json.loads(text)
    except json.JSONDecodeError as e:
        raise UserError(f"--task-kwargs is not JSON ({e}): give an object, e.g. '{{\"n_objects\": 2}}'") from None
    if not isinstance(kwargs, dict):
        raise UserError(f"--task-kwargs must be a JSON object, got {text}")
    return kwargs


def checked_task_kwargs(task: str, text: str | None) -> dict:
    """--task-kwargs for `task` (a name or a Gymnasium id), checked by building the task with them
    before anything is written or run: a `UserError` naming what the task does not take."""
    kwargs = parse_task_kwargs(text)
    if kwargs:
        try:
            task_class(resolve_task_name(task))(**kwargs)
        except (TypeError, ValueError) as e:
            raise UserError(f"--task-kwargs {text}: {e}") from None
    return kwargs


def questionnaires(text: str | None) -> tuple[str, ...]:
    """--questionnaire's names ("sus,tlx" -> ("sus", "tlx"); () when not given), or a `UserError`."""
    try:
        names = parse_names(text)
    except QuestionnaireError as e:
        raise UserError(f"--questionnaire: {e}") from None
    if text is not None and not names:
        raise UserError("--questionnaire needs a name: sus, tlx or sus,tlx")
    return names


def backend(name: str) -> str:
    if name not in ("sim", "ur"):
        raise UserError(f"unknown --backend {name!r}: sim (the MuJoCo twin) or ur (the real arms, --rig)")
    return name


def positive(value: float, option: str, unit: str) -> float:
    """`value` if it is a finite positive number, else a `UserError` (NaN passes `<= 0` checks)."""
    if not (math.isfinite(value) and value > 0):
        raise UserError(f"{option} must be a positive number of {unit}, got {value}")
    return value


def ray_options(ray: bool, address: str | None, workers: int | None, kill_episode: int | None):
    """The `distributed.RayOptions` of --ray / --ray-address / --workers, or None (one process)."""
    if not ray and address is None:
        if workers is not None or kill_episode is not None:
            raise UserError("--workers is for --ray: add --ray (a local Ray instance) or --ray-address HOST:6379")
        return None
    return RayOptions(address=address, workers=workers, kill_episode=kill_episode)


#: what `--ray` refuses when Ray is missing or its cluster unreachable
RAY_ERRORS: tuple[type[BaseException], ...] = (RayUnavailable,)
