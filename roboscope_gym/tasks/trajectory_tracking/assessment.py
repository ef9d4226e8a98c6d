"""TrajectoryTracking's own part of the assessment (hooks of its `SPEC`; plain data in, plain data out)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from roboscope_gym.tasks.spec import Outcome
from roboscope_gym.tasks.trajectory_tracking.task import SUCCESS_RMSE


def outcome(task_metrics: Mapping[str, float], task_kwargs: Mapping[str, Any], success: bool) -> Outcome:
    """"path followed 100 %, tracking error 1.2 mm RMS (under 1.5 mm needed)"."""
    done = min(1.0, max(0.0, float(task_metrics.get("path_done", 0.0))))
    rmse_mm = 1e3 * float(task_metrics.get("tracking_rmse_m", 0.0))
    limit_mm = 1e3 * SUCCESS_RMSE
    text = f"path followed {100 * done:.0f} %, tracking error {rmse_mm:.1f} mm RMS (under {limit_mm:g} mm needed)"
    missing = ""
    if not success:
        missing = ("the path not followed to its end" if done < 1.0
                   else f"the tracking error over {limit_mm:g} mm RMS")
    return Outcome(text=text, fraction=done, missing=missing)
