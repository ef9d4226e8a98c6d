"""The trainee's scorecard: what the window shows at the end of an episode, and the countdown
during one.

`scorecard(episode, reference, previous)` gives a `Scorecard` with the figures, each computed by
the library (`episode_metrics`, `raw_score`, `score_episode`): time against the cut-off and the
proficiency target, the score (raw and normalised, passed or not), the task's own lines (its
spec's `scorecard_lines` hook: the peg transfer's drops and failed grasps), force and RCM
warnings, safety stops, and the change since the trainee's last attempt at the task. `Scorecard.lines()`
is what the window draws; `Scorecard.assessment()` is the dict the recorder stores in the
episode's metadata line (``assessment`` in meta/roboscope_episodes.jsonl), which is where the
next attempt's card finds this one (`previous_attempt`).

Warnings are counted as events, not ticks: a run of control ticks in which a tool has a warning
(or worse) of the rule, per tool. Force warnings are the measured guard's ``tool_force`` rule;
RCM warnings are the measured ``rcm_measured`` and the command guard's ``rcm`` rules together
(a tick with either counts once).

Without an expert reference for the task (`load_reference` raises `AssessmentError`) the card
still shows the time against the cut-off, the task's lines and the warnings, and says so instead of the score.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from roboscope_gym.assessment.episode import Episode
from roboscope_gym.assessment.metrics import episode_metrics, task_metrics, warning_events
from roboscope_gym.assessment.scores import Reference, cutoff_of, raw_score, score_episode
from roboscope_gym.tasks import task_spec
from roboscope_gym.tasks.spec import LINE_LEVELS, load

Color = tuple[int, int, int]
#: the card's colours (the window's palette, plus green for a pass)
WHITE, GREY, YELLOW, GREEN, RED = (235, 235, 235), (160, 160, 160), (255, 210, 60), (90, 220, 110), (255, 90, 80)
#: a task line's level (`TaskSpec.scorecard_lines`) -> its colour
LEVEL_COLOUR = dict(zip(LINE_LEVELS, (WHITE, YELLOW, RED)))

FORCE_RULES = ("tool_force",)
RCM_RULES = ("rcm_measured", "rcm")
NO_REFERENCE = "no expert reference for this task yet"


def clock(seconds: float, tenths: bool = False) -> str:
    """Seconds as m:ss, or m:ss.s with `tenths` (rounded; negative shows as 0:00)."""
    if tenths:
        t = max(0, int(round(10 * float(seconds))))
        return f"{t // 600}:{t % 600 // 10:02d}.{t % 10}"
    s = max(0, int(round(float(seconds))))
    return f"{s // 60}:{s % 60:02d}"


def countdown(elapsed_s: float, limit_s: float, target_s: float | None = None) -> str:
    """The overlay's countdown: "1:23 left of 5:00" and, with a proficiency target, "target 2:14".
    The time left is rounded up to the second (it shows 5:00 at the start, 0:00 only at the end)."""
    left = max(0.0, float(limit_s) - float(elapsed_s))
    text = f"{clock(math.ceil(left - 1e-9))} left of {clock(limit_s)}"
    return text if target_s is None else f"{text}   target {clock(target_s)}"


def previous_attempt(lines, trainee: str, task: str, before: int | None = None) -> dict | None:
    """The latest metadata line (`read_episode_info`) of `trainee` at `task` with an episode
    index below `before` (every one when None): the trainee's last attempt, or None."""
    earlier = [m for m in lines if m.get("trainee") == trainee and m.get("task") == task
               and (before is None or int(m["episode_index"]) < before)]
    return max(earlier, key=lambda m: int(m["episode_index"])) if earlier else None


@dataclass
class Scorecard:
    """One episode's figures for the trainee (times in s; counts are events)."""

    task: str
    trainee: str
    end_reason: str
    success: bool
    time_s: float
    cutoff_s: float
    raw: float  # cut-off - time - penalties (s), 0 when not finished (`raw_score`)
    penalties: dict[str, float]
    force_warnings: int
    rcm_warnings: int
    safety_stops: int
    #: the task's own lines (text, level: "ok", "warn" or "fail"; its spec's `scorecard_lines`)
    task_lines: list[tuple[str, str]] = field(default_factory=list)
    #: the counts of the task's own events (its spec's metrics) and the failed grasps, where it has them
    task_counts: dict[str, int] = field(default_factory=dict)
    #: against the expert reference; None without one
    normalised: float | None = None
    passed: bool | None = None
    proficiency_time_s: float | None = None
    failing_errors: list[str] = field(default_factory=list)
    reference: str | None = None  # the reference's source
    #: the trainee's last attempt at the task: its episode index, and this one minus that one
    previous_index: int | None = None
    raw_delta: float | None = None
    normalised_delta: float | None = None
    time_delta_s: float | None = None

    @property
    def has_reference(self) -> bool:
        return self.reference is not None

    def assessment(self) -> dict:
        """What the recorder stores in the episode's metadata line (``assessment``)."""
        return {
            "raw": self.raw, "normalised": self.normalised, "passed": self.passed, "time_s": self.time_s,
            "cutoff_s": self.cutoff_s, "proficiency_time_s": self.proficiency_time_s, "success": self.success,
            "penalties": dict(self.penalties), **self.task_counts,
            "force_warnings": self.force_warnings, "rcm_warnings": self.rcm_warnings,
            "safety_stops": self.safety_stops,
            "failing_errors": list(self.failing_errors), "reference": self.reference,
        }

    def lines(self) -> list[tuple[str, Color]]:
        """The card's text lines with their colours (pass green, fail red), first the title."""
        head = "finished" if self.success else {"time": "time is up", "next": "ended early",
                                                 "safety_stop": "safety stop", "stop": "stopped"}.get(
                                                     self.end_reason, self.end_reason or "ended")
        out: list[tuple[str, Color]] = [(f"{self.task}: {head}", WHITE)]
        target = f"   target {clock(self.proficiency_time_s, True)}" if self.proficiency_time_s is not None else ""
        out.append((f"time {clock(self.time_s, True)} of {clock(self.cutoff_s)}{target}", WHITE))
        if self.has_reference:
            verdict = "PASSED" if self.passed else "not passed"
            norm = "n/a" if self.normalised is None else f"{self.normalised:.1f}"
            out.append((f"score {norm}  (raw {self.raw:.1f} s)   {verdict}",
                        GREEN if self.passed else RED))
            if self.failing_errors:
                out.append(("fails on: " + ", ".join(e.replace("_", " ") for e in self.failing_errors), RED))
        else:
            out.append((NO_REFERENCE, GREY))
        out.extend((text, LEVEL_COLOUR[level]) for text, level in self.task_lines)
        out.append((f"force warnings {self.force_warnings}   RCM warnings {self.rcm_warnings}",
                    YELLOW if self.force_warnings or self.rcm_warnings else WHITE))
        if self.safety_stops:
            out.append((f"safety stops {self.safety_stops}", RED))
        if self.previous_index is None:
            out.append(("first attempt", WHITE))
        else:
            parts = []
            if self.has_reference and self.normalised_delta is not None:
                parts.append(f"score {self.normalised_delta:+.1f}")
            if self.time_delta_s is not None:
                parts.append(f"time {self.time_delta_s:+.1f} s")
            better = (self.normalised_delta or 0) > 0 or (self.normalised_delta is None and (self.time_delta_s or 0) < 0)
            worse = (self.normalised_delta or 0) < 0
            out.append(("vs last attempt: " + ("   ".join(parts) or "no figures recorded"),
                        GREEN if better else RED if worse else WHITE))
        return out


def _num(x) -> float | None:
    return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else float(x)


def scorecard(episode: Episode, reference: Reference | None, previous: dict | None = None,
              metrics: dict[str, float] | None = None) -> Scorecard:
    """The scorecard of `episode` against `reference` (None: no reference for the task yet).
    `previous` is the trainee's last attempt's metadata line (`previous_attempt`); its
    ``assessment`` gives the deltas (the time from ``duration_s`` when it has none)."""
    m = metrics if metrics is not None else episode_metrics(episode)
    raw, pen = raw_score(episode, m)
    hook = task_spec(episode.task).scorecard_lines
    lines = [] if hook is None else list(load(hook)(dict(m)))
    bad = [level for _, level in lines if level not in LINE_LEVELS]
    if bad:
        raise ValueError(f"{hook} gave the scorecard line level(s) {bad}; a level is one of {list(LINE_LEVELS)}")
    counts = {k: int(m.get(k, 0)) for k in task_metrics(episode.task)}
    if "failed_grasps" in m:
        counts["failed_grasps"] = int(m["failed_grasps"])
    card = Scorecard(
        task=episode.task, trainee=episode.trainee, end_reason=episode.end_reason, success=episode.success,
        time_s=episode.duration_s, cutoff_s=cutoff_of(episode.task), raw=raw, penalties=pen,
        force_warnings=warning_events(episode, FORCE_RULES), rcm_warnings=warning_events(episode, RCM_RULES),
        safety_stops=int(m.get("safety_stops", 0)), task_lines=lines, task_counts=counts,
    )
    if reference is not None:
        s = score_episode(episode, reference, m)
        card.normalised, card.passed = _num(s.normalised), s.passed
        card.proficiency_time_s, card.failing_errors = s.proficiency_time_s, list(s.failing_errors)
        card.reference = reference.source
    if previous is not None:
        card.previous_index = int(previous["episode_index"])
        a = previous.get("assessment") or {}
        prev_time = _num(a.get("time_s", previous.get("duration_s")))
        card.time_delta_s = None if prev_time is None else card.time_s - prev_time
        if _num(a.get("raw")) is not None:
            card.raw_delta = card.raw - float(a["raw"])
        if card.normalised is not None and _num(a.get("normalised")) is not None:
            card.normalised_delta = card.normalised - float(a["normalised"])
    return card


__all__ = ["NO_REFERENCE", "Scorecard", "clock", "countdown", "previous_attempt", "scorecard", "warning_events"]
