"""`roboscope report`: the instructor's report of recorded episodes, a page or a terminal summary."""

# heavy imports (the assessment, pyarrow, matplotlib) inside the command: `roboscope --help` stays fast

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated

import typer

from roboscope_gym.cli.options import TaskOfData, UserError, refuse_inside_datasets, user_errors
from roboscope_gym.dataset.durability import RecordingError


def report_cmd(
    datasets: Annotated[list[Path],
                        typer.Argument(help="Dataset folders that `roboscope record` wrote (one or more).")],
    trainee: Annotated[str | None, typer.Option("--trainee", help="Only this trainee's episodes.")] = None,
    task: TaskOfData = None,
    reference: Annotated[Path | None, typer.Option(
        "--reference", help="Expert reference: a JSON that `roboscope score reference` wrote, or a dataset of expert "
        "recordings (default: the scripted experts' that ship with the package).")] = None,
    scorer: Annotated[Path | None, typer.Option("--scorer", help="A trained learned scorer; its verdict is shown "
                                                "beside the score.")] = None,
    out: Annotated[Path | None, typer.Option("--out", "-o", help="HTML file to write (one self-contained page; opens "
                                             "offline).")] = None,
    text: Annotated[bool, typer.Option("--text", help="Print a summary per trainee and task in the terminal.")] = False,
) -> None:
    """The instructor's report of recorded episodes: scores and pass / fail, metrics against the
    expert band, tool paths, RCM error, forces and events, progress across days, the class view."""
    from roboscope_gym.assessment import report

    with user_errors(RecordingError):
        if out is None and not text:
            raise UserError("give --out report.html for the page, or --text for a summary in the terminal")
        refuse_inside_datasets(out, datasets)
        if out is not None:  # checked before the datasets are read; nothing is made or written on an error
            if out.is_dir():
                raise UserError(f"--out {out} is a folder: give the HTML file to write (e.g. {out / 'report.html'})")
            if not out.parent.is_dir():
                raise UserError(f"--out {out}: the folder {out.parent} does not exist; make it, or give another path")
            if not os.access(out.parent, os.W_OK | os.X_OK):
                raise UserError(f"--out {out}: this user cannot write into {out.parent}; give a folder you can write "
                                "into")
        report.report(datasets, out=out, text=text, trainee=trainee, task=task, reference=reference, scorer=scorer)
    if out is not None:
        typer.echo(f"wrote {out}")
