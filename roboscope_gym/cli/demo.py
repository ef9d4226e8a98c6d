"""`roboscope demo`: the whole loop in one command, for a newcomer.

The scripted expert does one episode of a task in the simulation; it is recorded into a LeRobot
dataset, scored against the expert reference, and the instructor's report and the episode's video
are written beside it. Each step is the command a user would run next (`roboscope record`,
`roboscope report`); the demo only chains them and says where everything went.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from roboscope_gym.cli.options import EpisodeTime, Seed, Task, UserError, recording_errors, user_errors
from roboscope_gym.cli.record import record
from roboscope_gym.recording.settings import SessionConfig
from roboscope_gym.tasks import task_spec

#: the demo's default task: its expert is done in about half a minute of simulated time
DEMO_TASK = "target_touch"


def demo_cmd(
    task: Task = DEMO_TASK,
    out: Annotated[Path, typer.Option("--out", "-o", help="A new folder for the dataset, the report and the "
                                      "video.")] = Path("roboscope-demo"),
    seed: Seed = 0,
    episode_time: EpisodeTime = None,
) -> None:
    """The whole loop in one command: the scripted expert does one episode of --task in the simulation,
    recorded into a LeRobot dataset, scored, with the instructor's report and the episode's video
    written beside it (about two minutes on a laptop's CPU; the first run after an install also
    compiles the safety checks). The paper's RCM figure is `roboscope bench rcm`."""
    console = Console()
    with user_errors(*recording_errors()):
        if out.exists():
            raise UserError(f"--out {out} already exists; nothing was written. Give a new folder (--out), or move "
                            "that one away")
        name = task_spec(task).name
        root = out / "dataset"
        out.mkdir(parents=True)
        console.print(f"[bold]1/3[/] the scripted expert does {name} (simulation), recorded into {root}")
        cfg = SessionConfig(task=name, root=root, episodes=1, device="expert", realtime=False, seed=seed,
                            trainee="expert", episode_time_s=episode_time)
        record(cfg, window=False)
        console.print("[bold]2/3[/] the instructor's report")
        from roboscope_gym.assessment import report  # deferred: plotly and the scorer, only for this step

        page = out / "report.html"
        report.report([root], out=page)
        console.print("[bold]3/3[/] the episode's video")
        video = _episode_video(root, out / f"{name}.mp4")
    console.print(f"\n[bold]done[/]: the dataset   {root}\n"
                  f"      the report    {page}   (open it in a browser; it works offline)\n"
                  f"      the video     {video}\n"
                  f"next: practise it yourself:  roboscope record --task {name} --device keyboard --root "
                  f"datasets/me --trainee me\n"
                  f"      the paper's RCM figure: roboscope bench rcm")


def _episode_video(root: Path, dest: Path) -> Path:
    """The endoscope's video of the dataset's one episode, copied to `dest` (a one-episode dataset's
    video file holds just that episode)."""
    files = sorted((root / "videos").rglob("*.mp4"))
    endoscope = [f for f in files if "endoscope" in str(f.relative_to(root))] or files
    if not endoscope:
        raise UserError(f"{root} has no video: the demo records the endoscope; see roboscope record --help")
    shutil.copy2(endoscope[0], dest)
    return dest
