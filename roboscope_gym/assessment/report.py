"""The instructor's report: one HTML page (or a terminal summary) of recorded episodes, per
trainee and task: each attempt's own result ("targets 1 of 4"), who drove it, scores and pass / fail,
the focus areas (the findings that most cost score, in words), each metric against its judged band
(`findings`: the reference's median with a stated tolerance), the attempt's video from the dataset,
the tools' paths, RCM error and forces, safety and task events, progress across attempts and days
with FLS's proficiency streak, the learned scorer's verdict, and a class view that sorts and
compares trainees (pass rate, percentiles), with each trainee's section folded until opened.

An attempt that is not the trainee's own (driven by the scripted expert or a policy, with learned
assistance, under a supervisor's takeover or emergency stop, ended by the real arms' stop:
`episode.not_own`) is shown, labelled, and left out of the pass rate, the best score and the streak.

`build_report` reads and scores everything first (an `AssessmentError` names what is wrong, before
anything is written); `write_html` then writes the attempts' videos into a folder beside the page
(``<page>_files/``: each episode's stretch of its cameras' video, copied or cut with PyAV) and the
page through a temporary file in the same folder, renamed at the end, so a failed run leaves an
existing report untouched. The page embeds plotly.js itself and makes no network request: it opens
offline, with its folder of videos beside it. docs/report.md says what each part of the page shows.
"""

from __future__ import annotations

import html
import json
import math
import os
import re
import shutil
import tempfile
from collections import defaultdict
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import plotly.graph_objects as go
import plotly.offline as po
import pyarrow as pa
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from roboscope_gym.assessment.episode import TOOLS, AssessmentError, Episode, load_many
from roboscope_gym.assessment.findings import (
    Finding,
    Focus,
    Proficiency,
    focus_areas,
    judged_band,
    outcome_of,
    proficiency_progress,
    tolerance,
    work_on,
)
from roboscope_gym.assessment.findings import findings as find_all
from roboscope_gym.assessment.metrics import FORCE_THRESHOLD_N, describe, episode_metrics
from roboscope_gym.assessment.questionnaires import SUS_ADJECTIVES, SUS_AVERAGE, TLX_SUBSCALES, sus_band
from roboscope_gym.assessment.questionnaires import summary as questionnaire_summary
from roboscope_gym.assessment.scorer import load_scorer
from roboscope_gym.assessment.scores import (
    PROFICIENCY_MARGIN,
    Reference,
    Score,
    cutoff_of,
    fail_on,
    fls_hand,
    load_reference,
    raw_score,
    reference_from_episodes,
    score_episode,
)
from roboscope_gym.dataset.durability import RecordingError, episode_videos, read_notes, read_questionnaires
from roboscope_gym.dataset.video import write_segment
from roboscope_gym.serialize import terminal_text
from roboscope_gym.tasks import resolve_task_name, task_spec
from roboscope_gym.tasks.spec import AttemptFacts, Outcome, ReportSection, load

# plotly (the report's figures), pyarrow and PyAV (the videos) are imported inside the functions that
# use them, and the learned scorer (torch) only when one is given: importing this module stays light

LEVEL_NAMES = {1: "warn", 2: "clip", 3: "stop"}
LEVEL_COLOURS = {1: "#d99a00", 2: "#e8590c", 3: "#c92a2a"}
TOOL_COLOURS = {"left": "#1f77b4", "right": "#d62728"}
#: a displayed metric in m or m/s is shown in mm or mm/s
DISPLAY_UNITS = {"m": ("mm", 1e3), "m/s": ("mm/s", 1e3)}
NO_SCORER = "no scorer given"
#: the words for the generic penalty causes and failing errors of `scores` (a task's own are in its
#: spec: `TaskSpec.penalty_words`, `fail_words`)
CAUSE_WORDS = {"rcm_warnings": "RCM warnings", "force_over_s": "force over 5 N", "safety_stops": "safety stops"}
FAIL_WORDS = {"safety_stops": "safety stop"}
VERDICT_ORDER = {"worse": 0, "better": 1, "in": 2, "n/a": 3}
#: the measured RCM warning (SafetyConfig.rcm_measured_warn), drawn on the RCM plot
RCM_WARN_MM = 0.5


@dataclass
class Attempt:
    """One episode of a trainee at a task, scored."""

    ep: Episode
    number: int  # 1.. in the order of recorded_at within its trainee and task
    metrics: dict[str, float]
    raw: float
    penalties: dict[str, float]
    score: Score | None  # None: no expert reference for the task
    verdict: dict | None = None  # the learned scorer's, when one was given
    #: the task's own result ("targets 1 of 4") and the shortfalls in words, ranked
    outcome: Outcome | None = None
    findings: list[Finding] = field(default_factory=list)
    #: camera -> the video's path relative to the page (`write_html` fills it), and why there is none
    videos: dict[str, str] = field(default_factory=dict)
    video_note: str = ""

    @property
    def normalised(self) -> float:
        return self.score.normalised if self.score is not None else float("nan")

    @property
    def passed(self) -> bool | None:
        return self.score.passed if self.score is not None else None

    @property
    def day(self) -> str:
        return (self.ep.recorded_at or "")[:10] or "undated"

    @property
    def not_own(self) -> list[str]:
        """Why the attempt is not the trainee's own (empty: it is; `episode.not_own`)."""
        return self.ep.not_own

    @property
    def own(self) -> bool:
        return not self.not_own


#: the attempts a trainee's focus areas look at (their latest own ones)
FOCUS_ATTEMPTS = 3


@dataclass
class Group:
    """Every attempt of one trainee at one task; the figures of the group (best, passes, streak)
    count the trainee's own attempts only."""

    trainee: str
    task: str
    attempts: list[Attempt]
    ref: Reference | None
    ref_note: str = ""  # why there is no reference

    @property
    def slug(self) -> str:
        return _slug(f"{self.trainee}--{self.task}")

    @property
    def own(self) -> list[Attempt]:
        return [a for a in self.attempts if a.own]

    @property
    def best(self) -> Attempt | None:
        """The trainee's own best attempt (None: none of their own)."""
        return max(self.own, key=lambda a: (_num(a.normalised), a.raw, -a.ep.duration_s), default=None)

    @property
    def latest(self) -> Attempt:
        return self.attempts[-1]

    @property
    def passes(self) -> int:
        return sum(1 for a in self.own if a.passed)

    @property
    def finished(self) -> int:
        return sum(1 for a in self.own if a.ep.success)

    @property
    def pass_rate(self) -> float | None:
        return self.passes / len(self.own) if self.own and self.ref is not None else None

    @property
    def proficiency(self) -> Proficiency | None:
        """FLS's proficiency over the trainee's own attempts (None without a reference)."""
        return proficiency_progress([bool(a.passed) for a in self.own]) if self.ref is not None else None

    @property
    def focus(self) -> list[Focus]:
        """The findings that most cost the trainee's latest own attempts (`findings.focus_areas`)."""
        recent = self.own[-FOCUS_ATTEMPTS:]
        return focus_areas([a.findings for a in recent]) if recent else []

    @property
    def devices(self) -> str:
        """The devices and modes of the attempts ("keyboard / onsite, expert / onsite")."""
        return ", ".join(dict.fromkeys(f"{a.ep.device or '?'} / {a.ep.mode or '?'}" for a in self.attempts))


@dataclass
class Report:
    groups: list[Group]
    refs: dict[str, Reference | None]
    ref_notes: dict[str, str]
    sources: list[str]
    scorer_card: dict | None = None
    #: the usability questionnaires' responses of the report's trainees (`durability.read_questionnaires`)
    #: and the damaged lines skipped reading them
    questionnaires: list[dict] = field(default_factory=list)
    questionnaire_problems: list[str] = field(default_factory=list)
    made_at: str = field(default_factory=lambda: datetime.now(UTC).isoformat(timespec="seconds"))

    @property
    def tasks(self) -> list[str]:
        return sorted({g.task for g in self.groups})


def _num(x) -> float:
    """x for sorting: NaN and None lowest."""
    return -math.inf if x is None or not math.isfinite(x) else float(x)


def _slug(s: str) -> str:
    return re.sub(r"[^A-Za-z0-9_-]+", "-", s).strip("-") or "x"


# --- reading and scoring ---------------------------------------------------------------------------


def _read(roots, trainee: str | None, task: str | None) -> list[Episode]:
    """`load_many`, with a damaged parquet file (a truncated copy) said in one line, not a traceback."""
    try:
        return load_many(roots, trainee, task)
    except (pa.ArrowException, OSError) as e:
        raise AssessmentError(f"cannot read the dataset's frames ({type(e).__name__}: {e}); the files are damaged or "
                              "truncated: copy the dataset again, or run `roboscope recover --root DATASET`") from None


def _references(tasks: list[str], reference) -> tuple[dict[str, Reference | None], dict[str, str]]:
    """The reference of each task: from `reference` (a `Reference`, a JSON that `roboscope score
    reference` wrote, or a dataset of expert recordings) where it covers the task, else the shipped
    one; None with a note where there is none."""
    given: dict[str, Reference] = {}
    if isinstance(reference, Reference):
        given[reference.task] = reference
    elif reference is not None:
        p = Path(reference)
        if p.is_file():
            try:
                task = json.loads(p.read_text()).get("task")
            except (ValueError, OSError, AttributeError) as err:
                raise AssessmentError(f"--reference {p} is not a reference JSON ({err}); give one that "
                                      "`roboscope score reference` wrote, or a dataset of expert recordings") from None
            if not isinstance(task, str):
                raise AssessmentError(f"--reference {p} names no task: it is not a reference JSON")
            try:
                given[task] = load_reference(task, p)
            except (TypeError, ValueError, KeyError) as err:
                raise AssessmentError(f"--reference {p} is not a reference JSON ({err})") from None
        elif p.is_dir():
            eps = [e for e in _read([p], None, None) if e.task in tasks]
            by_task = defaultdict(list)
            for e in eps:
                by_task[e.task].append(e)
            for t, es in by_task.items():
                synthetic = any(e.device == "expert" or (e.labels or {}).get("synthetic") for e in es)
                given[t] = reference_from_episodes(es, f"the expert recordings in {p.name}", synthetic=synthetic)
        else:
            raise AssessmentError(f"--reference {p}: no such file or folder; give a reference JSON or a dataset "
                                  "of expert recordings")
        if not set(given) & set(tasks):
            raise AssessmentError(f"--reference {p} is of {', '.join(sorted(given)) or 'no task'}; the episodes are "
                                  f"of {', '.join(tasks)}")
    refs: dict[str, Reference | None] = {}
    notes: dict[str, str] = {}
    for t in tasks:
        if t in given:
            refs[t] = given[t]
            continue
        try:
            refs[t] = load_reference(t)
        except AssessmentError as err:
            refs[t] = None
            notes[t] = str(err)
    return refs, notes


def load_scorer_at(path) -> object:
    """The learned scorer saved at `path` (`roboscope_gym.assessment.scorer.load_scorer`)."""
    p = Path(path)
    if not p.exists():
        raise AssessmentError(f"--scorer {p}: no such file or folder; give the scorer that was trained, or leave "
                              "--scorer out")
    try:
        return load_scorer(p)
    except AssessmentError:
        raise
    except Exception as e:  # noqa: BLE001 - a file that is not a scorer: its loader's own error, said in one line
        raise AssessmentError(f"--scorer {p}: cannot load the scorer ({type(e).__name__}: {e})") from None


def _verdicts(scorer, eps: list[Episode]) -> list[dict]:
    out = list(scorer.predict(eps))
    if len(out) != len(eps) or not all(isinstance(v, dict) and "level" in v and "score" in v for v in out):
        raise AssessmentError("the learned scorer gave no verdict (level, score) for every episode; "
                              "check that it is a scorer of this version")
    return out


def build_report(roots, trainee: str | None = None, task: str | None = None, reference=None,
                 scorer=None) -> Report:
    """Read, measure and score the episodes of the datasets at `roots` (of `trainee` and `task`
    when given). `reference`: a `Reference`, a reference JSON or an expert dataset (default: the
    shipped scripted experts' references); `scorer`: a learned scorer object (with ``predict`` and
    ``card``) or the path of a saved one. Every problem is an `AssessmentError`, raised before
    anything is written."""
    if task is not None:
        try:
            task = resolve_task_name(task)
        except ValueError as err:
            raise AssessmentError(f"--task: {err}") from None
    if scorer is not None and isinstance(scorer, (str, Path)):
        scorer = load_scorer_at(scorer)
    seen, unique = set(), []
    for r in roots:  # a dataset named twice (a shell glob and a path) counts once
        key = Path(r).resolve()
        if key not in seen:
            seen.add(key)
            unique.append(Path(r))
    return report_from_episodes(_read(unique, trainee, task), reference, scorer)


def report_from_episodes(eps: list[Episode], reference=None, scorer=None) -> Report:
    """`build_report` of episodes already read (from datasets, or made in memory): measured, scored,
    grouped by trainee and task. `reference` and `scorer` as there (a scorer object, not a path)."""
    if not eps:
        raise AssessmentError("no episode to report on")
    tasks = sorted({e.task for e in eps})
    refs, notes = _references(tasks, reference)
    verdicts = _verdicts(scorer, eps) if scorer is not None else [None] * len(eps)
    groups: dict[tuple[str, str], list[tuple[Episode, dict | None]]] = defaultdict(list)
    for e, v in zip(eps, verdicts, strict=True):
        # every attempt in its trainee's rows; what is not the trainee's own is labelled and not counted
        groups[(e.trainee, e.task)].append((e, v))
    out = []
    for (who, t), items in sorted(groups.items()):
        items.sort(key=lambda x: (x[0].recorded_at or "", x[0].source, x[0].index))
        attempts = []
        for k, (e, v) in enumerate(items, 1):
            try:
                m = episode_metrics(e)
            except ValueError:
                raise AssessmentError(f"episode {e.index} of {e.source} has {e.frames} frame(s): an empty or truncated "
                                      "episode; record it again, or leave it out with --trainee/--task") from None
            raw, pen = raw_score(e, m)
            ref = refs[t]
            s = score_episode(e, ref, m) if ref is not None else None
            if s is not None:
                outcome, found = s.outcome, s.findings
            else:
                outcome = outcome_of(t, e.task_metrics, e.task_kwargs, e.success)
                found = find_all(t, m, {}, None, success=e.success, end_reason=e.end_reason, time_s=e.duration_s,
                                 penalties=pen, failing_errors=[x for x in fail_on(t) if m.get(x)], outcome=outcome)
            attempts.append(Attempt(ep=e, number=k, metrics=m, raw=raw, penalties=pen, score=s, verdict=v,
                                    outcome=outcome, findings=list(found)))
        out.append(Group(trainee=who, task=t, attempts=attempts, ref=refs[t], ref_note=notes.get(t, "")))
    card = dict(getattr(scorer, "card", None) or {}) if scorer is not None else None
    sources = sorted({e.source for e in eps})
    trainees = {g.trainee for g in out}
    answers, problems = [], []
    for src in sources:
        if src != "live":
            responses, bad = read_questionnaires(Path(src))
            answers += [r for r in responses if str(r.get("trainee")) in trainees]
            problems += bad
    return Report(groups=out, refs=refs, ref_notes=notes, sources=sources, scorer_card=card, questionnaires=answers,
                  questionnaire_problems=problems)


# --- numbers as the page and the terminal show them ------------------------------------------------


def fmt(x, nd: int = 1) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:.{nd}f}"


def fmt_metric(x: float) -> str:
    if not math.isfinite(x):
        return "n/a"
    a = abs(x)
    if a >= 100:
        return f"{x:.0f}"
    if a >= 10:
        return f"{x:.1f}"
    if a < 1e-3:
        return "0" if a == 0 else "≈0"
    if a >= 0.01:
        return f"{x:.3g}" if a < 1 else f"{x:.2f}"
    return f"{x:.2g}"


def display_unit(name: str) -> tuple[str, float]:
    u = describe(name).unit
    return DISPLAY_UNITS.get(u, (u, 1.0))


#: a metric's name ends in its unit (``_m``, ``_m_s``); shown in another unit, the name says that one
NAME_UNITS = {"m": ("_m", "_mm"), "m/s": ("_m_s", "_mm_s")}


def display_name(name: str) -> str:
    """A metric's name as the page shows it: with the unit it is shown in (``rcm_error_rms_m.left``,
    shown in mm, is ``rcm_error_rms_mm.left``)."""
    base, dot, tool = name.partition(".")
    old_new = NAME_UNITS.get(describe(name).unit)
    if old_new is not None and base.endswith(old_new[0]):
        base = base[: -len(old_new[0])] + old_new[1]
    return base + dot + tool


def verdict_text(v: dict | None) -> str:
    if v is None:
        return NO_SCORER
    return f"{v['level']} ({float(v['score']):.2f})"


def pass_text(a: Attempt) -> str:
    if a.score is None:
        return "no reference"
    return "pass" if a.passed else "fail"


def score_label(g: Group) -> str:
    return "normalised score (%)" if g.ref is not None else "raw score (s)"


def shown_score(a: Attempt | None) -> float:
    """The score plotted and compared: normalised where there is a reference, else raw (NaN: no attempt)."""
    if a is None:
        return float("nan")
    return a.normalised if a.score is not None else a.raw


def end_text(a: Attempt) -> str:
    """How the attempt ended, in words."""
    if a.ep.success:
        return "finished"
    return {"time": "time ran out", "next": "ended early", "stop": "abandoned (Esc)", "safety_stop": "safety stop",
            "hardware_stop": "the arms stopped", "truncated": "unstable simulation"}.get(a.ep.end_reason,
                                                                                       a.ep.end_reason or "ended")


def percentile_rank(value: float, values: list[float]) -> float:
    """Where `value` lies among `values` (%, the share below it, ties counted half): NaN without values."""
    vals = [v for v in values if math.isfinite(v)]
    if not vals or not math.isfinite(value):
        return float("nan")
    below = sum(v < value for v in vals)
    same = sum(v == value for v in vals)
    return 100.0 * (below + 0.5 * same) / len(vals)


# --- figures ---------------------------------------------------------------------------------------


def _layout(fig, title: str, height: int, **kw):
    fig.update_layout(title=dict(text=title, x=0.01, font=dict(size=15)), height=height, template="plotly_white",
                      margin=dict(l=60, r=20, t=60, b=45),
                      legend=dict(orientation="h", yanchor="bottom", y=1.02, xanchor="right", x=1), **kw)
    return fig


def fig_paths(ep: Episode):
    fig = go.Figure()
    mm = ep.tip * 1e3
    t = np.arange(ep.frames) / ep.fps
    for k, tool in enumerate(TOOLS):
        p = mm[:, k]
        c = TOOL_COLOURS[tool]
        fig.add_trace(go.Scatter3d(x=p[:, 0], y=p[:, 1], z=p[:, 2], mode="lines", name=f"{tool} tip",
                                   line=dict(color=c, width=4), customdata=t,
                                   hovertemplate="%{customdata:.2f} s<br>x %{x:.1f} y %{y:.1f} z %{z:.1f} mm"))
        fig.add_trace(go.Scatter3d(x=p[[0, -1], 0], y=p[[0, -1], 1], z=p[[0, -1], 2], mode="markers",
                                   text=[f"{tool} start", f"{tool} end"], showlegend=False, hoverinfo="text",
                                   marker=dict(color=c, size=[5, 6], symbol=["circle-open", "diamond"])))
    for kind, counts in sorted(ep.task_events.items()):
        rows, cols = np.nonzero(counts)
        if len(rows):
            p = mm[rows, cols]
            fig.add_trace(go.Scatter3d(x=p[:, 0], y=p[:, 1], z=p[:, 2], mode="markers", name=kind,
                                       marker=dict(size=6, symbol="cross", color="#2b8a3e"),
                                       text=[f"{kind} ({TOOLS[c]}) at {r / ep.fps:.2f} s"
                                             for r, c in zip(rows, cols, strict=True)],
                                       hoverinfo="text"))
    _layout(fig, "Tool-tip paths (mm; drag to turn; ○ start, ◆ end)", 560)
    # one scale on every axis (a cube around both paths), so that the paths keep their shape
    lo, hi = np.nanmin(mm.reshape(-1, 3), 0), np.nanmax(mm.reshape(-1, 3), 0)
    half = max(float(np.max(hi - lo)) / 2 * 1.1, 5.0)
    mid = (lo + hi) / 2
    axes = {f"{c}axis": dict(title=f"{c} (mm)", range=[mid[i] - half, mid[i] + half]) for i, c in enumerate("xyz")}
    fig.update_layout(scene=dict(aspectmode="cube", camera=dict(eye=dict(x=1.3, y=-1.3, z=0.8)), **axes),
                      margin=dict(l=0, r=0, t=40, b=0), legend=dict(orientation="h", yanchor="top", y=1.0, x=0))
    return fig


def fig_signals(ep: Episode):
    # deferred: plotly.subplots loads plotly's figure classes (~0.25 s); `roboscope report --text` draws no figure
    from plotly.subplots import make_subplots

    t = np.arange(ep.frames) / ep.fps
    fig = make_subplots(rows=3, cols=1, shared_xaxes=True, vertical_spacing=0.07,
                        subplot_titles=("RCM error (mm)", "force from the port (N)",
                                        "force from tissue and objects (N)"))
    for k, tool in enumerate(TOOLS):
        c = TOOL_COLOURS[tool]
        for row, (y, what) in enumerate(((ep.rcm_error[:, k] * 1e3, "RCM"), (ep.force_port[:, k], "port"),
                                         (ep.force_tissue[:, k], "tissue")), 1):
            fig.add_trace(go.Scatter(x=t, y=y, mode="lines", name=tool, legendgroup=tool, showlegend=row == 1,
                                     line=dict(color=c, width=1.5),
                                     hovertemplate=f"{tool} {what}: %{{y:.2f}} at %{{x:.2f}} s<extra></extra>"),
                          row=row, col=1)
    fig.add_hline(y=RCM_WARN_MM, line=dict(dash="dot", color="#888"), row=1, col=1,
                  annotation_text="warn 0.5 mm", annotation_position="top left")
    for row in (2, 3):
        fig.add_hline(y=FORCE_THRESHOLD_N, line=dict(dash="dot", color="#888"), row=row, col=1,
                      annotation_text=f"{FORCE_THRESHOLD_N:.0f} N", annotation_position="top left")
    fig.update_xaxes(title_text="time (s)", row=3, col=1)
    _layout(fig, "RCM error and forces per tool over time", 560)
    fig.update_annotations(font_size=12)
    return fig


def _runs(active: np.ndarray) -> list[tuple[int, int]]:
    a = np.r_[0, active.astype(np.int8), 0]
    d = np.diff(a)
    return list(zip(np.nonzero(d == 1)[0], np.nonzero(d == -1)[0], strict=True))


def timeline_rows(ep: Episode) -> list[dict]:
    """Every safety run (rule, tool, level, start s, end s) and task event (kind, tool, time s) of
    `ep`, as the timeline draws them."""
    tick = 1.0 / (ep.fps * ep.ticks_per_step)
    out = []
    for rule, lv in sorted(ep.safety.items()):
        for k, tool in enumerate(TOOLS):
            for level, name in LEVEL_NAMES.items():
                for a, b in _runs(lv[:, k] == level):
                    out.append(dict(row=f"{rule} ({tool})", kind=name, level=level, t0=a * tick, t1=b * tick))
    for kind, counts in sorted(ep.task_events.items()):
        for k, tool in enumerate(TOOLS):
            for r in np.nonzero(counts[:, k])[0]:
                out.append(dict(row=f"task: {kind} ({tool})", kind=kind, level=0, t0=r / ep.fps, t1=r / ep.fps))
    return out


def fig_timeline(ep: Episode):
    rows = timeline_rows(ep)
    fig = go.Figure()
    for level, name in LEVEL_NAMES.items():
        runs = [r for r in rows if r["level"] == level]
        if not runs:
            continue
        xs, ys = [], []
        for r in runs:
            xs += [r["t0"], max(r["t1"], r["t0"] + 0.02), None]
            ys += [r["row"], r["row"], None]
        fig.add_trace(go.Scatter(x=xs, y=ys, mode="lines", line=dict(color=LEVEL_COLOURS[level], width=10),
                                 name=f"{name} (while active)", hoverinfo="skip"))
        fig.add_trace(go.Scatter(x=[r["t0"] for r in runs], y=[r["row"] for r in runs], mode="markers",
                                 marker=dict(color=LEVEL_COLOURS[level], size=9, symbol="line-ns-open", line_width=2),
                                 name=f"{name} onset", text=[f"{r['row']}: {name} {r['t0']:.2f}-{r['t1']:.2f} s"
                                                             for r in runs], hoverinfo="text"))
    ev = [r for r in rows if r["level"] == 0]
    if ev:
        fig.add_trace(go.Scatter(x=[r["t0"] for r in ev], y=[r["row"] for r in ev], mode="markers", name="task event",
                                 marker=dict(color="#2b8a3e", size=10, symbol="diamond"),
                                 text=[f"{r['row']} at {r['t0']:.2f} s" for r in ev], hoverinfo="text"))
    order = sorted({r["row"] for r in rows}, key=lambda s: (s.startswith("task:"), s))
    fig.add_vline(x=ep.duration_s, line=dict(color="#555", dash="dash"),
                  annotation_text=f"end: {ep.end_reason or '?'}", annotation_position="top left")
    if not rows:
        fig.add_annotation(text="no safety event and no task event", x=0.5, y=0.5, xref="paper", yref="paper",
                           showarrow=False, font=dict(size=14, color="#555"))
    fig.update_xaxes(title_text="time (s)", range=[0, ep.duration_s * 1.02 + 0.1])
    fig.update_yaxes(categoryorder="array", categoryarray=order[::-1], automargin=True)
    _layout(fig, "Safety events (warn / clip / stop, per rule and tool) and task events", 140 + 32 * max(3, len(order)))
    return fig


def fig_progress(g: Group):
    # deferred: plotly.subplots loads plotly's figure classes (~0.25 s); `roboscope report --text` draws no figure
    from plotly.subplots import make_subplots

    fig = make_subplots(specs=[[{"secondary_y": True}]])
    n = [a.number for a in g.attempts]
    hover = [f"attempt {a.number}, {a.ep.recorded_at or 'undated'}<br>{a.ep.key}: {pass_text(a)}"
             + ("" if a.own else "<br>not counted: " + "; ".join(a.not_own)) for a in g.attempts]
    fig.add_trace(go.Scatter(x=n, y=[shown_score(a) for a in g.attempts], mode="lines+markers", name=score_label(g),
                             line=dict(color="#1f77b4"), text=hover,
                             marker=dict(size=10, symbol=[("circle" if a.passed else "x") if a.own else "diamond-open"
                                                          for a in g.attempts],
                                         color=["#1f77b4" if a.own else "#adb5bd" for a in g.attempts]),
                             hovertemplate="%{text}<br>score %{y:.1f}<extra></extra>"), secondary_y=False)
    fig.add_trace(go.Scatter(x=n, y=[a.ep.duration_s for a in g.attempts], mode="lines+markers", name="time (s)",
                             line=dict(color="#e8590c", dash="dot"), text=hover,
                             hovertemplate="%{text}<br>time %{y:.2f} s<extra></extra>"), secondary_y=True)
    if g.ref is not None:
        fig.add_hline(y=g.ref.proficiency_time_s, line=dict(color="#e8590c", width=1), secondary_y=True)
        fig.add_annotation(x=1, xref="paper", y=g.ref.proficiency_time_s, yref="y2", xanchor="right", yanchor="bottom",
                           text=f"proficiency time {g.ref.proficiency_time_s:.1f} s", showarrow=False,
                           font=dict(size=11, color="#e8590c"))
    days: dict[str, list[int]] = defaultdict(list)
    for a in g.attempts:
        days[a.day].append(a.number)
    for k, (day, nums) in enumerate(days.items()):
        fig.add_vrect(x0=min(nums) - 0.45, x1=max(nums) + 0.45, fillcolor="#868e96" if k % 2 else "#adb5bd",
                      opacity=0.12, line_width=0, annotation_text=day, annotation_position="top left",
                      annotation_font_size=11)
    fig.update_xaxes(title_text="attempt (in the order recorded; shaded by day)", dtick=1,
                     range=[0.4, len(n) + 0.6])
    fig.update_yaxes(title_text=score_label(g), secondary_y=False)
    top = max([a.ep.duration_s for a in g.attempts] + ([g.ref.proficiency_time_s] if g.ref is not None else []))
    fig.update_yaxes(title_text="time (s)", secondary_y=True, range=[0, 1.15 * top], showgrid=False, tickmode="auto")
    fig.update_yaxes(range=[0, 1.15 * max([_num(shown_score(a)) for a in g.attempts] + [100.0 if g.ref else 1.0])],
                     secondary_y=False)
    _layout(fig, f"Progress of {g.trainee} at {g.task}: score and time per attempt (o pass, x fail, ◇ not counted)",
            380)
    return fig


def fig_class(task: str, groups: list[Group]):
    """Each trainee's best and latest score of their own and every attempt, trainees sorted by their best."""
    groups = sorted(groups, key=lambda g: -_num(shown_score(g.best)))
    names = [g.trainee for g in groups]
    latest = [g.own[-1] if g.own else None for g in groups]
    fig = go.Figure()
    fig.add_trace(go.Bar(x=names, y=[shown_score(g.best) for g in groups], name="best", marker_color="#1f77b4",
                         text=[fmt(shown_score(g.best), 0) for g in groups], textposition="outside"))
    fig.add_trace(go.Bar(x=names, y=[shown_score(a) for a in latest], name="latest", marker_color="#74c0fc",
                         text=[fmt(shown_score(a), 0) for a in latest], textposition="outside"))
    every = [(g.trainee, a) for g in groups for a in g.attempts]
    fig.add_trace(go.Scatter(x=[w for w, _ in every], y=[shown_score(a) for _, a in every], mode="markers",
                             name="every attempt (o pass, x fail, ◇ not counted)",
                             text=[a.ep.key + ("" if a.own else " (not counted)") for _, a in every],
                             marker=dict(color=["#343a40" if a.own else "#adb5bd" for _, a in every], size=8,
                                         symbol=[("circle" if a.passed else "x") if a.own else "diamond-open"
                                                 for _, a in every]),
                             hovertemplate="%{text}: %{y:.1f}<extra></extra>"))
    if groups and groups[0].ref is not None:
        fig.add_hline(y=100, line=dict(dash="dot", color="#888"), annotation_text="expert reference = 100",
                      annotation_position="top right")  # the best bars are on the left
    fig.update_layout(barmode="group")
    fig.update_xaxes(tickangle=-30 if len(groups) > 6 else 0)
    fig.update_yaxes(title_text=score_label(groups[0]), rangemode="tozero")
    _layout(fig, f"{task}: each trainee's best and latest score of their own, and every attempt", 420)
    return fig


# --- the page --------------------------------------------------------------------------------------

CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',Roboto,'DejaVu Sans',sans-serif;margin:0;color:#212529;
     background:#f8f9fa;font-size:15px;line-height:1.45}
main{max-width:1240px;margin:0 auto;padding:18px 20px 60px}
h1{font-size:26px;margin:8px 0 4px}
h2{font-size:21px;margin:34px 0 8px;border-bottom:2px solid #dee2e6;padding-bottom:4px}
h3{font-size:17px;margin:22px 0 6px} .muted{color:#6c757d;font-size:13px}
details.group{background:#fff;border:1px solid #dee2e6;border-radius:8px;padding:4px 18px;margin:10px 0}
details.group[open]{padding-bottom:16px}
details.group>summary{cursor:pointer;font-size:16px;padding:6px 0;list-style-position:outside}
details.group>summary b{font-size:17px} details.group>summary .sum{color:#495057;font-size:14px}
table{border-collapse:collapse;margin:6px 0 10px;background:#fff;font-size:14px}
th,td{border:1px solid #dee2e6;padding:3px 8px;text-align:left;vertical-align:top}
table.bands{font-size:13px;width:100%} table.bands td.what{font-size:12px}
table.bands td:nth-child(6){white-space:nowrap}
table.class{width:100%;font-size:13px} table.class td.topfocus{font-size:12px;color:#495057;min-width:240px}
th{background:#f1f3f5} td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
table.class td:first-child{white-space:nowrap}
th[data-sort]{cursor:pointer;user-select:none} th[data-sort]:after{content:' \\2195';color:#adb5bd}
th[data-dir=asc]:after{content:' \\2191';color:#212529} th[data-dir=desc]:after{content:' \\2193';color:#212529}
tr.notown td{color:#868e96;background:#f8f9fa} .label{background:#fff3bf;border-radius:4px;padding:0 5px;
     font-size:12px;color:#5c4400;white-space:nowrap}
.note{background:#fff3bf;border-left:4px solid #fab005;padding:6px 10px;margin:8px 0;font-size:14px}
.warnnote{background:#ffe3e3;border-left:4px solid #fa5252;padding:6px 10px;margin:8px 0;font-size:14px}
.focus{background:#e7f5ff;border-left:4px solid #1c7ed6;padding:6px 12px;margin:10px 0}
.focus ol{margin:4px 0 2px;padding-left:22px} .focus li{margin:2px 0}
.pass{color:#2b8a3e;font-weight:600} .fail{color:#c92a2a;font-weight:600}
.v-in{color:#495057} .v-unfinished,.v-na{color:#868e96}
.v-better{color:#1971c2;font-weight:600} .v-worse{color:#c92a2a;font-weight:600}
.plot{background:#fff;border:1px solid #e9ecef;border-radius:6px;margin:10px 0;min-height:60px}
.videos{display:flex;flex-wrap:wrap;gap:12px;margin:8px 0} .videos figure{margin:0}
.videos video{width:480px;max-width:100%;background:#000;border-radius:4px}
.videos figcaption{font-size:12px;color:#6c757d}
details summary{cursor:pointer;margin:6px 0;font-weight:600} code{font-size:13px}
nav a,nav button{margin-right:12px} .what{color:#6c757d;font-size:12px}
"""

#: the page's own script (no library but plotly.js, no network): a trainee's figures are drawn when
#: their section is opened and freed when it is closed (a browser keeps only so many WebGL canvases:
#: twelve trainees' 3-D paths at once would lose some), the class tables sort on a click of their
#: headers, a link to a trainee opens their section, and the buttons open or close every section
SCRIPT = """
(function(){
const CONFIG = {displaylogo: false, responsive: true};
function draw(root){ root.querySelectorAll('div.lazy-plot').forEach(d => {
  if (d.dataset.drawn) return;
  const fig = JSON.parse(document.getElementById(d.dataset.fig).textContent);
  Plotly.newPlot(d, fig.data, fig.layout, CONFIG); d.dataset.drawn = '1'; }); }
function free(root){ root.querySelectorAll('div.lazy-plot[data-drawn]').forEach(d => {
  Plotly.purge(d); delete d.dataset.drawn; }); }
document.querySelectorAll('details.group').forEach(g => g.addEventListener('toggle', () => {
  if (g.open) draw(g); else free(g); }));
document.querySelectorAll('.eager').forEach(draw);
function openHash(){ const id = decodeURIComponent(location.hash.slice(1));
  const el = id && document.getElementById(id);
  if (el && el.tagName === 'DETAILS') { el.open = true; el.scrollIntoView(); } }
window.addEventListener('hashchange', openHash); openHash();
document.querySelectorAll('button[data-all]').forEach(b => b.addEventListener('click', () => {
  const open = b.dataset.all === 'open';
  document.querySelectorAll('details.group').forEach(g => { g.open = open; }); }));
function key(row, i){ const c = row.cells[i]; const v = c.dataset.value !== undefined ? c.dataset.value : c.textContent;
  const n = parseFloat(v); return isNaN(n) ? [1, v.toLowerCase()] : [0, n]; }
document.querySelectorAll('table.sortable').forEach(t => t.querySelectorAll('th[data-sort]').forEach(th => {
  th.addEventListener('click', () => {
    const i = [...th.parentNode.children].indexOf(th), body = t.tBodies[0];
    const dir = th.dataset.dir === 'desc' ? 'asc' : 'desc', s = dir === 'asc' ? 1 : -1;
    const rows = [...body.rows].sort((a, b) => { const x = key(a, i), y = key(b, i);
      if (x[0] !== y[0]) return x[0] - y[0]; return x[1] < y[1] ? -s : x[1] > y[1] ? s : 0; });
    rows.forEach(r => body.appendChild(r));
    t.querySelectorAll('th').forEach(h => delete h.dataset.dir); th.dataset.dir = dir; }); }));
})();
"""


def _e(x) -> str:
    return html.escape(str(x), quote=True)


def _plot(fig, div_id: str, kind: str, **data) -> str:
    """A figure drawn by the page's script (`SCRIPT`): its JSON in a script element beside an empty
    div, drawn when its section opens (at once in an ``eager`` section)."""
    attrs = " ".join(f'data-{k}="{_e(v)}"' for k, v in data.items())
    spec = fig.to_json().replace("</", "<\\\\/")  # a "</script>" in a string must not end the element
    return (f'<div class="plot" data-plot="{kind}" {attrs}><div class="lazy-plot plotly-graph-div" id="{div_id}" '
            f'data-fig="fig-{div_id}"></div><script type="application/json" id="fig-{div_id}">{spec}</script></div>')


def _cell(text: str, cls: str = "", value=None, title: str = "", **data) -> str:
    attrs = "".join(f' data-{k}="{_e(v)}"' for k, v in data.items()) + (f' title="{_e(title)}"' if title else "")
    if value is not None:
        attrs += f' data-value="{_e(value)}"'
    return f'<td class="{cls}"{attrs}>{_e(text)}</td>'


def _reference_html(task: str, ref: Reference | None, note: str, short: bool = False) -> str:
    if ref is None:
        return (f'<p class="warnnote" data-noref="{_e(task)}"><b>No expert reference for {_e(task)}:</b> '
                f'{_e(note)}. The raw scores and penalties are shown; the normalised score, pass / fail and the '
                'metric bands need a reference.</p>')
    out = (f'<p class="muted">Reference for {_e(task)}: {_e(ref.source)}, {ref.episodes} episodes, median time '
           f'{ref.time_s:.2f} s, median raw score {ref.raw_score:.1f} s (= a normalised score of 100).</p>')
    if ref.synthetic and short:
        out += (f'<p class="note" data-synthetic="{_e(task)}"><b>Synthetic reference</b> ({_e(ref.source)}): software, '
                'not surgeons (see the note at the top).</p>')
    elif ref.synthetic:
        out += (f'<p class="note" data-synthetic="{_e(task)}"><b>Synthetic reference:</b> the expert yardstick of '
                f'{_e(task)} ({_e(ref.source)}) is software, not surgeons: scripted experts know every pose exactly '
                'and drive at the speed limit, and their runs differ only with the scene. The metric bands are the '
                "reference runs' 10th–90th percentiles widened by a stated tolerance per metric; read them and the "
                'proficiency time as this trainer\'s first figures, to be replaced by ones measured on expert '
                'surgeons.</p>')
    return out


def _proficiency_html(g: Group) -> str:
    hand = fls_hand(g.task)
    words = {**FAIL_WORDS, **task_spec(g.task).fail_words}
    fls = (f"FLS by hand (for context only): cut-off {hand[0]:.0f} s, proficiency {hand[1]:.0f} s"
           if hand else "FLS by hand: no FLS figure for this task (not an FLS task)")
    if g.ref is None:
        rob = "Robot trainer: no proficiency time without a reference"
    else:
        rob = (f"Robot trainer: proficiency {g.ref.proficiency_time_s:.1f} s ({PROFICIENCY_MARGIN:g} &times; the "
               f"reference's median {g.ref.time_s:.2f} s), finished with no "
               f"{' and no '.join(words.get(e, e) for e in fail_on(g.task))}")
    streak = "" if g.proficiency is None else f" <b>{_e(g.proficiency.text())}</b>."
    return (f'<p data-proficiency="{_e(g.ref.proficiency_time_s if g.ref else "")}"><b>Pass / fail</b>: {rob}; '
            f'task cut-off {cutoff_of(g.task):.0f} s.{streak} <span class="muted">{_e(fls)}.</span></p>')


def _focus_html(g: Group) -> str:
    """The focus areas box: the findings that most cost the trainee's latest own attempts, ranked."""
    focus = g.focus
    if not g.own:
        body = '<p class="muted">No attempt of the trainee\'s own: nothing to focus on yet.</p>'
    elif not focus:
        body = '<p>Nothing stands out: every metric within its band, no penalty.</p>'
    else:
        body = "<ol>" + "".join(f'<li data-kind="{_e(f.finding.kind)}" data-metric="{_e(f.finding.metric)}">'
                                f'{_e(_cap(f.line()))}</li>' for f in focus) + "</ol>"
    n = min(len(g.own), FOCUS_ATTEMPTS)
    return (f'<div class="focus" id="focus-{g.slug}"><b>Focus areas</b> <span class="muted">(what most cost the '
            f'latest {n} own attempt{"s" if n != 1 else ""}: an unfinished task first, then errors that fail, then '
            f'score points lost, then metrics outside their band)</span>{body}</div>')


def _cap(text: str) -> str:
    return text[:1].upper() + text[1:]


def _label(a: Attempt) -> str:
    return "" if a.own else f' <span class="label">not counted: {_e("; ".join(a.not_own))}</span>'


def _scores_table(g: Group) -> str:
    causes = sorted({c for a in g.attempts for c in a.penalties})
    words = {**CAUSE_WORDS, **task_spec(g.task).penalty_words}
    head = ["#", "episode", "recorded (UTC)", "outcome", "done (%)", "ended", "device / mode", "counted", "time (s)",
            "raw (s)", "normalised (%)", *[f"penalty: {words.get(c, c)} (s)" for c in causes], "pass / fail",
            "learned scorer"]
    rows = []
    # the instructors' notes on each attempt (`durability.read_notes`), a line under its row
    notes = {src: read_notes(Path(src)) for src in {a.ep.source for a in g.attempts} if src != "live"}
    for a in g.attempts:
        key = a.ep.key
        o = a.outcome
        cells = [_cell(str(a.number), "num"), _cell(key), _cell((a.ep.recorded_at or "undated").replace("T", " ")[:19]),
                 _cell(o.text if o else "", "outcome", o.text if o else "", title=o.missing if o else "",
                       episode=key),
                 _cell(fmt(100 * o.fraction, 0) if o else "n/a", "num completion",
                       fmt(100 * o.fraction, 0) if o else "", episode=key),
                 _cell(end_text(a), "ended", episode=key, reason=a.ep.end_reason),
                 _cell(f"{a.ep.device or '?'} / {a.ep.mode or '?'}", "device", episode=key),
                 _cell("yes" if a.own else "no: " + "; ".join(a.not_own), "counted", "yes" if a.own else "no",
                       episode=key),
                 _cell(fmt(a.ep.duration_s, 2), "num time", fmt(a.ep.duration_s, 2), episode=key),
                 _cell(fmt(a.raw), "num raw", fmt(a.raw), episode=key),
                 _cell(fmt(a.normalised), "num norm", fmt(a.normalised), episode=key)]
        cells += [_cell(fmt(a.penalties.get(c, 0.0)), "num penalty", fmt(a.penalties.get(c, 0.0)), episode=key, cause=c)
                  for c in causes]
        pt = pass_text(a)
        cells.append(_cell(pt
                           + (f" ({', '.join(a.score.failing_errors)})" if a.score and a.score.failing_errors else ""),
                           f"verdict {pt}", pt, episode=key))
        v = a.verdict
        title = "" if v is None else ", ".join(f"{k} {float(p):.2f}" for k, p in (v.get("probs") or {}).items())
        cells.append(_cell(verdict_text(v), "scorer", "" if v is None else v["level"], title=title, episode=key,
                           probs=title))
        rows.append(f'<tr data-episode="{_e(key)}" class="{"own" if a.own else "notown"}">' + "".join(cells) + "</tr>")
        for n in notes.get(a.ep.source, {}).get(a.ep.index, []):
            when = str(n.get("written_at", "")).replace("T", " ")[:16]
            rows.append(f'<tr class="note" data-note-for="{_e(key)}"><td></td><td colspan="{len(head) - 1}">'
                        f'<b>note</b> ({_e(n.get("by", "?"))}, {_e(when)}): {_e(n["text"])}</td></tr>')
    return (f'<table class="scores" id="scores-{g.slug}"><tr>' + "".join(f"<th>{_e(h)}</th>" for h in head) + "</tr>"
            + "".join(rows) + "</table>")


def _bands_table(g: Group, a: Attempt) -> str:
    if a.score is None or g.ref is None:
        return '<p class="muted">No metric bands: no reference for this task.</p>'
    rows = []
    items = sorted(a.score.against_band.items(), key=lambda kv: (VERDICT_ORDER.get(kv[1][3], 9), kv[0]))
    for name, (value, lo, hi, verdict) in items:
        unit, k = display_unit(name)
        d = describe(name, g.task)
        band = judged_band(name, g.ref, g.task)
        tol = tolerance(name, g.task)
        tip = ""
        if band is not None:
            tip = (f"reference median {fmt_metric(band.median * k)} {unit}, ± {fmt_metric(band.tol * k)} {unit} "
                   f"({tol.reason}); the reference runs' 10th–90th percentiles "
                   f"{fmt_metric(band.population[0] * k)} – {fmt_metric(band.population[1] * k)} {unit}")
        shown = {"unfinished": "not judged (unfinished)", "n/a": "n/a"}.get(verdict, verdict)
        rows.append(f'<tr data-metric="{_e(name)}" title="{_e(d.what)} (source: {_e(d.source)})">'
                    f'<td><code>{_e(display_name(name))}</code></td>'
                    + _cell(fmt_metric(value * k), "num value", fmt_metric(value * k))
                    + _cell(f"{fmt_metric(lo * k)} – {fmt_metric(hi * k)}", "num band", title=tip)
                    + _cell(shown, f"v-{verdict.replace('/', '')}", verdict) + _cell(unit, "unit")
                    + _cell(("lower" if d.lower_is_better else "higher") + " is better", "what")
                    + f'<td class="what">{_e(d.what)}</td></tr>')
    head = ('<tr><th>metric</th><th>value</th><th>band (reference runs ± tolerance)</th><th>verdict</th>'
            '<th>unit</th><th>direction</th><th>meaning</th></tr>')
    out_rows = [r for r, (_, (_, _, _, v)) in zip(rows, items, strict=True) if v != "in"]
    in_rows = [r for r, (_, (_, _, _, v)) in zip(rows, items, strict=True) if v == "in"]
    table = (f'<table class="bands" id="bands-{g.slug}-{a.number}">{head}' + "".join(out_rows) + "</table>"
             if out_rows else '<p class="muted">Every metric within its band.</p>')
    if in_rows:
        table += (f'<details class="inband"><summary>{len(in_rows)} metric(s) within their band</summary>'
                  f'<table class="bands" id="bands-in-{g.slug}-{a.number}">{head}' + "".join(in_rows)
                  + "</table></details>")
    return table


def _days_table(g: Group) -> str:
    days: dict[str, list[Attempt]] = defaultdict(list)
    for a in g.attempts:
        days[a.day].append(a)
    rows = []
    for d, x in days.items():
        own = [a for a in x if a.own]
        best = max((shown_score(a) for a in own), key=_num, default=float("nan"))
        rows.append(f'<tr data-day="{_e(d)}"><td>{_e(d)}</td><td class="num">{len(own)}</td>'
                    f'<td class="num">{len(x) - len(own)}</td><td class="num">{fmt(best)}</td>'
                    f'<td class="num">{fmt(float(np.mean([a.ep.duration_s for a in x])), 2)}</td>'
                    f'<td class="num">{sum(1 for a in own if a.passed)}</td></tr>')
    return (f'<table class="days" id="days-{g.slug}"><tr><th>day</th><th>own attempts</th><th>not counted</th>'
            f'<th>best {_e(score_label(g))}</th><th>mean time (s)</th><th>passes</th></tr>' + "".join(rows)
            + "</table>")


def _task_section_html(g: Group) -> str:
    """The task's own section (its spec's `report_section` hook), a titled table; "" without one."""
    hook = task_spec(g.task).report_section
    if hook is None:
        return ""
    facts = [AttemptFacts(number=a.number, recorded_at=a.ep.recorded_at, success=a.ep.success,
                          end_reason=a.ep.end_reason, task_metrics=dict(a.ep.task_metrics), metrics=dict(a.metrics),
                          normalised=None if a.score is None else a.score.normalised, passed=a.passed)
             for a in g.attempts]
    sec = load(hook)(facts)
    if not isinstance(sec, ReportSection):
        raise TypeError(f"{hook} returned {type(sec).__name__}; a report section is a "
                        "roboscope_gym.tasks.spec.ReportSection")
    body = "".join("<tr>" + "".join(_cell(fmt(c) if isinstance(c, float) else str(c),
                                          "num" if isinstance(c, int | float) else "") for c in row) + "</tr>"
                   for row in sec.rows)
    return (f'<h3>{_e(sec.title)}</h3><p class="muted">{_e(sec.note)}</p>'
            f'<table class="task-section" id="task-{g.slug}"><tr>' + "".join(f"<th>{_e(c)}</th>" for c in sec.columns)
            + "</tr>" + body + "</table>")


def _videos_html(a: Attempt, preload: str) -> str:
    """The attempt's camera videos (`write_html` wrote them beside the page), or why there are none."""
    if a.videos:
        figs = "".join(
            f'<figure><video controls muted preload="{preload}" src="{_e(path)}" data-episode="{_e(a.ep.key)}" '
            f'data-camera="{_e(cam)}"></video><figcaption>{_e(cam.rsplit(".", 1)[-1])}, attempt {a.number} '
            f'({_e(a.ep.key)}, {a.ep.duration_s:.1f} s)</figcaption></figure>' for cam, path in a.videos.items())
        return f'<div class="videos">{figs}</div>'
    why = a.video_note or "no camera was recorded for this attempt (kinematics only)"
    return f'<p class="muted novideo" data-episode="{_e(a.ep.key)}">Video: {_e(why)}.</p>'


def _summary_html(g: Group) -> str:
    own = g.own
    if g.ref is not None:
        rate = f"passed {g.passes} of {len(own)} own" if own else "no own attempt"
    else:
        rate = f"{len(own)} own attempt(s), no reference"
    best = f"best {fmt(shown_score(g.best))}" if g.best is not None else "no best of their own"
    extra = f", {len(g.attempts) - len(own)} not counted" if len(own) < len(g.attempts) else ""
    streak = f"; {g.proficiency.text()}" if g.proficiency is not None and own else ""
    first = work_on([f.finding for f in g.focus], 1, outcome=True)
    top = f' · <span class="sum">focus: {_e(first[0].text)}</span>' if first else ""
    return (f'<summary><b>{_e(g.trainee)}</b> · {_e(g.task)} — <span class="sum">{len(g.attempts)} attempt(s){extra}; '
            f"{rate}; {best}{_e(streak)}</span>{top}</summary>")


def _group_html(g: Group) -> str:
    a = g.own[-1] if g.own else g.latest  # the trainee's own latest in detail, where there is one
    parts = [f'<details class="group" id="group-{g.slug}" data-trainee="{_e(g.trainee)}" data-task="{_e(g.task)}">',
             _summary_html(g), _focus_html(g),
             _reference_html(g.task, g.ref, g.ref_note, short=True), _proficiency_html(g),
             "<h3>Scores per attempt</h3>", _scores_table(g),
             "<h3>Progress across sessions and days</h3>",
             _plot(fig_progress(g), f"plot-progress-{g.slug}", "progress", trainee=g.trainee, task=g.task),
             _days_table(g), _task_section_html(g),
             (f"<h3>{'Latest own' if a.own else 'Latest'} attempt in detail: {_e(a.ep.key)} (attempt {a.number}: "
              f"{_e(a.outcome.text if a.outcome else '')}, "
             f"{_e(end_text(a))}){_label(a)}</h3>"),
             _videos_html(a, "auto"),
             "<h3>Metrics against their bands</h3>", _bands_table(g, a),
             _plot(fig_paths(a.ep), f"plot-paths-{g.slug}", "paths", episode=a.ep.key),
             _plot(fig_signals(a.ep), f"plot-signals-{g.slug}", "signals", episode=a.ep.key),
             _plot(fig_timeline(a.ep), f"plot-timeline-{g.slug}", "timeline", episode=a.ep.key,
                   events=len(timeline_rows(a.ep)))]
    others = [x for x in g.attempts if x is not a][::-1]
    if others:
        parts.append("<h3>The other attempts (latest first)</h3>")
    for other in others:
        parts.append(f"<details><summary>attempt {other.number} ({_e(other.ep.key)}: "
                     f"{_e(other.outcome.text if other.outcome else '')}, {_e(end_text(other))}){_label(other)}"
                     f"</summary>{_videos_html(other, 'none')}{_bands_table(g, other)}</details>")
    parts.append("</details>")
    return "\n".join(parts)


def class_rows(gs: list[Group]) -> list[dict]:
    """The class table's figures per trainee (own attempts only): attempts, not counted, finished,
    passes, pass rate, best / latest / median score, the best's percentile among the trainees, the
    proficiency streak, the top focus area, devices."""
    bests = [shown_score(g.best) for g in gs]
    out = []
    for g in gs:
        own = g.own
        scores = [shown_score(a) for a in own]
        top = work_on([f.finding for f in g.focus], 1, outcome=True)  # the most specific: not the time's
        out.append(dict(
            group=g, attempts=len(own), not_counted=len(g.attempts) - len(own), finished=g.finished,
            passes=g.passes, pass_rate=g.pass_rate, best=shown_score(g.best),
            latest=shown_score(own[-1]) if own else float("nan"),
            median=float(np.median(scores)) if scores else float("nan"),
            percentile=percentile_rank(shown_score(g.best), bests),
            proficiency=g.proficiency, focus=_cap(top[0].text) if top else "",
            devices=g.devices, scorer=verdict_text(g.latest.verdict)))
    return out


def _pct(x: float | None) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{100 * x:.0f} %"


def _class_html(rep: Report) -> str:
    scorer = rep.scorer_card is not None  # its column only where a scorer was given
    parts = ['<section id="class" class="eager"><h2>Class view</h2>',
             ('<p class="muted">Per task, one row per trainee, of their own attempts only (what the scripted expert, a '
             'policy, learned assistance or a supervisor drove is not counted; the trainee\'s section shows it, '
             'labelled). Click a column\'s header to sort by it; a name opens the trainee\'s section.</p>')]
    for task in rep.tasks:
        gs = [g for g in rep.groups if g.task == task]
        rows = class_rows(gs)
        ref = gs[0].ref
        own = sum(r["attempts"] for r in rows)
        passes = sum(r["passes"] for r in rows)
        bests = [r["best"] for r in rows if math.isfinite(r["best"])]
        if bests:
            p10, p50, p90 = np.percentile(bests, [10, 50, 90])
            spread = (f"best {_e(score_label(gs[0]))} across trainees: 10th percentile {fmt(p10)}, median {fmt(p50)}, "
                      f"90th {fmt(p90)}")
        else:
            spread = "no trainee has an attempt of their own"
        prof = sum(1 for r in rows if r["proficiency"] is not None and r["proficiency"].proficient)
        summary = (f'<p class="class-summary" data-task="{_e(task)}"><b>{len(gs)} trainee(s)</b>, {own} own attempts'
                   + (f", passed {passes} ({_pct(passes / own if own else None)}); proficient (FLS) {prof} of "
                      f"{len(gs)}" if ref is not None else "")
                   + f"; {spread}.</p>")
        rows.sort(key=lambda r: -_num(r["best"]))
        body = "".join(
            f'<tr data-trainee="{_e(r["group"].trainee)}" data-task="{_e(task)}">'
            f'<td data-value="{_e(r["group"].trainee)}">'
            f'<a href="#group-{r["group"].slug}">{_e(r["group"].trainee)}</a></td>'
            + _cell(str(r["attempts"]), "num attempts", r["attempts"])
            + _cell(str(r["not_counted"]), "num notcounted", r["not_counted"])
            + _cell(f'{r["finished"]} of {r["attempts"]}', "num finished", r["finished"] / r["attempts"]
                    if r["attempts"] else -1)
            + _cell(f'{r["passes"]} ({_pct(r["pass_rate"])})' if r["pass_rate"] is not None else "n/a", "num passrate",
                    r["pass_rate"] if r["pass_rate"] is not None else -1)
            + _cell(fmt(r["best"]), "num best", fmt(r["best"]) if math.isfinite(r["best"]) else -1e9)
            + _cell(fmt(r["latest"]), "num latest", fmt(r["latest"]) if math.isfinite(r["latest"]) else -1e9)
            + _cell(fmt(r["median"]), "num median", fmt(r["median"]) if math.isfinite(r["median"]) else -1e9)
            + _cell(fmt(r["percentile"], 0), "num percentile", fmt(r["percentile"], 0)
                    if math.isfinite(r["percentile"]) else -1)
            + _cell(r["proficiency"].short() if r["proficiency"] is not None else "n/a",
                    "proficiency", (r["proficiency"].in_a_row * 100 + r["proficiency"].more * 10
                                    + r["proficiency"].run) if r["proficiency"] is not None else -1)
            + _cell(r["focus"], "topfocus") + _cell(r["devices"], "devices")
            + (_cell(r["scorer"], "scorer") if scorer else "") + "</tr>"
            for r in rows)
        head = ("<thead><tr><th data-sort>trainee</th><th data-sort>own attempts</th><th data-sort>not counted</th>"
                "<th data-sort>finished</th><th data-sort>passed (rate)</th>"
                f"<th data-sort data-dir=\"desc\">best {_e(score_label(gs[0]))}</th><th data-sort>latest</th>"
                "<th data-sort>median</th><th data-sort title=\"the best score's percentile among the trainees\">"
                "percentile</th><th data-sort>proficiency (FLS)</th><th>top focus area</th><th data-sort>device / mode"
                "</th>" + ("<th data-sort>learned scorer (latest)</th>" if scorer else "") + "</tr></thead>")
        parts += [f"<h3>{_e(task)}</h3>", summary,
                  f'<table class="class sortable" id="class-{_slug(task)}">{head}<tbody>{body}</tbody></table>',
                  _plot(fig_class(task, gs), f"plot-class-{_slug(task)}", "class", task=task)]
    parts.append("</section>")
    return "\n".join(parts)


def fig_tlx(summary: dict):
    """NASA-TLX: the class's mean of each subscale (bars) and each trainee's answer (dots)."""
    names = [name for name, *_ in TLX_SUBSCALES]
    labels = [f"{n} (0 = perfect)" if n == "performance" else n for n in names]
    tlx = summary["tlx"]
    fig = go.Figure()
    fig.add_trace(go.Bar(x=labels, y=[tlx["subscales"][n] for n in names], name=f"class mean (n = {tlx['n']})",
                         marker_color="#74c0fc", text=[fmt(tlx["subscales"][n], 0) for n in names],
                         textposition="outside"))
    who = [(t, p["tlx"]) for t, p in sorted(summary["trainees"].items()) if "tlx" in p]
    fig.add_trace(go.Scatter(x=[lab for _ in who for lab in labels],
                             y=[p["subscales"][n] for _, p in who for n in names], mode="markers",
                             name="each trainee", text=[t for t, _ in who for _ in names],
                             marker=dict(color="#343a40", size=8),
                             hovertemplate="%{text}: %{y}<extra></extra>"))
    fig.update_yaxes(title_text="rating (0 = very low, 100 = very high)", range=[0, 109])
    _layout(fig, "NASA-TLX subscales: the class's mean and each trainee (raw, unweighted)", 380)
    return fig


def fig_sus(summary: dict):
    """SUS per trainee (bars), with the average of many studies (68) and Bangor et al.'s adjectives."""
    who = sorted(((t, p["sus"]["sus"]) for t, p in summary["trainees"].items() if "sus" in p), key=lambda x: -x[1])
    fig = go.Figure(go.Bar(x=[t for t, _ in who], y=[v for _, v in who], marker_color="#1f77b4", name="SUS",
                           text=[fmt(v, 1) for _, v in who], textposition="outside"))
    fig.add_hline(y=SUS_AVERAGE, line=dict(dash="dot", color="#888"),
                  annotation_text=f"average of many studies ≈ {SUS_AVERAGE:.0f}", annotation_position="top right")
    fig.update_yaxes(title_text="SUS score (0-100)", range=[0, 109])
    fig.update_xaxes(tickangle=-30 if len(who) > 6 else 0)
    _layout(fig, "System Usability Scale: each trainee's latest answer", 340, showlegend=False)
    return fig


def _questionnaires_html(rep: Report) -> str:
    """The usability questionnaires: the class's SUS (mean, median, n, adjective band) and Raw TLX,
    per trainee their scores and subscales, two figures; nothing when none was answered."""
    problems = "".join(f'<p class="warnnote questionnaire-problem">{_e(p)}</p>' for p in rep.questionnaire_problems)
    s = questionnaire_summary(rep.questionnaires)
    if not s["trainees"]:
        return problems
    parts = ['<section id="questionnaires" class="eager"><h2>Usability questionnaires</h2>', problems]
    lines = []
    if s["sus"] is not None:
        q = s["sus"]
        lines.append(f'<li id="sus-summary"><b>SUS</b> (System Usability Scale, Brooke 1996): mean {fmt(q["mean"])}, '
                     f'median {fmt(q["median"])}, n = {q["n"]} (range {fmt(q["min"])}–{fmt(q["max"])}): '
                     f'<b>{_e(q["band"])}</b> on the adjective scale of Bangor, Kortum &amp; Miller (2009: '
                     + ", ".join(f"{_e(a)} ≈ {v:g}" for a, v in SUS_ADJECTIVES if a in ("poor", "OK", "good",
                                                                                       "excellent"))
                     + f'); the average of many studies is about {SUS_AVERAGE:.0f}.</li>')
    if s["tlx"] is not None:
        q = s["tlx"]
        lines.append(f'<li id="tlx-summary"><b>Raw NASA-TLX</b> (Hart 2006; the unweighted mean of the six '
                     f'subscales, 0–100, lower is less load): mean {fmt(q["raw_tlx_mean"])}, n = {q["n"]}.</li>')
    if s["skipped"]:
        lines.append(f"<li>{s['skipped']} questionnaire(s) skipped by the trainee (not counted).</li>")
    parts.append(f'<ul class="questionnaire-summary">{"".join(lines)}</ul>')
    names = [name for name, *_ in TLX_SUBSCALES]
    head = ("<thead><tr><th data-sort>trainee</th><th data-sort>SUS</th><th>adjective</th><th data-sort>Raw TLX</th>"
            + "".join(f"<th data-sort>{_e(n)}</th>" for n in names) + "<th data-sort>answered</th></tr></thead>")
    rows = []
    for who, p in sorted(s["trainees"].items()):
        sus, tlx = p.get("sus"), p.get("tlx")
        when = max(str(x.get("answered_at") or "") for x in (sus, tlx) if x is not None)
        rows.append(f'<tr data-trainee="{_e(who)}">' + _cell(who)
                    + _cell(fmt(sus["sus"]) if sus else "–", "num sus", sus["sus"] if sus else -1)
                    + _cell(sus_band(sus["sus"]) if sus else "", "band")
                    + _cell(fmt(tlx["raw_tlx"]) if tlx else "–", "num rawtlx", tlx["raw_tlx"] if tlx else -1)
                    + "".join(_cell(str(tlx["subscales"][n]) if tlx else "–", f"num tlx-{n}",
                                    tlx["subscales"][n] if tlx else -1) for n in names)
                    + _cell(when[:10]) + "</tr>")
    parts.append(f'<table class="sortable" id="questionnaire-table">{head}<tbody>{"".join(rows)}</tbody></table>')
    parts.append('<p class="muted">Each trainee\'s latest answer to each questionnaire counts (earlier ones stay in '
                 'the dataset\'s meta/roboscope_questionnaires.jsonl). TLX performance: 0 = perfect, 100 = failure. '
                 'The TLX\'s pairwise weighting of the subscales is not asked (Raw TLX).</p>')
    if s["sus"] is not None:
        parts.append(_plot(fig_sus(s), "plot-sus", "sus"))
    if s["tlx"] is not None:
        parts.append(_plot(fig_tlx(s), "plot-tlx", "tlx"))
    parts.append("</section>")
    return "\n".join(parts)


def _scorer_html(card: dict | None) -> str:
    if card is None:
        return (f'<p class="muted" id="scorer-card">Learned scorer: {NO_SCORER} (give one with --scorer; the '
                'metric scores do not need it).</p>')
    items = ", ".join(f"{_e(k)}: {_e(v)}" for k, v in card.items())
    out = f'<p id="scorer-card"><b>Learned scorer</b> ({items}).</p>'
    if card.get("synthetic"):
        out += ('<p class="note"><b>Synthetic training data:</b> the learned scorer was trained on synthetic trainees '
                '(scripted experts with added errors), not on people: its level is a second opinion beside the metric '
                'score, not a grade.</p>')
    return out


def render_html(rep: Report) -> str:
    """The whole page: plotly.js inline once (what ``include_plotlyjs=True`` embeds), then every
    figure's data, drawn by the page's script (`SCRIPT`)."""
    notes = "".join(_reference_html(t, rep.refs[t], rep.ref_notes.get(t, "")) for t in rep.tasks)
    body = "\n".join([
        "<h1>Trainee report</h1>",
        (f'<p class="muted">Made {_e(rep.made_at)} from {", ".join(_e(Path(s).name) for s in rep.sources)} · '
         f'{sum(len(g.attempts) for g in rep.groups)} episodes, {len({g.trainee for g in rep.groups})} trainee(s), '
         f'{len(rep.tasks)} task(s).</p>'),
        ('<nav><a href="#class">class view</a> '
         + ('<a href="#questionnaires">questionnaires</a> ' if questionnaire_summary(rep.questionnaires)["trainees"]
            else '') + '<a href="#trainees">trainees</a> '
         '<button type="button" data-all="open">open every trainee</button>'
         '<button type="button" data-all="close">close every trainee</button></nav>'),
        notes, _scorer_html(rep.scorer_card),
        ('<p class="muted"><b>Raw score</b> = task cut-off − time − penalties (s; 0 when the task was not finished: '
         'FLS gives no partial credit). <b>Normalised</b> = raw / the reference\'s median raw score × 100 (100 = the '
         'expert reference). <b>Metric bands</b>: the reference runs\' 10th–90th percentiles widened by a '
         'stated tolerance per metric (hover a band for it and its reason; the time\'s ends at the proficiency '
         'time); <i>better</i> / '
         '<i>worse</i> say which side of the band, in the metric\'s own direction; what grows with the work done '
         '(path, time, counts) is not judged better for an unfinished attempt. Lengths in mm (the names say so).</p>'),
        _class_html(rep), _questionnaires_html(rep), '<h2 id="trainees">Trainees</h2>',
        '<p class="muted">Each trainee\'s section opens on a click (its figures are drawn then).</p>',
        *(_group_html(g) for g in rep.groups)])
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<title>roboscope report</title><style>{CSS}</style>"
            f"<script type=\"text/javascript\">window.PlotlyConfig = {{MathJaxConfig: 'local'}};</script>"
            f"<script type=\"text/javascript\">{po.get_plotlyjs()}</script></head>"
            f"<body><main>{body}</main><script type=\"text/javascript\">{SCRIPT}</script></body></html>\n")


def videos_folder(out: Path) -> Path:
    """Where `write_html` puts the page's videos: ``<page>_files`` beside it."""
    out = Path(out)
    return out.with_name(f"{out.stem}_files")


def _write_videos(rep: Report, folder: Path, tmp: Path) -> None:
    """Each attempt's camera videos into `tmp` (the folder-to-be `folder`), noted on the attempt."""

    for g in rep.groups:
        for a in g.attempts:
            a.videos, a.video_note = {}, ""
            if a.ep.source == "live":
                continue
            try:
                found = episode_videos(Path(a.ep.source), a.ep.index)
            except RecordingError as err:
                a.video_note = f"not read ({err})"
                continue
            for cam, (src, start, end) in found.items():
                name = f"{g.slug}-{a.number}-{_slug(cam.rsplit('.', 1)[-1])}.mp4"
                try:
                    write_segment(src, start, end, tmp / name)
                except (OSError, ValueError) as err:
                    a.video_note = f"{src.name} could not be read ({err})"
                    continue
                a.videos[cam] = f"{folder.name}/{name}"


def write_html(rep: Report, out: Path) -> Path:
    """Write the page to `out` and the attempts' videos to `videos_folder(out)`: the videos into a
    temporary folder first, then the page through a temporary file, each renamed at the end (an
    existing report is replaced whole, or left as it was when something fails before). A folder of
    that name that holds anything but videos is not touched: an `AssessmentError` says so."""
    out = Path(out)
    folder = videos_folder(out)
    if folder.exists() and (not folder.is_dir() or any(p.suffix != ".mp4" for p in folder.iterdir())):
        raise AssessmentError(f"{folder} is there and holds more than a report's videos: give the page another name "
                              "(--out), or move that folder")
    tmp_dir = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=out.parent))
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent)
    umask = os.umask(0)
    os.umask(umask)
    try:
        _write_videos(rep, folder, tmp_dir)
        text = render_html(rep)
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp's file is the user's only; a report is for sharing
        os.chmod(tmp_dir, 0o777 & ~umask)
        old = None
        if folder.exists():
            old = folder.with_name(f".{folder.name}.old-{os.getpid()}")
            folder.rename(old)
        if any(tmp_dir.iterdir()):
            tmp_dir.rename(folder)
        else:
            tmp_dir.rmdir()
        os.replace(tmp, out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        shutil.rmtree(tmp_dir, ignore_errors=True)
        raise
    return out


# --- the terminal ----------------------------------------------------------------------------------


def _term(x) -> str:
    """Text from a dataset (a trainee's name, a task, a path) for the terminal table: control
    characters escaped (an ANSI escape sequence in a name would recolour or clear the terminal),
    then rich's markup (a name with square brackets is shown as it is)."""
    return escape(terminal_text(x))


def text_tables(rep: Report):
    """The terminal summary: one rich table, a row per trainee and task (their own attempts; the
    ones not counted beside), and the notes under it."""
    scorer = rep.scorer_card is not None
    t = Table(title="Trainees (score: normalised %, or raw s where there is no reference; own attempts only)")
    for name in ("trainee", "task", "tries", "not counted", "passed", "best", "latest", "time / prof.",
                 "proficiency (FLS)"):
        t.add_column(name, no_wrap=True, justify="left" if name in ("trainee", "task") else "right")
    if scorer:
        t.add_column("scorer (latest)")
    for g in rep.groups:
        a = g.latest
        pt = pass_text(a)
        style = {"pass": "green", "fail": "red"}.get(pt, "yellow")
        unit = "" if g.ref is not None else " s"
        prof = f"{g.ref.proficiency_time_s:.1f} s" if g.ref is not None else "n/a"
        own = g.own
        row = [_term(g.trainee), _term(g.task), str(len(own)), str(len(g.attempts) - len(own)),
               f"{g.passes}/{len(own)}" if g.ref is not None else "n/a",
               fmt(shown_score(g.best)) + unit,
               f"{fmt(shown_score(a))}{unit} [{style}]{pt}[/]" + ("" if a.own else " (not counted)"),
               f"{a.ep.duration_s:.2f} / {prof}",
               g.proficiency.short() if g.proficiency is not None else "n/a"]
        t.add_row(*row, *([_term(verdict_text(a.verdict))] if scorer else []))
    notes = []
    for task in rep.tasks:
        ref = rep.refs[task]
        if ref is None:
            notes.append(f"[yellow]{_term(task)}: no expert reference[/]: {_term(rep.ref_notes.get(task, ''))}")
        elif ref.synthetic:
            notes.append(f"{_term(task)}: the reference is synthetic ({_term(ref.source)}, {ref.episodes} episodes), "
                         "not surgeons")
    if any(len(g.own) < len(g.attempts) for g in rep.groups):
        notes.append("not counted: attempts driven by the scripted expert or a policy, with learned assistance, under "
                     "a supervisor's takeover or emergency stop, or ended by the arms' stop (the page labels each)")
    if not scorer:
        notes.append(f"learned scorer: {NO_SCORER} (--scorer)")
    q = questionnaire_summary(rep.questionnaires)
    if q["sus"] is not None:
        notes.append(f"questionnaires: SUS mean {fmt(q['sus']['mean'])}, median {fmt(q['sus']['median'])}, "
                     f"n = {q['sus']['n']} ({q['sus']['band']}, Bangor et al. 2009)")
    if q["tlx"] is not None:
        notes.append(f"questionnaires: Raw NASA-TLX mean {fmt(q['tlx']['raw_tlx_mean'])}, n = {q['tlx']['n']}")
    notes += [f"[yellow]{_term(p)}[/]" for p in rep.questionnaire_problems]
    return t, notes


def print_text(rep: Report, console=None) -> None:
    if console is None:
        console = Console()
        if not console.is_terminal:  # piped or redirected: rich's 80 columns would cut the table's cells
            console = Console(width=160)
    table, notes = text_tables(rep)
    console.print(table)
    for n in notes:
        console.print(n, soft_wrap=True)


def report(roots, out: Path | None = None, text: bool = False, **kw) -> Report:
    """What `roboscope report` does: build, then print and/or write (the CLI's thin wrapper)."""
    rep = build_report(roots, **kw)
    if text:
        print_text(rep)
    if out is not None:
        write_html(rep, out)
    return rep


__all__ = [
    "NO_SCORER",
    "Attempt",
    "Group",
    "Report",
    "build_report",
    "print_text",
    "render_html",
    "report",
    "write_html",
]
