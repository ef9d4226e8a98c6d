"""The trainee's scorecard: what the window shows at the end of an episode, and the countdown
during one.

`scorecard(episode, reference, history)` gives a `Scorecard` with the figures, each computed by
the library (`episode_metrics`, `raw_score`, `score_episode`, `findings`), in this order on the card
(`Scorecard.lines()`, what the window draws):

- the task's own result in its words ("targets 1 of 4": its spec's `outcome` hook);
- the score, with what 100 means (the reference's raw score: the scripted expert's, for the shipped
  references) and passed or not; an unfinished attempt scores 0, and the card says why (FLS scores a
  task only when it is finished: there is no partial credit);
- the time against the cut-off and the proficiency target; the errors that fail the attempt; the
  task's own lines (its spec's `scorecard_lines`); force and RCM warnings; safety stops;
- who drove, where the attempt is not the trainee's own (`episode.not_own`: the scripted expert, a
  policy, learned assistance, a supervisor's takeover or emergency stop): it is not counted;
- an attempt the supervisor **interrupted** (an emergency stop or a takeover paused it:
  `Scorecard.interventions`, from the episode's): a line under the title says what interrupted it
  and for how long the clock was paused, the score's verdict reads "not counted" instead of passed
  or not, and its ``assessment`` has ``passed`` None, ``counted`` False, ``passed_if_counted`` and
  ``paused_s``; it is left out of the streak and the history's comparisons like every attempt not
  the trainee's own. The window, the remote pages and the metadata all read it from the card;
- the two things to work on next (`findings.work_on`: from the metrics against their bands, the
  penalties, in words);
- FLS's proficiency streak (2 in a row, then 10 more: `findings.proficiency_progress`) over the
  trainee's own attempts, and the last attempts' scores;
- the change since the trainee's last finished attempt of their own (none against an unfinished
  one, and none for an unfinished one: its 0 says nothing of the time).

`Scorecard.assessment()` is the dict the recorder stores in the episode's metadata line
(``assessment`` in meta/roboscope_episodes.jsonl), which is where the next attempt's card finds
this one (`attempt_history`).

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

from roboscope_gym.assessment.episode import Episode, not_own_of_line
from roboscope_gym.assessment.findings import Finding, Proficiency, findings, outcome_of, proficiency_progress, work_on
from roboscope_gym.assessment.metrics import episode_metrics, task_metrics, warning_events
from roboscope_gym.assessment.scores import Reference, cutoff_of, fail_on, raw_score, score_episode
from roboscope_gym.tasks import task_spec
from roboscope_gym.tasks.spec import LINE_LEVELS, Outcome, load

Color = tuple[int, int, int]
#: the card's colours (the window's palette, plus green for a pass)
WHITE, GREY, YELLOW, GREEN, RED = (235, 235, 235), (160, 160, 160), (255, 210, 60), (90, 220, 110), (255, 90, 80)
#: a task line's level (`TaskSpec.scorecard_lines`) -> its colour
LEVEL_COLOUR = dict(zip(LINE_LEVELS, (WHITE, YELLOW, RED), strict=True))

FORCE_RULES = ("tool_force",)
RCM_RULES = ("rcm_measured", "rcm")
NO_REFERENCE = "no expert reference for this task yet"
#: how an episode ended, as the card's title says it
ENDS = {"time": "time is up", "next": "ended early", "stop": "abandoned (Esc)", "safety_stop": "safety stop",
        "hardware_stop": "the arms stopped", "truncated": "stopped (unstable simulation)"}
#: how an unfinished earlier attempt shows in the card's history
SHORT_ENDS = {"time": "time up", "next": "ended", "stop": "Esc", "safety_stop": "stop", "hardware_stop": "arms stop"}
#: earlier attempts the card lists
HISTORY = 4
#: the words for the supervisor's interventions (`recording.session.Pauses`), and an interrupted attempt's verdict
INTERVENTION_WORDS = {"estop": "emergency stop", "takeover": "takeover"}
NOT_COUNTED = "not counted"


def clock(seconds: float, tenths: bool = False) -> str:
    """Seconds as m:ss, or m:ss.s with `tenths` (rounded; negative shows as 0:00)."""
    if tenths:
        t = max(0, round(10 * float(seconds)))
        return f"{t // 600}:{t % 600 // 10:02d}.{t % 10}"
    s = max(0, round(float(seconds)))
    return f"{s // 60}:{s % 60:02d}"


def countdown(elapsed_s: float, limit_s: float, target_s: float | None = None) -> str:
    """The overlay's countdown: "1:23 left of 5:00" and, with a proficiency target, "target 2:14".
    The time left is rounded up to the second (it shows 5:00 at the start, 0:00 only at the end)."""
    left = max(0.0, float(limit_s) - float(elapsed_s))
    text = f"{clock(math.ceil(left - 1e-9))} left of {clock(limit_s)}"
    return text if target_s is None else f"{text}   target {clock(target_s)}"


def attempt_history(lines, trainee: str, task: str, before: int | None = None) -> list[dict]:
    """The metadata lines (`read_episode_info`) of `trainee` at `task` with an episode index below
    `before` (every one when None), oldest first: the trainee's earlier attempts."""
    earlier = [m for m in lines if m.get("trainee") == trainee and m.get("task") == task
               and (before is None or int(m["episode_index"]) < before)]
    return sorted(earlier, key=lambda m: int(m["episode_index"]))


def previous_attempt(lines, trainee: str, task: str, before: int | None = None) -> dict | None:
    """The latest metadata line of `trainee` at `task` before episode `before`, or None."""
    earlier = attempt_history(lines, trainee, task, before)
    return earlier[-1] if earlier else None


@dataclass(frozen=True)
class Earlier:
    """One earlier attempt as the card lists it: its number (1.. among the trainee's attempts at the
    task), its normalised score (None without one), passed, finished, how it ended, and why it is
    not the trainee's own (empty: it is)."""

    number: int
    episode_index: int
    normalised: float | None
    passed: bool | None
    success: bool
    end_reason: str
    time_s: float | None
    not_own: tuple[str, ...] = ()

    @property
    def own(self) -> bool:
        return not self.not_own

    def short(self) -> str:
        if not self.success:
            what = SHORT_ENDS.get(self.end_reason, self.end_reason or "ended")
        elif self.normalised is None:
            what = "done"
        else:
            what = f"{self.normalised:.0f}" + (" pass" if self.passed else "")
        return f"#{self.number} {what}" + ("" if self.own else " (not yours)")


def _earlier(lines: list[dict]) -> list[Earlier]:
    out = []
    for k, line in enumerate(lines, 1):
        a = line.get("assessment") or {}
        out.append(Earlier(number=k, episode_index=int(line["episode_index"]), normalised=_num(a.get("normalised")),
                           passed=a.get("passed"), success=bool(line.get("success", a.get("success", False))),
                           end_reason=str(line.get("end_reason", "")),
                           time_s=_num(a.get("time_s", line.get("duration_s"))),
                           not_own=tuple(not_own_of_line(line))))
    return out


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
    #: the task's own result ("targets 1 of 4": its spec's `outcome`)
    outcome: Outcome | None = None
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
    #: the shortfalls in words, ranked (`findings.findings`)
    findings: list[Finding] = field(default_factory=list)
    #: why the attempt is not the trainee's own (empty: it is; `episode.not_own`)
    not_own: list[str] = field(default_factory=list)
    #: the supervisor's interventions that paused the attempt ({"kind", "by", "duration_s", "frames"}:
    #: the episode's); any makes it interrupted: not counted as a pass or a fail
    interventions: list[dict] = field(default_factory=list)
    #: the seconds the attempt's clock stood still for them (frames any held; its time leaves them out)
    paused_s: float = 0.0
    #: this attempt's number among the trainee's at the task (1 = the first)
    number: int = 1
    #: the trainee's earlier attempts at the task, oldest first
    history: list[Earlier] = field(default_factory=list)
    #: FLS's proficiency over the trainee's own attempts, this one included (None without a reference)
    proficiency: Proficiency | None = None
    #: the trainee's last finished attempt of their own: its episode index, and this one minus that
    #: one (None: no such attempt, or this one is unfinished or not the trainee's)
    previous_index: int | None = None
    raw_delta: float | None = None
    normalised_delta: float | None = None
    time_delta_s: float | None = None

    @property
    def has_reference(self) -> bool:
        return self.reference is not None

    @property
    def own(self) -> bool:
        return not self.not_own

    @property
    def interrupted(self) -> bool:
        """Whether the supervisor's intervention paused the attempt (`interventions`)."""
        return bool(self.interventions)

    @property
    def counted(self) -> bool:
        """Whether the attempt counts as a pass or a fail: not when it was interrupted."""
        return not self.interrupted

    def interruption(self) -> str:
        """What interrupted the attempt, in words ("" when nothing did): the card's line under its title."""
        if not self.interrupted:
            return ""
        parts = [f"{INTERVENTION_WORDS.get(i.get('kind', ''), i.get('kind', 'intervention'))} by the "
                 f"{i.get('by', 'supervisor')}" + (f" ({float(i['duration_s']):.1f} s)" if "duration_s" in i else "")
                 for i in self.interventions]
        return (f"interrupted: {', '.join(parts)}. The clock was paused for {self.paused_s:.1f} s; "
                f"{NOT_COUNTED} as a pass or a fail")

    def work_on(self) -> list[Finding]:
        """The two things to work on next (`findings.work_on`); none for an attempt that is not the
        trainee's own (its moves were not theirs)."""
        return work_on(self.findings) if self.own else []

    def assessment(self) -> dict:
        """What the recorder stores in the episode's metadata line (``assessment``)."""
        return {
            "raw": self.raw, "normalised": self.normalised, "passed": self.passed, "time_s": self.time_s,
            "cutoff_s": self.cutoff_s, "proficiency_time_s": self.proficiency_time_s, "success": self.success,
            "penalties": dict(self.penalties), **self.task_counts,
            "force_warnings": self.force_warnings, "rcm_warnings": self.rcm_warnings,
            "safety_stops": self.safety_stops,
            "failing_errors": list(self.failing_errors), "reference": self.reference,
            "outcome": None if self.outcome is None else self.outcome.text,
            "completion": None if self.outcome is None else self.outcome.fraction,
            "not_own": list(self.not_own), "work_on": [f.line() for f in self.work_on()],
            # an interrupted attempt is neither a pass nor a fail (what it would have been is kept)
            **({"passed": None, "counted": False, "passed_if_counted": self.passed, "paused_s": self.paused_s}
               if self.interrupted else {}),
        }

    def lines(self) -> list[tuple[str, Color]]:
        """The card's text lines with their colours (pass green, fail red), first the title."""
        head = "finished" if self.success else ENDS.get(self.end_reason, self.end_reason or "ended")
        out: list[tuple[str, Color]] = [(f"{self.task}: {head}   (attempt {self.number})", WHITE)]
        if self.interrupted:
            out.append((self.interruption(), YELLOW))
        if self.outcome is not None:
            text = self.outcome.text + (f": {self.outcome.missing}" if self.outcome.missing else "")
            out.append((text, WHITE if self.success else RED))
        if self.has_reference:
            verdict = NOT_COUNTED if self.interrupted else "PASSED" if self.passed else "not passed"
            colour = YELLOW if self.interrupted else GREEN if self.passed and self.success else RED
            if self.success:
                norm = "n/a" if self.normalised is None else f"{self.normalised:.1f}"
                out.append((f"score {norm}   (100 = the reference: {self.reference})   {verdict}", colour))
            else:
                out.append((f"score 0: only a finished task scores (FLS), no partial credit   {verdict}", colour))
            if self.failing_errors:
                out.append(("fails on: " + ", ".join(e.replace("_", " ") for e in self.failing_errors), RED))
        else:
            out.append((NO_REFERENCE, GREY))
        target = f"   target {clock(self.proficiency_time_s, True)}" if self.proficiency_time_s is not None else ""
        out.append((f"time {clock(self.time_s, True)} of {clock(self.cutoff_s)}{target}", WHITE))
        out.extend((text, LEVEL_COLOUR[level]) for text, level in self.task_lines)
        out.append((f"force warnings {self.force_warnings}   RCM warnings {self.rcm_warnings}",
                    YELLOW if self.force_warnings or self.rcm_warnings else WHITE))
        if self.safety_stops:
            out.append((f"safety stops {self.safety_stops}", RED))
        if self.not_own:
            out.append(("not counted as yours: " + "; ".join(self.not_own), YELLOW))
        for k, f in enumerate(self.work_on()):
            out.append((("work on: " if k == 0 else "and: ") + f.line(), YELLOW))
        if self.proficiency is not None:
            out.append((self.proficiency.text(), GREEN if self.proficiency.proficient else WHITE))
        if not self.history:
            out.append(("first attempt", WHITE))
        else:
            out.append(("earlier: " + "   ".join(e.short() for e in self.history[-HISTORY:]), GREY))
            if self.previous_index is not None:
                parts = []
                if self.has_reference and self.normalised_delta is not None:
                    parts.append(f"score {self.normalised_delta:+.1f}")
                if self.time_delta_s is not None:
                    parts.append(f"time {self.time_delta_s:+.1f} s")
                better = (self.normalised_delta or 0) > 0 or (self.normalised_delta is None
                                                              and (self.time_delta_s or 0) < 0)
                worse = (self.normalised_delta or 0) < 0
                prev = next((e.number for e in self.history if e.episode_index == self.previous_index), None)
                out.append((f"vs your last finished attempt (#{prev}): " + ("   ".join(parts) or "no figures recorded"),
                            GREEN if better else RED if worse else WHITE))
        return out


def _num(x) -> float | None:
    return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else float(x)


def paused_seconds(interventions, dt: float) -> float:
    """The seconds any of `interventions` held (their ``frames`` [first, end) together, overlaps
    once, times the frame time `dt`; an intervention without frames counts its ``duration_s``)."""
    held: set[int] = set()
    loose = 0.0
    for i in interventions:
        if i.get("frames"):
            first, end = (int(x) for x in i["frames"])
            held.update(range(first, end))
        else:
            loose += float(i.get("duration_s", 0.0))
    return len(held) * float(dt) + loose


def scorecard(episode: Episode, reference: Reference | None, history: list[dict] | dict | None = None,
              metrics: dict[str, float] | None = None) -> Scorecard:
    """The scorecard of `episode` against `reference` (None: no reference for the task yet).
    `history` is the trainee's earlier attempts' metadata lines at the task, oldest first
    (`attempt_history`; one line alone is taken as the only earlier one); the deltas are against
    the last finished one of the trainee's own (its ``assessment``; the time from ``duration_s``
    when it has none)."""
    if isinstance(history, dict):
        history = [history]
    lines = list(history or [])
    m = metrics if metrics is not None else episode_metrics(episode)
    raw, pen = raw_score(episode, m)
    hook = task_spec(episode.task).scorecard_lines
    task_lines = [] if hook is None else list(load(hook)(dict(m)))
    bad = [level for _, level in task_lines if level not in LINE_LEVELS]
    if bad:
        raise ValueError(f"{hook} gave the scorecard line level(s) {bad}; a level is one of {list(LINE_LEVELS)}")
    counts = {k: int(m.get(k, 0)) for k in task_metrics(episode.task)}
    if "failed_grasps" in m:
        counts["failed_grasps"] = int(m["failed_grasps"])
    earlier = _earlier(lines)
    card = Scorecard(
        task=episode.task, trainee=episode.trainee, end_reason=episode.end_reason, success=episode.success,
        time_s=episode.duration_s, cutoff_s=cutoff_of(episode.task), raw=raw, penalties=pen,
        force_warnings=warning_events(episode, FORCE_RULES), rcm_warnings=warning_events(episode, RCM_RULES),
        safety_stops=int(m.get("safety_stops", 0)), task_lines=task_lines, task_counts=counts,
        not_own=list(episode.not_own), interventions=[dict(i) for i in episode.interventions],
        paused_s=paused_seconds(episode.interventions, 1.0 / episode.fps), number=len(earlier) + 1, history=earlier,
    )
    if reference is not None:
        s = score_episode(episode, reference, m)
        card.normalised, card.passed = _num(s.normalised), s.passed
        card.proficiency_time_s, card.failing_errors = s.proficiency_time_s, list(s.failing_errors)
        card.reference, card.outcome, card.findings = reference.source, s.outcome, list(s.findings)
        passes = [bool(e.passed) for e in earlier if e.own] + ([bool(s.passed)] if card.own else [])
        card.proficiency = proficiency_progress(passes)
    else:
        card.outcome = outcome_of(episode.task, episode.task_metrics, episode.task_kwargs, episode.success)
        failing = [e for e in fail_on(episode.task) if m.get(e)]
        card.findings = findings(episode.task, m, {}, None, success=episode.success, end_reason=episode.end_reason,
                                 time_s=episode.duration_s, penalties=pen, failing_errors=failing,
                                 outcome=card.outcome)
    last = next((e for e in reversed(earlier) if e.own and e.success), None)
    if card.success and card.own and last is not None:
        card.previous_index = last.episode_index
        a = (lines[last.number - 1].get("assessment") or {})
        card.time_delta_s = None if last.time_s is None else card.time_s - last.time_s
        if _num(a.get("raw")) is not None:
            card.raw_delta = card.raw - float(a["raw"])
        if card.normalised is not None and last.normalised is not None:
            card.normalised_delta = card.normalised - last.normalised
    return card


__all__ = ["INTERVENTION_WORDS", "NOT_COUNTED", "NO_REFERENCE", "Earlier", "Scorecard", "attempt_history", "clock",
           "countdown", "paused_seconds", "previous_attempt", "scorecard", "warning_events"]
