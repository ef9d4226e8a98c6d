"""PegTransfer's own part of the assessment (hooks of its `SPEC`; plain data in, plain data out)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from roboscope_gym.tasks.spec import AttemptFacts, Outcome, ReportSection


def scorecard_lines(metrics: Mapping[str, float]) -> list[tuple[str, str]]:
    """The card's line of the transfer's errors: drops (those outside the view among them) and
    failed grasps, "warn" where there is any."""
    drops, outside = int(metrics.get("drops", 0)), int(metrics.get("drops_outside_view", 0))
    text = f"drops {drops}" + (f" ({outside} outside view)" if outside else "")
    failed = metrics.get("failed_grasps")
    if failed is not None:
        text += f"   failed grasps {int(failed)}"
    return [(text, "warn" if drops or failed else "ok")]


def report_section(attempts: Sequence[AttemptFacts]) -> ReportSection:
    """Per attempt: the transfers done, the drops (outside the view among them) and the grasps."""
    rows = []
    for a in attempts:
        tm, m = a.task_metrics, a.metrics
        done, total = int(tm.get("transfers_done", 0)), int(tm.get("transfers_total", 0))
        rows.append((a.number, f"{done} of {total}", int(m.get("drops", 0)), int(m.get("drops_outside_view", 0)),
                     int(m.get("grasp_attempts", 0)), int(m.get("failed_grasps", 0))))
    return ReportSection(
        title="The transfers", note="A drop outside the endoscope's view fails the attempt (FLS).",
        columns=("attempt", "transfers", "drops", "outside the view", "grasps", "failed grasps"), rows=rows)


def outcome(task_metrics: Mapping[str, float], task_kwargs: Mapping[str, Any], success: bool) -> Outcome:
    """"transfers 9 of 12": each object lifted, passed mid-air and placed, one way then back; a drop
    outside the view (FLS's error) ends the attempt and says so."""
    done, total = int(task_metrics.get("transfers_done", 0)), int(task_metrics.get("transfers_total", 0))
    outside = int(task_metrics.get("drops_outside_view", 0))
    missing = ""
    if not success:
        missing = ("an object dropped outside the endoscope's view (FLS's error)" if outside
                   else f"{total - done} transfer{'s' if total - done != 1 else ''} not done")
    return Outcome(text=f"transfers {done} of {total}" if total else "no transfer recorded",
                   fraction=done / total if total else 0.0, missing=missing, covers=("placements",))
