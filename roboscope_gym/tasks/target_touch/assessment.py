"""TargetTouch's own part of the assessment (hooks of its `SPEC`; plain data in, plain data out)."""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from typing import Any

from roboscope_gym.tasks.spec import Outcome
from roboscope_gym.tasks.target_touch.task import FORCE_LIMIT, TargetTouch

#: the number of targets when the recording names none (the task's own default)
DEFAULT_TARGETS = inspect.signature(TargetTouch).parameters["n_targets"].default


def outcome(task_metrics: Mapping[str, float], task_kwargs: Mapping[str, Any], success: bool) -> Outcome:
    """"targets 3 of 4": the targets touched in turn; success also needs the floor force within
    its limit, which the line says when that is what was missed."""
    total = int(task_kwargs.get("n_targets", DEFAULT_TARGETS))
    done = min(total, int(task_metrics.get("targets_touched", 0)))
    peak = float(task_metrics.get("peak_floor_force_N", 0.0))
    missing = ""
    if not success and done >= total and peak > FORCE_LIMIT:
        missing = f"the floor force peaked at {peak:.1f} N, over the {FORCE_LIMIT:g} N limit"
    elif not success and done < total:
        missing = f"{total - done} target{'s' if total - done > 1 else ''} not touched"
    return Outcome(text=f"targets {done} of {total}", fraction=done / total, missing=missing, covers=("touches",))
