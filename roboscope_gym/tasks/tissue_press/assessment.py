"""TissuePress's own part of the assessment (hooks of its `SPEC`; plain data in, plain data out)."""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from typing import Any

from roboscope_gym.tasks.spec import Outcome
from roboscope_gym.tasks.tissue_press.task import TissuePress

#: the number of presses when the recording names none (the task's own default)
DEFAULT_PRESSES = inspect.signature(TissuePress).parameters["n_presses"].default


def outcome(task_metrics: Mapping[str, float], task_kwargs: Mapping[str, Any], success: bool) -> Outcome:
    """"presses held 2 of 3": each press held at its depth in turn."""
    total = int(task_kwargs.get("n_presses", DEFAULT_PRESSES))
    done = min(total, int(task_metrics.get("presses_done", 0)))
    left = total - done
    missing = "" if success or not left else f"{left} press{'es' if left > 1 else ''} not held at depth"
    return Outcome(text=f"presses held {done} of {total}", fraction=done / total, missing=missing,
                   covers=("presses",))
