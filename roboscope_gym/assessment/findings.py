"""What an attempt's figures mean against the expert reference, in words: one definition that the
trainee's scorecard (`assessment.scorecard`) and the instructor's report (`assessment.report`)
share.

- **The band** of a metric (`judged_band`): the reference episodes' own 10th-90th percentiles,
  widened on each side by a stated tolerance (`TOLERANCES`, per metric kind, each with its reason;
  a task's spec may override one: `TaskSpec.tolerances`); for the completion time, up to the
  proficiency time. The shipped references are 8 runs of a deterministic scripted expert, whose
  percentiles can be micrometres apart: alone they would call a 4 µm RCM difference "worse". The
  tolerance is what a difference must exceed to mean something (ours, each reason stated); a
  reference of real experts brings its own spread, which the tolerance then widens.
- **The verdict** (`verdict`): "in" the band, "better" or "worse" (in the metric's own direction),
  "n/a" (not measured), or "unfinished": a metric that grows with the work done (`EXTENSIVE`:
  path, depth, time, counts) is not judged better for an attempt that did not finish the task
  (one that barely moved has a short path); worse stays worse.
- **The findings** (`findings`): the attempt's shortfalls in words, each with what to do about it,
  ranked by what they cost: the task not finished (the score is 0), an error that fails the
  attempt, then the penalties and the time over the reference in score points (100 points = the
  reference's raw score), then the metrics outside their band by how many tolerances out.
- **The outcome** (`outcome_of`): the task's own result in its words (its spec's `outcome` hook).
- **Who drove** (`episode.not_own`): an attempt driven by the scripted expert or a policy, with
  learned assistance, under a supervisor's takeover or emergency stop, or ended by the real arms'
  stop, is not the trainee's own: the card and the report label it so and leave it out of the pass
  rate, the best score and the proficiency streak.
- **The proficiency streak** (`proficiency_progress`): FLS's rule for the peg transfer (Ritter-Scott,
  docs/fls.md): proficient on 2 attempts in a row, then on 10 more (not necessarily in a row).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from roboscope_gym.assessment.metrics import TOOLS, describe, task_metrics
from roboscope_gym.config import SafetyConfig
from roboscope_gym.tasks import REGISTRY
from roboscope_gym.tasks.spec import Outcome, Tolerance, load

_SAFETY = SafetyConfig()
#: the measured RCM warning (m) and the force warning (N): the guard's (docs/safety.md)
RCM_WARN_M = _SAFETY.rcm_measured_warn
FORCE_WARN_N = _SAFETY.force_warn
#: the time's tolerance: the proficiency margin (`scores.PROFICIENCY_MARGIN` is 1 + this: 1.25 x the
#: reference's median passes), so that "in the band" and "fast enough to pass" are one figure
TIME_MARGIN = 0.25

#: each metric kind's tolerance around the reference's median (ours; the reasons say why)
TOLERANCES: dict[str, Tolerance] = {
    "completion_time_s": Tolerance(0.0, TIME_MARGIN, "the proficiency margin: 1.25 x the reference's time passes"),
    "path_length_m": Tolerance(0.01, 0.25, "a quarter more path (at least 1 cm) is a detour of style, not of skill"),
    "depth_m": Tolerance(0.01, 0.25, "a quarter more motion along the shaft (at least 1 cm)"),
    "economy_of_motion": Tolerance(0.1, 0.0, "a tenth of straightness (a task whose scenes vary it more widens it)"),
    "mean_speed_m_s": Tolerance(0.0, 0.25, "a quarter slower than the expert, who drives at the speed limit"),
    "idle_time_s": Tolerance(2.0, 0.25, "2 s (or a quarter) of stillness: a look before a move"),
    "submovements": Tolerance(2.0, 0.25, "2 (or a quarter) more corrections"),
    "ldlj": Tolerance(1.0, 0.0, "LDLJ is a logarithm: 1 is a factor e in the dimensionless jerk"),
    "sparc": Tolerance(0.3, 0.15, "15 % (at least 0.3) of spectral arc length"),
    "bimanual_correlation": Tolerance(0.2, 0.0, "0.2 of correlation"),
    "bimanual_moving_fraction": Tolerance(0.1, 0.0, "a tenth of the moving time"),
    "rcm_error_max_m": Tolerance(RCM_WARN_M / 2, 0.0,
                                 f"half the guard's {1e3 * RCM_WARN_M:g} mm RCM warning"),
    "rcm_error_rms_m": Tolerance(RCM_WARN_M / 5, 0.0, f"a fifth of the guard's {1e3 * RCM_WARN_M:g} mm RCM warning"),
    "force_port_peak_N": Tolerance(1.0, 0.25, f"1 N (or a quarter): a fifth of the {FORCE_WARN_N:g} N force warning"),
    "force_tissue_peak_N": Tolerance(1.0, 0.25, f"1 N (or a quarter): a fifth of the {FORCE_WARN_N:g} N force warning"),
    "force_port_over_s": Tolerance(0.2, 0.0, "five frames over the force warning"),
    "force_tissue_over_s": Tolerance(0.2, 0.0, "five frames over the force warning"),
    "grasp_attempts": Tolerance(1.0, 0.25, "one jaw closure (or a quarter) more"),
    "failed_grasps": Tolerance(1.0, 0.0, "one fumble"),
    "safety_warnings": Tolerance(2.0, 0.25, "2 (or a quarter) more warnings"),
    "safety_clips": Tolerance(1.0, 0.0, "one limited command"),
    "safety_stops": Tolerance(0.0, 0.0, "a safety stop is never the reference's: it fails the attempt"),
    "commands_refused": Tolerance(1.0, 0.0, "one refused command"),
}
#: a task's own event count, unless its spec says otherwise
TASK_COUNT_TOLERANCE = Tolerance(1.0, 0.0, "one event either way: a count's smallest step")
#: a metric with none declared (a task's metric of a kind not above)
FALLBACK_TOLERANCE = Tolerance(0.0, 0.25, "none declared for this metric: a quarter of the reference's value")
#: metrics that grow with the work done: not judged better when the task was not finished
EXTENSIVE = frozenset({"completion_time_s", "path_length_m", "depth_m", "idle_time_s", "submovements",
                       "grasp_attempts", "failed_grasps", "force_port_over_s", "force_tissue_over_s",
                       "safety_warnings", "safety_clips", "safety_stops", "commands_refused"})
#: the values a metric can take (a band is clipped to them); the others are >= 0
RANGES = {"economy_of_motion": (0.0, 1.0), "bimanual_moving_fraction": (0.0, 1.0),
          "bimanual_correlation": (-1.0, 1.0), "ldlj": (-math.inf, 0.0), "sparc": (-math.inf, 0.0)}
VERDICTS = ("worse", "better", "in", "unfinished", "n/a")


class ReferenceLike(Protocol):
    """What the findings read of a `scores.Reference`."""

    time_s: float
    raw_score: float
    bands: dict[str, tuple[float, float]]
    medians: dict[str, float]


def base_name(name: str) -> str:
    """A metric's name without its tool (``path_length_m.left`` -> ``path_length_m``)."""
    return name.rsplit(".", 1)[0] if name.endswith(tuple(f".{t}" for t in TOOLS)) else name


def tool_of(name: str) -> str | None:
    return name.rsplit(".", 1)[1] if base_name(name) != name else None


def tolerance(name: str, task: str | None = None) -> Tolerance:
    """The tolerance of metric `name` at `task`: the task's spec's (`TaskSpec.tolerances`, by full
    name or by kind), else the generic kind's (`TOLERANCES`), else a task count's, else the fallback."""
    base = base_name(name)
    spec = REGISTRY.get(task) if task is not None else None
    if spec is not None:
        for key in (name, base):
            if key in spec.tolerances:
                return spec.tolerances[key]
    if base in TOLERANCES:
        return TOLERANCES[base]
    if task is not None and base in task_metrics(task):
        return TASK_COUNT_TOLERANCE
    return FALLBACK_TOLERANCE


def is_extensive(name: str, task: str | None = None) -> bool:
    """Whether metric `name` grows with the work done (path, time, counts; a task's own counts)."""
    base = base_name(name)
    return base in EXTENSIVE or (task is not None and base in task_metrics(task))


@dataclass(frozen=True)
class Band:
    """The band a metric is judged against: the reference episodes' own 10th-90th percentiles
    (`population`) widened on each side by the metric's tolerance there (`Tolerance.around`), or
    for the completion time up to the proficiency time; `median` is the reference's, `tol` the
    tolerance at the median (what the page states)."""

    lo: float
    hi: float
    median: float
    tol: float
    population: tuple[float, float]


def judged_band(name: str, ref: ReferenceLike, task: str | None = None) -> Band | None:
    """The band of metric `name` (None where the reference has none)."""
    if name not in ref.bands:
        return None
    plo, phi = (float(x) for x in ref.bands[name])
    median = float(ref.time_s) if name == "completion_time_s" else float(ref.medians.get(name, (plo + phi) / 2))
    tol = tolerance(name, task)
    lo, hi = plo - tol.around(plo), phi + tol.around(phi)
    if name == "completion_time_s":
        hi = (1.0 + TIME_MARGIN) * median  # slower than this fails the attempt: "worse" says the same
    rlo, rhi = RANGES.get(base_name(name), (0.0, math.inf))
    return Band(lo=max(lo, rlo), hi=min(hi, rhi), median=median, tol=tol.around(median), population=(plo, phi))


def verdict(name: str, value: float, band: Band | None, finished: bool = True, task: str | None = None) -> str:
    """One of `VERDICTS` for `value` of metric `name` against `band`."""
    if band is None or not (math.isfinite(value) and math.isfinite(band.lo) and math.isfinite(band.hi)):
        return "n/a"
    if not finished and name == "completion_time_s":
        return "unfinished"  # the outcome says it: a time of an unfinished task is not compared
    if band.lo <= value <= band.hi:
        return "in"
    low_good = describe(name, task).lower_is_better
    side = "better" if (value < band.lo) == low_good else "worse"
    if side == "better" and not finished and is_extensive(name, task):
        return "unfinished"
    return side


def judge(metrics: Mapping[str, float], ref: ReferenceLike, task: str,
          finished: bool) -> dict[str, tuple[float, float, float, str]]:
    """Every metric of `metrics` that the reference bands: name -> (value, band lo, band hi, verdict)."""
    out = {}
    for name in ref.bands:
        if name in metrics:
            b = judged_band(name, ref, task)
            assert b is not None  # the name is in ref.bands
            v = float(metrics[name])
            out[name] = (v, b.lo, b.hi, verdict(name, v, b, finished, task))
    return out


def outcome_of(task: str, task_metrics: Mapping[str, float], task_kwargs: Mapping[str, Any] | None,
               success: bool) -> Outcome:
    """The attempt's own result in the task's words (its spec's `outcome` hook), or, for a task that
    declares none, finished or not."""
    spec = REGISTRY.get(task)
    hook = spec.outcome if spec is not None else None
    if hook is None:
        return Outcome(text="task finished" if success else "task not finished", fraction=1.0 if success else 0.0,
                       missing="" if success else "the task's success test")
    out = load(hook)(dict(task_metrics), dict(task_kwargs or {}), bool(success))
    if not isinstance(out, Outcome):
        raise TypeError(f"{hook} returned {type(out).__name__}; an outcome is a roboscope_gym.tasks.spec.Outcome")
    return out


# --- the proficiency streak -------------------------------------------------------------------------

#: FLS's proficiency (Ritter-Scott): the level reached on 2 attempts in a row, then on 10 more
IN_A_ROW, MORE = 2, 10


@dataclass(frozen=True)
class Proficiency:
    """Where a trainee stands on FLS's rule: the current run of passes, whether 2 in a row has been
    reached, the passes since (up to 10), and whether the rule is met."""

    run: int
    in_a_row: bool
    more: int
    proficient: bool

    def short(self) -> str:
        """The standing in a few words (a table's cell)."""
        if self.proficient:
            return "proficient"
        if self.in_a_row:
            return f"{IN_A_ROW} in a row, {self.more} of {MORE} more"
        return f"{self.run} of {IN_A_ROW} in a row"

    def text(self) -> str:
        if self.proficient:
            return f"proficient (FLS): {IN_A_ROW} passes in a row, then {MORE} more"
        if self.in_a_row:
            return f"proficiency (FLS): {IN_A_ROW} in a row done, {self.more} of {MORE} more passes"
        return f"proficiency (FLS): {self.run} of {IN_A_ROW} passes in a row, then {MORE} more"


def proficiency_progress(passes: Sequence[bool]) -> Proficiency:
    """FLS's proficiency over the trainee's own attempts in order (True: passed)."""
    run, in_a_row, more = 0, False, 0
    for p in passes:
        run = run + 1 if p else 0
        if in_a_row and p:
            more += 1
        elif not in_a_row and run >= IN_A_ROW:
            in_a_row = True
    more = min(more, MORE)
    return Proficiency(run=run, in_a_row=in_a_row, more=more, proficient=in_a_row and more >= MORE)


# --- the findings -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Finding:
    """One shortfall of an attempt: `kind` ("outcome", "fail", "penalty", "time" or "band"), the
    metric or cause, what was seen (`text`) and what to do (`advice`), the score points it cost
    (None where it costs none directly) and, for a band finding, how many tolerances outside the
    band it lies (`severity`)."""

    kind: str
    metric: str
    text: str
    advice: str
    points: float | None = None
    severity: float = 0.0

    def line(self) -> str:
        """The finding in one line: what was seen, then what to do."""
        return f"{self.text}: {self.advice}" if self.advice else self.text


#: the tier of each kind in the ranking (lower first)
TIERS = {"outcome": 0, "fail": 1, "penalty": 2, "time": 2, "band": 3}
#: kinds the card's "work on" leaves out when it has others: the time is the sum of the rest
SUMMARY_KINDS = ("time",)

#: the generic penalty causes and failing errors in words, and what to do (a task's own words are its spec's)
CAUSE_WORDS = {"rcm_warnings": "RCM warnings", "force_over_s": "force over 5 N", "safety_stops": "safety stops"}
CAUSE_ADVICE = {"rcm_warnings": "let the tool pivot at the port; do not push the shaft sideways",
                "force_over_s": "press more lightly: watch the tissue give",
                "safety_stops": "stay inside the limits: a stop fails the attempt"}
FAIL_WORDS = {"safety_stops": "safety stop"}
#: the metrics a penalty cause speaks for (a band finding would repeat it); a cause not here speaks
#: for the metric of its own name
PENALTY_COVERS = {"force_over_s": ("force_port_over_s", "force_tissue_over_s"), "rcm_warnings": ()}


def _mm(x: float) -> str:
    return f"{1e3 * x:.0f} mm" if abs(x) >= 0.01 else f"{1e3 * x:.2f} mm"


def _ratio(v: float, m: float) -> str:
    return f"{v / m:.1f}x" if m > 0 else "more than"


def _band_words(base: str, who: str, v: float, m: float, task: str | None) -> tuple[str, str]:
    """(what was seen, what to do) for a metric found worse than its band; `who` is "your left tool"."""
    if base == "path_length_m":
        return f"{who} travelled {_ratio(v, m)} the reference's path ({_mm(v)} vs {_mm(m)})", "plan each move"
    if base == "depth_m":
        return (f"{who} moved in and out {_ratio(v, m)} as much as the reference ({_mm(v)} vs {_mm(m)})",
                "set the depth first")
    if base == "idle_time_s":
        return f"{who} stood still {v:.0f} s, the reference {m:.0f} s", "plan the next move while moving"
    if base == "mean_speed_m_s":
        return f"{who} moved at {1e3 * v:.0f} mm/s, the reference {1e3 * m:.0f} mm/s", "faster where the way is clear"
    if base == "submovements":
        return f"{who} made {v:.0f} separate movements, the reference {m:.0f}", "one smooth move to each goal"
    if base == "economy_of_motion":
        return f"{who} moved {v:.0%} straight, the reference {m:.0%}", "go straight to the goal"
    if base in ("ldlj", "sparc"):
        return f"{who} moved less smoothly ({base.upper()} {v:.1f}, the reference {m:.1f})", "speed up and slow gently"
    if base == "bimanual_correlation":
        return f"your tools' speeds went together less ({v:.2f}, the reference {m:.2f})", "move both toward the goal"
    if base == "bimanual_moving_fraction":
        return f"both tools moved at once {v:.0%} of the time, the reference {m:.0%}", "use both hands at once"
    if base in ("rcm_error_max_m", "rcm_error_rms_m"):
        what = "up to" if base == "rcm_error_max_m" else "RMS"
        return (f"{who}'s shaft strayed {what} {1e3 * v:.2f} mm from its pivot, the reference {1e3 * m:.2f} mm",
                "let the tool pivot at the port")
    if base in ("force_port_peak_N", "force_tissue_peak_N"):
        on = "the port" if "port" in base else "tissue"
        return (f"{who} pressed on {on} with up to {v:.1f} N, the reference {m:.1f} N",
                "steer the tip, not the shaft" if "port" in base else "touch lightly")
    if base in ("force_port_over_s", "force_tissue_over_s"):
        on = "the port" if "port" in base else "tissue"
        return f"{who} pressed over {FORCE_WARN_N:g} N on {on} for {v:.1f} s", "press more lightly"
    if base == "grasp_attempts":
        return f"{who} closed its jaws {v:.0f} times, the reference {m:.0f}", "line the jaws up first"
    if base == "failed_grasps":
        return f"{v:.0f} grasps caught nothing, the reference {m:.0f}", "close the jaws around the object"
    if base in ("safety_warnings", "safety_clips", "commands_refused"):
        what = {"safety_warnings": "warned", "safety_clips": "limited a command", "commands_refused":
                "refused a command"}[base]
        return f"the safety guard {what} {v:.0f} times, the reference {m:.0f}", "slow down near the limits"
    if base == "safety_stops":
        return f"{v:.0f} safety stop{'s' if v != 1 else ''}", "stay inside the limits"
    d = describe(base, task)
    spec = REGISTRY.get(task) if task is not None else None
    return f"{d.what}: {v:g}, the reference {m:g}", (spec.advice.get(base, "") if spec is not None else "")


def findings(task: str, metrics: Mapping[str, float], judged: Mapping[str, tuple[float, float, float, str]],
             ref: ReferenceLike | None, *, success: bool, end_reason: str, time_s: float,
             penalties: Mapping[str, float], failing_errors: Sequence[str], outcome: Outcome) -> list[Finding]:
    """The attempt's findings, ranked (see the module docstring). `judged` is `judge`'s (empty
    without a reference); points need the reference's raw score."""
    spec = REGISTRY.get(task)
    words = {**CAUSE_WORDS, **(dict(spec.penalty_words) if spec is not None else {})}
    fail_words = {**FAIL_WORDS, **(dict(spec.fail_words) if spec is not None else {})}
    advice = {**CAUSE_ADVICE, **(dict(spec.advice) if spec is not None else {})}
    scale = 100.0 / ref.raw_score if ref is not None and ref.raw_score > 0 else None
    out: list[Finding] = []
    if not success:
        how = {"stop": "abandoned (Esc)", "next": "ended early", "time": "time ran out",
               "safety_stop": "stopped by a safety stop", "hardware_stop": "stopped by the arms",
               "done": "ended"}.get(end_reason, end_reason or "ended")
        out.append(Finding("outcome", "success", f"{outcome.text}, {how}" + (f": {outcome.missing}" if outcome.missing
                                                                            else ""),
                           "finish the task first: an unfinished attempt scores 0",
                           points=100.0 if scale is not None else None))
    for e in failing_errors:
        out.append(Finding("fail", e, f"a {fail_words.get(e, e.replace('_', ' '))} fails the attempt",
                           advice.get(e, "")))
    for cause, seconds in penalties.items():
        if seconds <= 0:
            continue
        pts = None if scale is None else seconds * scale
        cost = f"{seconds:.0f} s of penalty" + (f", {pts:.0f} points" if pts is not None and success else "")
        out.append(Finding("penalty", cause, f"{words.get(cause, cause.replace('_', ' '))} cost {cost}",
                           advice.get(cause, ""), points=pts))
    if success and ref is not None and "completion_time_s" in judged and judged["completion_time_s"][3] == "worse":
        extra = time_s - ref.time_s
        out.append(Finding("time", "completion_time_s",
                           f"took {time_s:.1f} s, the reference {ref.time_s:.1f} s ({extra * (scale or 0):.0f} points)",
                           "the findings below say where the time went", points=extra * (scale or 0.0)))
    covered = set(outcome.covers)
    # what a penalty or a failing error has said already
    said = {m for c in (*penalties, *failing_errors) for m in PENALTY_COVERS.get(c, (c,))}
    by_base: dict[str, list[tuple[str, float, float, float, float]]] = {}
    for name, (v, _, _, ver) in judged.items():
        base = base_name(name)
        if ver != "worse" or base in covered or name == "completion_time_s" or base in said:
            continue
        b = judged_band(name, ref, task) if ref is not None else None
        if b is None:
            continue
        off = (v - b.hi) if v > b.hi else (b.lo - v)
        sev = off / b.tol if b.tol > 0 else off
        by_base.setdefault(base, []).append((name, v, b.median, sev, b.tol))
    for base, items in by_base.items():
        name, v, m, sev, _ = max(items, key=lambda x: x[3])
        tool = tool_of(name)
        text, adv = _band_words(base, "you" if tool is None else f"your {tool} tool", v, m, task)
        if len(items) == 2:
            text += f"; the {next(t for t in TOOLS if t != tool)} tool too"
        out.append(Finding("band", name, text, adv, severity=sev))
    return sorted(out, key=lambda f: (TIERS[f.kind], -(f.points or 0.0), -f.severity))


@dataclass(frozen=True)
class Focus:
    """A focus area of a trainee: a finding (its latest words) and in how many of the attempts
    looked at it came up."""

    finding: Finding
    seen: int
    of: int

    def line(self) -> str:
        return f"{self.finding.line()} (in {self.seen} of the last {self.of} attempts)" if self.of > 1 else \
            self.finding.line()


def focus_areas(per_attempt: Sequence[Sequence[Finding]], n: int = 3) -> list[Focus]:
    """The `n` findings that most cost a trainee's recent attempts (`per_attempt`: each attempt's
    findings, oldest first): one per kind and metric (both tools together), ranked by their tier
    (unfinished, failing, costed, band), then by how many attempts they came up in, then by the
    points they cost on average, then by how far outside the band."""
    seen: dict[tuple[str, str], list[Finding]] = {}
    for found in per_attempt:
        for key in dict.fromkeys((f.kind, base_name(f.metric)) for f in found):
            seen.setdefault(key, []).append(next(f for f in found if (f.kind, base_name(f.metric)) == key))
    def rank(fs: list[Finding]):
        return (TIERS[fs[-1].kind], -len(fs), -sum(f.points or 0.0 for f in fs) / len(fs), -max(f.severity for f in fs))
    ranked = sorted(seen.values(), key=rank)
    return [Focus(finding=fs[-1], seen=len(fs), of=len(per_attempt)) for fs in ranked[:n]]


def work_on(found: Sequence[Finding], n: int = 2, outcome: bool = False) -> list[Finding]:
    """The `n` findings to work on next: the top of the ranking without the time's summary where there
    is something more specific, and without the outcome (the card's first line says it) unless
    `outcome`."""
    rest = [f for f in found if outcome or f.kind != "outcome"]
    specific = [f for f in rest if f.kind not in SUMMARY_KINDS]
    return (specific or rest)[:n]


__all__ = ["EXTENSIVE", "TOLERANCES", "Band", "Finding", "Focus", "Proficiency", "findings", "focus_areas", "judge",
           "judged_band", "outcome_of", "proficiency_progress", "tolerance", "verdict", "work_on"]
