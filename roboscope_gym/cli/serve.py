"""`roboscope serve`: the remote console (`remote.serve.RemoteConsole`) for the person at the
server's terminal: check the settings, build the console, print each role's URL (and the warning
when it binds beyond loopback), serve until Ctrl-C and say what was saved."""

# the heavy import (the remote console builds the env) inside `serve`: `roboscope --help` stays fast

from __future__ import annotations

import logging
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape

from roboscope_gym.cli.options import (
    Backend,
    Episodes,
    EpisodeTime,
    Questionnaire,
    Rate,
    Resume,
    Rig,
    Seed,
    Task,
    TaskKwargs,
    Trainee,
    TwinFps,
    checked_task_kwargs,
    questionnaires,
    recording_errors,
    user_errors,
)
from roboscope_gym.cli.options import backend as checked_backend
from roboscope_gym.cli.record import terminal_recovery
from roboscope_gym.remote.settings import ServeConfig, ServeError, is_loopback


def serve_cmd(
    task: Task = ServeConfig.task,
    backend: Backend = ServeConfig.backend,
    rig: Rig = ServeConfig.rig,
    host: Annotated[str, typer.Option("--host", help="Address to listen on: loopback by default (put a reverse proxy "
                                      "with TLS in front for a remote trainee; see the README).")] = ServeConfig.host,
    port: Annotated[int, typer.Option("--port", help="Port to listen on (0: any free one).")] = ServeConfig.port,
    allow_remote: Annotated[bool, typer.Option("--allow-remote", help="Allow a --host other than loopback (other "
                                               "machines then reach the console directly, without TLS).")] = False,
    allow_origin: Annotated[list[str] | None, typer.Option(
        "--allow-origin", help="A page origin allowed besides the server's own, e.g. the reverse proxy's "
        "https://trainer.example.org (repeat for several).")] = None,
    root: Annotated[Path | None, typer.Option("--root", help="New folder for the session's LeRobot dataset (default: "
                                              "recordings/<task>-<UTC time>).")] = ServeConfig.root,
    trainee: Trainee = ServeConfig.trainee,
    episodes: Episodes = ServeConfig.episodes,
    seed: Seed = ServeConfig.seed,
    episode_time: EpisodeTime = ServeConfig.episode_time_s,
    task_kwargs: TaskKwargs = None,
    rate: Rate = ServeConfig.control_rate_hz,
    twin_fps: TwinFps = ServeConfig.twin_fps,
    resume: Resume = ServeConfig.resume,
    questionnaire: Questionnaire = None,
) -> None:
    """The remote console, for an off-site trainee: a web page that drives the trainer with the keyboard (Table I), with
    the live endoscope, the digital twin, the safety status and the scorecard; sessions are recorded
    like on-site ones (mode remote). Prints one URL per role (operator, supervisor, observer,
    instructor), each with its own token; Ctrl-C saves the episode in progress and stops."""
    with user_errors(ServeError):  # a refused setting is refused at once, before any import
        asked = questionnaires(questionnaire)
        cfg = ServeConfig(questionnaires=asked, task=task, backend=checked_backend(backend), rig=rig, host=host,
                          port=port,
                          allow_remote=allow_remote, allow_origins=tuple(allow_origin or ()), root=root,
                          trainee=trainee,
                          episodes=episodes, seed=seed, episode_time_s=episode_time, control_rate_hz=rate,
                          twin_fps=twin_fps, resume=resume).checked()
    with user_errors(*recording_errors(), ServeError):
        cfg.task_kwargs = checked_task_kwargs(task, task_kwargs) or None
        serve(cfg)


ROLE_NOTES = {
    "operator": "the trainee: drives with the keyboard (one at a time)",
    "supervisor": "on site: takes the lock back, emergency stop and its release",
    "observer": "watches",
    "instructor": "watches, with the scorecards",
}


def serve(cfg: ServeConfig) -> dict | None:
    """Serve `cfg` (already `checked()`) until Ctrl-C."""
    from roboscope_gym.remote.serve import RemoteConsole

    console = Console()
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    logging.getLogger("roboscope.remote").setLevel(logging.INFO)
    if cfg.backend == "ur":
        cfg.recovery = terminal_recovery(console)
    task, backend, trainee, episodes, host = cfg.task, cfg.backend, cfg.trainee, cfg.episodes, cfg.host
    with console.status(f"building the {backend} environment for {task}"):
        rc = RemoteConsole(cfg)
    if not is_loopback(host):
        console.print(f"[bold red]warning:[/] the console listens on {escape(host)}:{rc.port}, reachable from other "
                      "machines WITHOUT TLS: anyone who sees a URL below can use it. For a remote trainee, listen on "
                      "127.0.0.1 and put a reverse proxy with TLS in front (README: the off-site console).")
    console.print(f"[bold]RoboScope console[/]: {rc.env.task_name} on the {backend} backend, recording {episodes} "
                  f"episode(s) of trainee {escape(trainee)} into {cfg.root}")
    for role, url in rc.urls.items():
        console.print(f"  {role:<10} {url}   [dim]({ROLE_NOTES[role]})[/]", soft_wrap=True)
    console.print("keep these URLs private (each token is its role's key); Ctrl-C saves the episode in progress and "
                  "stops")
    if cfg.questionnaires:
        console.print(f"at the session's end the operator's page asks {', '.join(cfg.questionnaires)}: stop the server "
                      "after the trainee answered (the supervisor's page shows it)")
    rc.run()
    left = rc.questionnaires_left()
    if left:
        console.print(f"[yellow]not answered (the server stopped first): {', '.join(left)}; nothing was stored for "
                      "them")
    if rc.error is not None:
        raise rc.error
    s = rc.summary
    if s is not None:
        console.print(f"saved {len(s['episodes'])} episode(s) to {cfg.root} (mode remote)")
    return s
