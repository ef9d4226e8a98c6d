"""Standardized training tasks, one module each; `make_task(name)` builds one by name."""

from __future__ import annotations

from tasks.base import Task
from tasks.pattern_trace import PatternTrace
from tasks.peg_transfer import PegTransfer
from tasks.target_touch import TargetReach, TargetTouch
from tasks.tissue_press import TissuePress
from tasks.trajectory_tracking import TrajectoryTracking

TASKS: dict[str, type[Task]] = {cls.name: cls for cls in (TrajectoryTracking, TargetTouch, TargetReach, PatternTrace, TissuePress, PegTransfer)}


def make_task(name: str, **kwargs) -> Task:
    try:
        cls = TASKS[name]
    except KeyError:
        raise ValueError(f"unknown task {name!r}; choose one of {sorted(TASKS)}") from None
    return cls(**kwargs)


__all__ = ["TASKS", "Task", "make_task"]
