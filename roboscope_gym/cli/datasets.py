"""`roboscope datasets`: a recorded dataset made into another one (its actions in another mode).
The work is in `dataset.convert`."""

# heavy imports (LeRobot) inside the functions: `roboscope --help` stays fast

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from roboscope_gym.cli.options import recording_errors, refuse_inside_datasets, user_errors

app = typer.Typer(help="Datasets: a recording's actions in another action mode.", no_args_is_help=True)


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
