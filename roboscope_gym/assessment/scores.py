"""Task scores: FLS-style (cut-off minus time minus penalties), MISTELS-style normalisation against
an expert reference, and pass / fail against a proficiency target.

- **Raw score** (s) = cut-off − completion time − penalties; 0 when the task was not finished
  (success false, or the cut-off reached) — both as FLS scores a task (docs/fls.md).
- **Normalised score** = raw / the expert reference's raw score × 100 (MISTELS: each task's score
  is divided by a reference's so that every task counts equally); 100 = the reference's median.
- **Penalties** (s): FLS names the errors (a drop outside the view for the peg transfer, deviation
  from the line for the pattern cut) but not, in what we read, seconds for each; the seconds are
  ours, chosen so that an error costs about what it costs a trainee to redo it, and stated in
  docs/assessment.md: the generic ones below (`PENALTIES`: RCM warnings, force over 5 N, safety
  stops), each task's own in its spec (`TaskSpec.penalties`, `extra_penalties`).
- **Proficiency**: FLS's hand times (48 s for the peg transfer) are for hands; this trainer's tools
  are speed-limited (a task's own lower bound on its time, where it states one, is in its folder), so the
  robot trainer's target is derived from the expert reference: `PROFICIENCY_MARGIN` × the
  reference's median time, with no error that FLS counts (`proficiency`). FLS's own hand
  figures are shown beside it, for context only.

The reference (`Reference`) comes from recordings of experts: by default the scripted experts'
(each task folder's `reference.json`, made by `roboscope score reference`), or any dataset of expert
recordings (`reference_from_episodes`, the report's ``--reference`` option).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from roboscope_gym.assessment.episode import AssessmentError, Episode, LiveEpisode
from roboscope_gym.assessment.findings import TIME_MARGIN, Finding, findings, judge, outcome_of
from roboscope_gym.assessment.metrics import describe, episode_metrics, warning_events
from roboscope_gym.envs.base import RoboScopeEnv
from roboscope_gym.tasks import make_expert, resolve_task_name, task_class, task_spec
from roboscope_gym.tasks.spec import Outcome, load

#: the robot trainer's proficiency time is this times the expert reference's median time, 1.25 (ours:
#: the scripted expert knows every pose exactly and drives at the speed limit, without the
#: trainee's perception and reaction; 25 % leeway, as a first figure to be replaced by one
#: measured on expert surgeons on the real trainer)
PROFICIENCY_MARGIN = 1.0 + TIME_MARGIN

#: penalty seconds per unit of the generic metrics (ours; docs/assessment.md); a task's own are in
#: its spec (`TaskSpec.penalties`)
PENALTIES: dict[str, float] = {
    "rcm_warnings": 10.0,  # per RCM warning (shaft 0.5 mm off its pivot, measured)
    "force_over_s": 10.0,  # per second of tool force over 5 N (port or tissue)
    "safety_stops": 30.0,  # per safety stop
}
#: the generic error that fails a proficiency attempt whatever the time; a task adds its own
#: (`TaskSpec.fail_on`: FLS's drop outside the view)
FAIL_ON = ("safety_stops",)


def fail_on(task: str) -> tuple[str, ...]:
    """The errors that fail a proficiency attempt at `task`: the task's own, then the generic."""
    return (*task_spec(task).fail_on, *FAIL_ON)


def fls_hand(task: str) -> tuple[float, float] | None:
    """FLS's (cut-off s, proficiency s) by hand for `task`, for context (docs/fls.md), or None."""
    return task_spec(task).fls_hand


@dataclass
class Reference:
    """The expert yardstick of one task: the reference episodes' median time and raw score, and
    each metric's median and spread (the 10th to 90th percentile of the reference episodes; the band an
    attempt is judged against widens it by the metric's tolerance: `findings.judged_band`)."""

    task: str
    source: str  # "scripted experts" or the dataset(s) it was computed from
    episodes: int
    time_s: float  # median completion time of the reference episodes
    raw_score: float  # median raw score
    bands: dict[str, tuple[float, float]] = field(default_factory=dict)
    medians: dict[str, float] = field(default_factory=dict)
    seeds: list[int] = field(default_factory=list)
    synthetic: bool = False  # a reference of scripted experts (or synthetic trainees), not of people
    task_kwargs: dict | None = None  # the task's options of its episodes (None: the defaults)

    @property
    def proficiency_time_s(self) -> float:
        return PROFICIENCY_MARGIN * self.time_s

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=1, allow_nan=True)

    @classmethod
    def from_json(cls, text: str) -> Reference:
        d = json.loads(text)
        d["bands"] = {k: tuple(v) for k, v in d.get("bands", {}).items()}
        return cls(**d)


def cutoff_of(task: str) -> float:
    return float(task_class(task).cutoff_time)


def penalties(task: str, m: dict[str, float], ep: Episode | None = None) -> dict[str, float]:
    """The penalty seconds of an episode's metrics `m` (`episode_metrics`), by cause: the task's
    own (its spec's counts times seconds, then safety stops, then its `extra_penalties` hook on the
    episode's task metrics), the RCM warnings and the time over the force threshold."""
    spec = task_spec(task)
    p = {}
    for name, seconds in spec.penalties.items():
        if m.get(name):
            p[name] = seconds * m[name]
    if m.get("safety_stops"):
        p["safety_stops"] = PENALTIES["safety_stops"] * m["safety_stops"]
    if spec.extra_penalties is not None and ep is not None:
        p.update(load(spec.extra_penalties)(dict(m), dict(ep.task_metrics)))
    rcm = warning_events(ep, ("rcm_measured",)) if ep is not None else 0
    if rcm:
        p["rcm_warnings"] = PENALTIES["rcm_warnings"] * rcm
    over = sum(m.get(f"{f}.{t}", 0.0) for f in ("force_port_over_s", "force_tissue_over_s") for t in ("left", "right"))
    if over:
        p["force_over_s"] = PENALTIES["force_over_s"] * over
    return p


def raw_score(ep: Episode, m: dict[str, float] | None = None) -> tuple[float, dict[str, float]]:
    """(raw score s, penalties by cause): cut-off − time − penalties, floored at 0; 0 when the
    task was not finished."""
    m = m if m is not None else episode_metrics(ep)
    pen = penalties(ep.task, m, ep)
    cutoff = cutoff_of(ep.task)
    if not ep.success or ep.duration_s >= cutoff:
        return 0.0, pen
    return max(0.0, cutoff - ep.duration_s - sum(pen.values())), pen


@dataclass
class Score:
    """One episode's score against a reference."""

    task: str
    trainee: str
    episode: str  # dataset#index
    success: bool
    time_s: float
    cutoff_s: float
    raw: float  # s
    normalised: float  # % of the reference's raw score
    penalties: dict[str, float]
    proficiency_time_s: float
    passed: bool  # finished within the proficiency time with no failing error
    failing_errors: list[str]
    fls_hand: tuple[float, float] | None  # FLS's (cut-off, proficiency) by hand, for context
    #: metric -> (value, judged band lo, hi, verdict: "in" / "better" / "worse" / "unfinished" / "n/a"):
    #: the reference's median with its tolerance (`findings.judged_band`)
    against_band: dict[str, tuple[float, float, float, str]]
    metrics: dict[str, float]
    recorded_at: str | None = None
    synthetic_reference: bool = False
    #: the task's own result ("targets 1 of 4") and the shortfalls in words, ranked (`findings`)
    outcome: Outcome | None = None
    findings: list[Finding] = field(default_factory=list)


def band_verdict(name: str, value: float, band: tuple[float, float]) -> str:
    """"in" the band, or outside it on the "better" or the "worse" side (NaN: "n/a"): the side
    alone; what an attempt's metric is judged by is `findings.verdict` (with the tolerance and
    whether the task was finished)."""
    lo, hi = band
    if not (math.isfinite(value) and math.isfinite(lo) and math.isfinite(hi)):
        return "n/a"
    if lo <= value <= hi:
        return "in"
    low_good = describe(name).lower_is_better
    return "better" if (value < lo) == low_good else "worse"


def score_episode(ep: Episode, ref: Reference, m: dict[str, float] | None = None) -> Score:
    if ref.task != ep.task:
        raise AssessmentError(f"the reference is for {ref.task}; episode {ep.key} is a {ep.task} episode")
    if (ep.task_kwargs or {}) != (ref.task_kwargs or {}):
        raise AssessmentError(
            f"episode {ep.key} was recorded with the task options {ep.task_kwargs or 'the defaults'}, the {ep.task} "
            f"reference with {ref.task_kwargs or 'the defaults'}: their times do not compare. Make a reference with "
            f"the episode's options (`roboscope score reference --task {ep.task} --task-kwargs '...' --out ref.json`) "
            "and give it with --reference")
    m = m if m is not None else episode_metrics(ep)
    raw, pen = raw_score(ep, m)
    norm = 100.0 * raw / ref.raw_score if ref.raw_score > 0 else float("nan")
    failing = [e for e in fail_on(ep.task) if m.get(e)]
    passed = bool(ep.success and ep.duration_s <= ref.proficiency_time_s and not failing)
    # each metric against the reference's median and its tolerance; an unfinished attempt is not
    # better on what grows with the work done (a short path of one that barely moved)
    bands = judge(m, ref, ep.task, finished=ep.success)
    outcome = outcome_of(ep.task, ep.task_metrics, ep.task_kwargs, ep.success)
    found = findings(ep.task, m, bands, ref, success=ep.success, end_reason=ep.end_reason, time_s=ep.duration_s,
                     penalties=pen, failing_errors=failing, outcome=outcome)
    return Score(task=ep.task, trainee=ep.trainee, episode=ep.key, success=ep.success, time_s=ep.duration_s,
                 cutoff_s=cutoff_of(ep.task), raw=raw, normalised=norm, penalties=pen,
                 proficiency_time_s=ref.proficiency_time_s, passed=passed, failing_errors=failing,
                 fls_hand=fls_hand(ep.task), against_band=bands, metrics=m, recorded_at=ep.recorded_at,
                 synthetic_reference=ref.synthetic, outcome=outcome, findings=found)


def reference_from_episodes(episodes: list[Episode], source: str, synthetic: bool = False) -> Reference:
    """The reference of expert `episodes` (one task): medians over the successful ones, bands
    from their 10th to 90th percentiles. Refuses episodes of several tasks, or none successful."""
    tasks = {e.task for e in episodes}
    if len(tasks) != 1:
        raise AssessmentError(f"a reference is of one task; these episodes are of {sorted(tasks)}")
    options = {json.dumps(e.task_kwargs or {}, sort_keys=True) for e in episodes}
    if len(options) != 1:
        raise AssessmentError(f"a reference is of one set of task options; these episodes have {sorted(options)}")
    ok = [e for e in episodes if e.success]
    if not ok:
        raise AssessmentError(f"none of the {len(episodes)} reference episode(s) of {source} succeeded: an expert "
                              "reference needs successful episodes")
    ms = [episode_metrics(e) for e in ok]
    raws = [raw_score(e, m)[0] for e, m in zip(ok, ms, strict=True)]
    names = sorted({k for m in ms for k in m} - {"success", "completion_time_s"})
    bands, medians = {}, {}
    for k in names:
        vals = np.array([m.get(k, np.nan) for m in ms], float)
        vals = vals[np.isfinite(vals)]
        if len(vals):
            lo, hi = np.percentile(vals, [10, 90])
            bands[k] = (float(lo), float(hi))
            medians[k] = float(np.median(vals))
    times = np.array([e.duration_s for e in ok])
    lo, hi = np.percentile(times, [10, 90])
    bands["completion_time_s"] = (float(lo), float(hi))
    return Reference(task=ok[0].task, source=source, episodes=len(ok), time_s=float(np.median(times)),
                     raw_score=float(np.median(raws)), bands=bands, medians=medians,
                     seeds=[int(e.seed) for e in ok if e.seed is not None], synthetic=synthetic,
                     task_kwargs=ok[0].task_kwargs or None)


def shipped_reference_path(task: str) -> Path:
    """Where `task`'s scripted-expert reference ships (`TaskSpec.reference`, beside its module):
    what `load_reference` reads and `roboscope score reference` writes by default."""
    p = task_spec(task).reference_path
    if p is None:
        raise AssessmentError(f"task {task} ships no expert reference (its spec's reference is None): give a file "
                              "to write it to (--out)")
    return p


def load_reference(task: str, path: Path | None = None) -> Reference:
    """The reference of `task`: from `path` (a JSON written by `roboscope score reference`), or
    the scripted experts' that ships with the task (`TaskSpec.reference`, beside its module)."""
    task = resolve_task_name(task)
    p = Path(path) if path is not None else task_spec(task).reference_path
    if p is None:
        raise AssessmentError(f"no expert reference ships with {task}; make one with `roboscope score reference "
                              f"--task {task} --out ref.json` (scripted experts) or from expert recordings, and give "
                              "it with --reference")
    if not p.is_file():
        raise AssessmentError(f"no expert reference for {task} at {p}; make one with "
                              f"`roboscope score reference --task {task}` (scripted experts) or from expert recordings "
                              "(`--reference DATASET`)")
    ref = Reference.from_json(p.read_text())
    if ref.task != task:
        raise AssessmentError(f"{p} is the reference of {ref.task}, not {task}")
    return ref


def expert_episodes(task: str, seeds, progress=None, task_kwargs: dict | None = None,
                    perturb: Callable[[np.ndarray], np.ndarray] | None = None) -> list[Episode]:
    """Run the task's scripted expert for each seed (state only, no camera) and keep each
    episode's measurements, as a recording of it would hold them. `perturb` changes each of the
    expert's actions before it is stepped (a deliberately poor attempt: `bench.tolerance`)."""
    env = RoboScopeEnv(task, obs_type="state", task_kwargs=task_kwargs)
    expert = make_expert(env.task_name)
    out = []
    for seed in seeds:
        env.reset(seed=int(seed))
        expert.reset(env.view, env.task)
        live = LiveEpisode(env, trainee="scripted-expert", seed=int(seed), task_kwargs=task_kwargs)
        for _ in range(env.max_episode_steps):
            a = expert(env.view, env.task, None)
            if perturb is not None:
                a = np.asarray(perturb(np.asarray(a, np.float32)), np.float32)
            _, _, term, trunc, info = env.step(a)
            live.add(a, info)
            if term or trunc:
                break
        ep = live.episode("done" if term else ("safety_stop" if trunc else "time"))
        ep.device = "expert"
        out.append(ep)
        if progress is not None:
            progress(ep)
    env.close()
    return out
