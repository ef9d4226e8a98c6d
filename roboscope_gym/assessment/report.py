"""The instructor's report: one self-contained HTML page (or a terminal summary) of recorded
episodes, per trainee and task: scores and pass / fail, each metric against the expert band, the
tools' paths, RCM error and forces, safety and task events of the latest attempt, progress across
attempts and days, the learned scorer's verdict, and a class view comparing trainees.

`build_report` reads and scores everything first (an `AssessmentError` names what is wrong, before
anything is written); `write_html` then writes the page through a temporary file in the same
folder, renamed at the end, so a failed run leaves an existing report untouched. The page embeds
plotly.js itself and makes no network request: it opens offline. docs/report.md says what each part
of the page shows.
"""

from __future__ import annotations

import html
import json
import math
import os
import re
import tempfile
from collections import defaultdict
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from roboscope_gym.assessment.episode import TOOLS, AssessmentError, Episode, load_many
from roboscope_gym.assessment.metrics import FORCE_THRESHOLD_N, describe, episode_metrics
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
from roboscope_gym.dataset.durability import read_notes
from roboscope_gym.tasks import resolve_task_name, task_spec
from roboscope_gym.tasks.spec import AttemptFacts, ReportSection, load

# plotly (the report's figures) and pyarrow are imported inside the functions that use them, and the
# learned scorer (torch) only when one is given: importing this module stays light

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

    @property
    def normalised(self) -> float:
        return self.score.normalised if self.score is not None else float("nan")

    @property
    def passed(self) -> bool | None:
        return self.score.passed if self.score is not None else None

    @property
    def day(self) -> str:
        return (self.ep.recorded_at or "")[:10] or "undated"


@dataclass
class Group:
    """Every attempt of one trainee at one task."""

    trainee: str
    task: str
    attempts: list[Attempt]
    ref: Reference | None
    ref_note: str = ""  # why there is no reference

    @property
    def slug(self) -> str:
        return _slug(f"{self.trainee}--{self.task}")

    @property
    def best(self) -> Attempt:
        return max(self.attempts, key=lambda a: (_num(a.normalised), a.raw, -a.ep.duration_s))

    @property
    def latest(self) -> Attempt:
        return self.attempts[-1]

    @property
    def passes(self) -> int:
        return sum(1 for a in self.attempts if a.passed)


@dataclass
class Report:
    groups: list[Group]
    refs: dict[str, Reference | None]
    ref_notes: dict[str, str]
    sources: list[str]
    scorer_card: dict | None = None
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
    import pyarrow as pa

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
        from roboscope_gym.assessment.scorer import load_scorer
    except ImportError:
        raise AssessmentError("--scorer: this version of roboscope-gym has no learned scorer "
                              "(roboscope_gym.assessment.scorer); leave --scorer out") from None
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
    eps = _read(unique, trainee, task)
    tasks = sorted({e.task for e in eps})
    refs, notes = _references(tasks, reference)
    verdicts = _verdicts(scorer, eps) if scorer is not None else [None] * len(eps)
    groups: dict[tuple[str, str], list[tuple[Episode, dict | None]]] = defaultdict(list)
    for e, v in zip(eps, verdicts, strict=True):
        # assisted work is scored apart from the trainee's own: its own rows, plots and progress
        groups[(f"{e.trainee} (assisted)" if e.assisted else e.trainee, e.task)].append((e, v))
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
            attempts.append(Attempt(ep=e, number=k, metrics=m, raw=raw, penalties=pen, score=s, verdict=v))
        out.append(Group(trainee=who, task=t, attempts=attempts, ref=refs[t], ref_note=notes.get(t, "")))
    card = dict(getattr(scorer, "card", None) or {}) if scorer is not None else None
    sources = sorted({e.source for e in eps})
    return Report(groups=out, refs=refs, ref_notes=notes, sources=sources, scorer_card=card)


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


def shown_score(a: Attempt) -> float:
    """The score plotted and compared: normalised where there is a reference, else raw."""
    return a.normalised if a.score is not None else a.raw


# --- figures ---------------------------------------------------------------------------------------


def _layout(fig, title: str, height: int, **kw):
    fig.update_layout(title=dict(text=title, x=0.01, font=dict(size=15)), height=height, template="plotly_white",
                      margin=dict(l=60, r=20, t=60, b=45),
                      legend=dict(orientation="h", yanchor="bottom", y=1.02, xanchor="right", x=1), **kw)
    return fig


def fig_paths(ep: Episode):
    import plotly.graph_objects as go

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
    import plotly.graph_objects as go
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
    import plotly.graph_objects as go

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
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    fig = make_subplots(specs=[[{"secondary_y": True}]])
    n = [a.number for a in g.attempts]
    hover = [f"attempt {a.number}, {a.ep.recorded_at or 'undated'}<br>{a.ep.key}: {pass_text(a)}" for a in g.attempts]
    fig.add_trace(go.Scatter(x=n, y=[shown_score(a) for a in g.attempts], mode="lines+markers", name=score_label(g),
                             line=dict(color="#1f77b4"), text=hover,
                             marker=dict(size=10, symbol=["circle" if a.passed else "x" for a in g.attempts]),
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
    _layout(fig, f"Progress of {g.trainee} at {g.task}: score and time per attempt (o pass, x fail)", 380)
    return fig


def fig_class(task: str, groups: list[Group]):
    import plotly.graph_objects as go

    names = [g.trainee for g in groups]
    fig = go.Figure()
    fig.add_trace(go.Bar(x=names, y=[shown_score(g.best) for g in groups], name="best", marker_color="#1f77b4",
                         text=[fmt(shown_score(g.best)) for g in groups], textposition="outside"))
    fig.add_trace(go.Bar(x=names, y=[shown_score(g.latest) for g in groups], name="latest", marker_color="#74c0fc",
                         text=[fmt(shown_score(g.latest)) for g in groups], textposition="outside"))
    every = [(g.trainee, a) for g in groups for a in g.attempts]
    fig.add_trace(go.Scatter(x=[w for w, _ in every], y=[shown_score(a) for _, a in every], mode="markers",
                             name="every attempt (o pass, x fail)", text=[a.ep.key for _, a in every],
                             marker=dict(color="#343a40", size=9,
                                         symbol=["circle" if a.passed else "x" for _, a in every]),
                             hovertemplate="%{text}: %{y:.1f}<extra></extra>"))
    if groups and groups[0].ref is not None:
        fig.add_hline(y=100, line=dict(dash="dot", color="#888"), annotation_text="expert reference = 100",
                      annotation_position="top left")
    fig.update_layout(barmode="group")
    fig.update_yaxes(title_text=score_label(groups[0]), rangemode="tozero")
    _layout(fig, f"{task}: each trainee's best and latest score, and every attempt", 400)
    return fig


# --- the page --------------------------------------------------------------------------------------

CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',Roboto,'DejaVu Sans',sans-serif;margin:0;color:#212529;
     background:#f8f9fa;font-size:15px;line-height:1.45}
main{max-width:1240px;margin:0 auto;padding:18px 20px 60px}
h1{font-size:26px;margin:8px 0 4px}
h2{font-size:21px;margin:34px 0 8px;border-bottom:2px solid #dee2e6;padding-bottom:4px}
h3{font-size:17px;margin:22px 0 6px} .muted{color:#6c757d;font-size:13px}
section.group{background:#fff;border:1px solid #dee2e6;border-radius:8px;padding:6px 18px 16px;margin:22px 0}
table{border-collapse:collapse;margin:6px 0 10px;background:#fff;font-size:14px}
th,td{border:1px solid #dee2e6;padding:3px 8px;text-align:left;vertical-align:top}
table.bands{font-size:13px;width:100%} table.bands td.what{font-size:12px}
table.bands td:nth-child(6){white-space:nowrap}
th{background:#f1f3f5} td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
.note{background:#fff3bf;border-left:4px solid #fab005;padding:6px 10px;margin:8px 0;font-size:14px}
.warnnote{background:#ffe3e3;border-left:4px solid #fa5252;padding:6px 10px;margin:8px 0;font-size:14px}
.pass{color:#2b8a3e;font-weight:600} .fail{color:#c92a2a;font-weight:600}
.v-in{color:#495057} .v-not-finished{color:#c92a2a}
.v-better{color:#1971c2;font-weight:600} .v-worse{color:#c92a2a;font-weight:600}
.plot{background:#fff;border:1px solid #e9ecef;border-radius:6px;margin:10px 0}
details summary{cursor:pointer;margin:6px 0;font-weight:600} code{font-size:13px}
nav a{margin-right:12px} .what{color:#6c757d;font-size:12px}
"""


def _e(x) -> str:
    return html.escape(str(x), quote=True)


def _plot(fig, div_id: str, kind: str, **data) -> str:
    attrs = " ".join(f'data-{k}="{_e(v)}"' for k, v in data.items())
    body = fig.to_html(full_html=False, include_plotlyjs=False, div_id=div_id,
                       config={"displaylogo": False, "responsive": True})
    return f'<div class="plot" data-plot="{kind}" {attrs}>{body}</div>'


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
           f'{ref.time_s:.2f} s, median raw score {ref.raw_score:.1f} s.</p>')
    if ref.synthetic and short:
        out += (f'<p class="note" data-synthetic="{_e(task)}"><b>Synthetic reference</b> ({_e(ref.source)}): software, '
                'not surgeons (see the note at the top).</p>')
    elif ref.synthetic:
        out += (f'<p class="note" data-synthetic="{_e(task)}"><b>Synthetic reference:</b> the expert yardstick of '
                f'{_e(task)} ({_e(ref.source)}) is software, not surgeons: scripted experts know every pose exactly '
                'and '
                'drive at the speed limit. Read the bands and the proficiency time as this trainer\'s first figures, '
                'to be replaced by ones measured on expert surgeons.</p>')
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
    return (f'<p data-proficiency="{_e(g.ref.proficiency_time_s if g.ref else "")}"><b>Pass / fail</b>: {rob}; '
            f'task cut-off {cutoff_of(g.task):.0f} s. <span class="muted">{_e(fls)}.</span></p>')


def _scores_table(g: Group) -> str:
    causes = sorted({c for a in g.attempts for c in a.penalties})
    words = {**CAUSE_WORDS, **task_spec(g.task).penalty_words}
    head = ["#", "episode", "recorded (UTC)", "finished", "time (s)", "raw (s)", "normalised (%)",
            *[f"penalty: {words.get(c, c)} (s)" for c in causes], "pass / fail", "learned scorer"]
    rows = []
    # the instructors' notes on each attempt (`durability.read_notes`), a line under its row
    notes = {src: read_notes(Path(src)) for src in {a.ep.source for a in g.attempts} if src != "live"}
    for a in g.attempts:
        key = a.ep.key
        cells = [_cell(str(a.number), "num"), _cell(key), _cell((a.ep.recorded_at or "undated").replace("T", " ")[:19]),
                 _cell("yes" if a.ep.success else f"no ({a.ep.end_reason})"),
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
        rows.append(f'<tr data-episode="{_e(key)}">' + "".join(cells) + "</tr>")
        for n in notes.get(a.ep.source, {}).get(a.ep.index, []):
            when = str(n.get("written_at", "")).replace("T", " ")[:16]
            rows.append(f'<tr class="note" data-note-for="{_e(key)}"><td></td><td colspan="{len(head) - 1}">'
                        f'<b>note</b> ({_e(n.get("by", "?"))}, {_e(when)}): {_e(n["text"])}</td></tr>')
    return (f'<table class="scores" id="scores-{g.slug}"><tr>' + "".join(f"<th>{_e(h)}</th>" for h in head) + "</tr>"
            + "".join(rows) + "</table>")


def _bands_table(g: Group, a: Attempt) -> str:
    if a.score is None:
        return '<p class="muted">No metric bands: no reference for this task.</p>'
    rows = []
    items = sorted(a.score.against_band.items(), key=lambda kv: (VERDICT_ORDER.get(kv[1][3], 9), kv[0]))
    for name, (value, lo, hi, verdict) in items:
        if name == "completion_time_s" and not a.ep.success:
            verdict = "not finished"  # a shorter time than the experts' is no better when the task was not done
        unit, k = display_unit(name)
        d = describe(name)
        rows.append(f'<tr data-metric="{_e(name)}" title="{_e(d.what)} (source: {_e(d.source)})">'
                    f'<td><code>{_e(name)}</code></td>'
                    + _cell(fmt_metric(value * k), "num value", fmt_metric(value * k))
                    + _cell(f"{fmt_metric(lo * k)} – {fmt_metric(hi * k)}", "num band")
                    + _cell(verdict, f"v-{verdict.replace('/', '').replace(' ', '-')}") + _cell(unit)
                    + _cell(("lower" if d.lower_is_better else "higher") + " is better", "what")
                    + f'<td class="what">{_e(d.what)}</td></tr>')
    return (f'<table class="bands" id="bands-{g.slug}-{a.number}"><tr><th>metric</th><th>value</th>'
            '<th>expert band (10th–90th pct.)</th><th>verdict</th><th>unit</th><th>direction</th><th>meaning</th></tr>'
            + "".join(rows) + "</table>")


def _days_table(g: Group) -> str:
    days: dict[str, list[Attempt]] = defaultdict(list)
    for a in g.attempts:
        days[a.day].append(a)
    rows = "".join(
        f'<tr data-day="{_e(d)}"><td>{_e(d)}</td><td class="num">{len(x)}</td>'
        f'<td class="num">{fmt(max((shown_score(a) for a in x), key=_num))}</td>'
        f'<td class="num">{fmt(float(np.mean([a.ep.duration_s for a in x])), 2)}</td>'
        f'<td class="num">{sum(1 for a in x if a.passed)}</td></tr>' for d, x in days.items())
    return (f'<table class="days" id="days-{g.slug}"><tr><th>day</th><th>attempts</th><th>best {_e(score_label(g))}'
            '</th><th>mean time (s)</th><th>passes</th></tr>' + rows + "</table>")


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


def _group_html(g: Group) -> str:
    a = g.latest
    parts = [f'<section class="group" id="group-{g.slug}" data-trainee="{_e(g.trainee)}" data-task="{_e(g.task)}">',
             f"<h2>{_e(g.trainee)} · {_e(g.task)}</h2>",
             (f'<p>{len(g.attempts)} attempt(s); best {_e(score_label(g))} <b>{fmt(shown_score(g.best))}</b> '
              f'(attempt {g.best.number}), latest <b>{fmt(shown_score(a))}</b>; passed {g.passes} of '
              f'{len(g.attempts)}.</p>'),
             _reference_html(g.task, g.ref, g.ref_note, short=True), _proficiency_html(g),
             "<h3>Scores per attempt</h3>", _scores_table(g),
             "<h3>Progress across sessions and days</h3>",
             _plot(fig_progress(g), f"plot-progress-{g.slug}", "progress", trainee=g.trainee, task=g.task),
             _days_table(g), _task_section_html(g),
             f"<h3>Latest attempt in detail: {_e(a.ep.key)} (attempt {a.number})</h3>",
             "<h3>Metrics against the expert band</h3>", _bands_table(g, a)]
    for other in g.attempts[:-1][::-1]:
        parts.append(f"<details><summary>metrics of attempt {other.number} ({_e(other.ep.key)})</summary>"
                     f"{_bands_table(g, other)}</details>")
    parts += [_plot(fig_paths(a.ep), f"plot-paths-{g.slug}", "paths", episode=a.ep.key),
              _plot(fig_signals(a.ep), f"plot-signals-{g.slug}", "signals", episode=a.ep.key),
              _plot(fig_timeline(a.ep), f"plot-timeline-{g.slug}", "timeline", episode=a.ep.key,
                    events=len(timeline_rows(a.ep))),
              "</section>"]
    return "\n".join(parts)


def _class_html(rep: Report) -> str:
    parts = ['<h2 id="class">Class view</h2>']
    for task in rep.tasks:
        gs = [g for g in rep.groups if g.task == task]
        rows = "".join(
            f'<tr data-trainee="{_e(g.trainee)}" data-task="{_e(task)}"><td><a href="#group-{g.slug}">{_e(g.trainee)}'
            f'</a></td>' + _cell(str(len(g.attempts)), "num attempts", len(g.attempts))
            + _cell(str(g.passes), "num passes", g.passes)
            + _cell(fmt(shown_score(g.best)), "num best", fmt(shown_score(g.best)))
            + _cell(fmt(shown_score(g.latest)), "num latest", fmt(shown_score(g.latest)))
            + _cell(fmt(g.best.ep.duration_s, 2), "num") + _cell(verdict_text(g.latest.verdict), "scorer") + "</tr>"
            for g in gs)
        parts += [f"<h3>{_e(task)}</h3>",
                  f'<table class="class" id="class-{_slug(task)}"><tr><th>trainee</th><th>attempts</th><th>passes</th>'
                  f'<th>best {_e(score_label(gs[0]))}</th><th>latest</th><th>time of the best (s)</th>'
                  '<th>learned scorer (latest)</th></tr>' + rows + "</table>",
                  _plot(fig_class(task, gs), f"plot-class-{_slug(task)}", "class", task=task)]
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
    """The whole page: plotly.js inline once (what ``include_plotlyjs=True`` embeds), then every figure."""
    import plotly.offline as po

    nav = " ".join(f'<a href="#group-{g.slug}">{_e(g.trainee)} · {_e(g.task)}</a>' for g in rep.groups)
    notes = "".join(_reference_html(t, rep.refs[t], rep.ref_notes.get(t, "")) for t in rep.tasks)
    body = "\n".join([
        "<h1>Trainee report</h1>",
        (f'<p class="muted">Made {_e(rep.made_at)} from {", ".join(_e(Path(s).name) for s in rep.sources)} · '
         f'{sum(len(g.attempts) for g in rep.groups)} episodes, {len({g.trainee for g in rep.groups})} trainee(s), '
         f'{len(rep.tasks)} task(s).</p>'),
        f'<nav><a href="#class">class view</a> {nav}</nav>',
        notes, _scorer_html(rep.scorer_card),
        ('<p class="muted"><b>Raw score</b> = task cut-off − time − penalties (s; 0 when the task was not finished). '
         '<b>Normalised</b> = raw / the reference\'s median raw score × 100 (100 = the expert reference). Metric '
         'bands: '
         'the reference episodes\' 10th to 90th percentile; <i>better</i> / <i>worse</i> say which side of the band, '
         'in the metric\'s own direction.</p>'),
        _class_html(rep), *(_group_html(g) for g in rep.groups)])
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<title>roboscope report</title><style>{CSS}</style>"
            f"<script type=\"text/javascript\">window.PlotlyConfig = {{MathJaxConfig: 'local'}};</script>"
            f"<script type=\"text/javascript\">{po.get_plotlyjs()}</script></head>"
            f"<body><main>{body}</main></body></html>\n")


def write_html(rep: Report, out: Path) -> Path:
    """Write the page to `out` through a temporary file in its folder, renamed at the end: an
    existing report is replaced whole or not at all."""
    out = Path(out)
    text = render_html(rep)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp's file is the user's only; a report is for sharing
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return out


# --- the terminal ----------------------------------------------------------------------------------


def text_tables(rep: Report):
    """The terminal summary: one rich table, a row per trainee and task, and the notes under it."""
    scorer = rep.scorer_card is not None
    t = Table(title="Trainees (score: normalised %, or raw s where there is no reference)")
    for name in ("trainee", "task", "tries", "passed", "best", "latest", "time / prof."):
        t.add_column(name, no_wrap=True, justify="left" if name in ("trainee", "task") else "right")
    if scorer:
        t.add_column("scorer (latest)")
    for g in rep.groups:
        a = g.latest
        pt = pass_text(a)
        style = {"pass": "green", "fail": "red"}.get(pt, "yellow")
        unit = "" if g.ref is not None else " s"
        prof = f"{g.ref.proficiency_time_s:.1f} s" if g.ref is not None else "n/a"
        row = [g.trainee, g.task, str(len(g.attempts)), f"{g.passes}/{len(g.attempts)}" if g.ref is not None else "n/a",
               fmt(shown_score(g.best)) + unit, f"{fmt(shown_score(a))}{unit} [{style}]{pt}[/]",
               f"{a.ep.duration_s:.2f} / {prof}"]
        t.add_row(*row, *([verdict_text(a.verdict)] if scorer else []))
    notes = []
    for task in rep.tasks:
        ref = rep.refs[task]
        if ref is None:
            notes.append(f"[yellow]{task}: no expert reference[/]: {rep.ref_notes.get(task, '')}")
        elif ref.synthetic:
            notes.append(f"{task}: the reference is synthetic ({ref.source}, {ref.episodes} episodes), not surgeons")
    if not scorer:
        notes.append(f"learned scorer: {NO_SCORER} (--scorer)")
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
