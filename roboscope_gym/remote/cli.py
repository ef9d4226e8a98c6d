"""What `roboscope serve` does for the person at the server's terminal: check the settings, build the
console, print each role's URL (and the warning when it binds beyond loopback), serve until Ctrl-C
and say what was saved."""

from __future__ import annotations

import logging

from rich.console import Console
from rich.markup import escape

from roboscope_gym.remote.serve import RemoteConsole
from roboscope_gym.remote.settings import ServeConfig, is_loopback

ROLE_NOTES = {
    "operator": "the trainee: drives with the keyboard (one at a time)",
    "supervisor": "on site: takes the lock back, emergency stop and its release",
    "observer": "watches",
    "instructor": "watches, with the scorecards",
}


def serve(cfg: ServeConfig) -> dict | None:
    """Serve `cfg` (already `checked()`) until Ctrl-C."""
    console = Console()
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    logging.getLogger("roboscope.remote").setLevel(logging.INFO)
    if cfg.backend == "ur":
        from roboscope_gym.recording.console import _terminal_recovery

        cfg.recovery = _terminal_recovery(console, input)
    task, backend, trainee, episodes, host = cfg.task, cfg.backend, cfg.trainee, cfg.episodes, cfg.host
    with console.status(f"building the {backend} environment for {task}"):
        rc = RemoteConsole(cfg)
    if not is_loopback(host):
        console.print(f"[bold red]warning:[/] the console listens on {escape(host)}:{rc.port}, reachable from other "
                      "machines WITHOUT TLS: anyone who sees a URL below can use it. For a remote trainee, listen on "
                      "127.0.0.1 and put a reverse proxy with TLS in front (README: the off-site console).")
    console.print(f"[bold]RoboScope console[/]: {rc.env.task_name} on the {backend} backend, recording {episodes} episode(s) "
                  f"of trainee {escape(trainee)} into {cfg.root}")
    for role, url in rc.urls.items():
        console.print(f"  {role:<10} {url}   [dim]({ROLE_NOTES[role]})[/]", soft_wrap=True)
    console.print("keep these URLs private (each token is its role's key); Ctrl-C saves the episode in progress and stops")
    rc.run()
    if rc.error is not None:
        raise rc.error
    s = rc.summary
    if s is not None:
        console.print(f"saved {len(s['episodes'])} episode(s) to {cfg.root} (mode remote)")
    return s
