"""PointTouch's own lines of the scorecard and section of the report."""

from __future__ import annotations

from roboscope_gym.tasks.spec import Outcome, ReportSection


def scorecard_lines(metrics):
    presses = int(metrics.get("hard_presses", 0))
    return [(f"point touched {int(metrics.get('points_touched', 0))}   hard presses {presses}",
             "warn" if presses else "ok")]


def report_section(attempts):
    return ReportSection(title="Point touches", note="Each attempt's touch of the point.",
                         columns=("attempt", "touched", "distance at the end (mm)"),
                         rows=[(a.number, "yes" if a.task_metrics.get("touched") else "no",
                                round(1e3 * float(a.task_metrics.get("distance_m", float("nan"))), 2)) for a in attempts])


def outcome(task_metrics, task_kwargs, success):
    touched = bool(task_metrics.get("touched"))
    return Outcome(text="point touched" if touched else "point not touched", fraction=float(touched),
                   missing="" if success else "the point not touched")
