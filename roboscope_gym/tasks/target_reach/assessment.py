"""TargetReach's own part of the assessment (hooks of its `SPEC`; plain data in, plain data out)."""

from __future__ import annotations

import inspect
import math
from collections.abc import Mapping
from typing import Any

from roboscope_gym.tasks.spec import Outcome
from roboscope_gym.tasks.target_reach.task import TargetReach

#: the success radius when the recording names none (the task's own default, m)
DEFAULT_RADIUS = inspect.signature(TargetReach).parameters["success_radius"].default


def outcome(task_metrics: Mapping[str, float], task_kwargs: Mapping[str, Any], success: bool) -> Outcome:
    """"target reached" or "5.2 mm from the target at the end (within 3 mm needed)"."""
    radius_mm = 1e3 * float(task_kwargs.get("success_radius", DEFAULT_RADIUS))
    d_mm = 1e3 * float(task_metrics.get("distance_m", math.nan))
    at = f"{d_mm:.1f} mm" if math.isfinite(d_mm) else "an unrecorded distance"
    if success:
        return Outcome(text=f"target reached ({at} from its centre)", fraction=1.0)
    return Outcome(text=f"{at} from the target at the end (within {radius_mm:g} mm needed)", fraction=0.0,
                   missing="the target not reached")
