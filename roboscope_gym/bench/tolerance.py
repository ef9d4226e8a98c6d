"""Are the findings' tolerances right? Each task's scripted expert on seeds its reference never saw,
judged as a trainee's attempt is, and deliberately poor attempts, judged the same way.

- **The expert on unseen seeds** (`expert_check`): the task's scripted expert (its folder's
  ``expert.py``) on seeds disjoint from those that built the task's ``reference.json`` (its
  ``seeds``; the default ones start at 1000, the shipped references' at 7331), each episode scored
  against the shipped reference (`score_episode`: `findings.judge` and `findings.findings`, what
  the scorecard and the report show). Per task: how many runs finished, passed, had any finding,
  and per metric how many were judged "worse" than the reference, with the expert's own 10th-90th
  percentiles on the unseen seeds beside the band. The expert is the reference's own driver: a
  metric it is judged worse on is a tolerance too tight for the metric's spread over scenes, or a
  reference that is not the expert's (too few seeds, or stale).
- **Poor attempts** (`poor_check`): the same expert with Gaussian noise added to each action
  (``noise`` of the action's range [-1, 1], clipped to it), and a zero policy (the tools held
  still: nothing done). Per attempt: whether it finished, the first finding (what the card's first
  line and "work on" lead with) and the band findings on the RCM error (a 4 µm difference must not
  be a finding: `findings.TOLERANCES`).

`roboscope bench tolerance` prints both tables and writes them to ``tolerance.json`` and
``tolerance.md`` (the docs' table: docs/assessment.md, "Checked on unseen seeds").
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from roboscope_gym.assessment.findings import base_name
from roboscope_gym.assessment.scores import expert_episodes, load_reference, score_episode
from roboscope_gym.serialize import write_json
from roboscope_gym.tasks import REGISTRY

#: the first unseen seed (the shipped references use 7331-7338: `assessment.reference.DEFAULT_SEEDS`)
FIRST_SEED = 1000


@dataclass
class ExpertCheck:
    """The expert on unseen seeds at one task (see the module docstring)."""

    task: str
    reference_seeds: list[int]
    seeds: list[int]
    finished: int = 0
    passed: int = 0
    with_findings: int = 0
    metrics_judged: int = 0
    #: metric -> how many runs were judged worse than the reference
    worse: dict[str, int] = field(default_factory=dict)
    #: metric -> (the band's lo, hi; the expert's own 10th, 90th percentile on the unseen seeds), for the worse ones
    spread: dict[str, tuple[float, float, float, float]] = field(default_factory=dict)
    #: each run's findings in words, where it had any: seed -> lines
    findings: dict[int, list[str]] = field(default_factory=dict)

    @property
    def runs(self) -> int:
        return len(self.seeds)

    def worse_text(self) -> str:
        return ", ".join(f"{k} {v}/{self.runs}" for k, v in sorted(self.worse.items())) or "none"


@dataclass
class PoorCheck:
    """Poor attempts at one task: per attempt, finished or not, the first finding and the RCM band findings."""

    task: str
    attempt: str  # "noise 0.5" or "zero policy"
    seeds: list[int]
    finished: int = 0
    #: the first finding's kind and metric ("outcome:success") -> how many attempts led with it
    first: dict[str, int] = field(default_factory=dict)
    #: band findings on the RCM error: (seed, metric, value m, band hi m)
    rcm_findings: list[tuple[int, str, float, float]] = field(default_factory=list)

    @property
    def runs(self) -> int:
        return len(self.seeds)

    def first_text(self) -> str:
        return ", ".join(f"{k} {v}/{self.runs}" for k, v in sorted(self.first.items(), key=lambda x: -x[1]))


def unseen_seeds(task: str, n: int, first: int = FIRST_SEED) -> list[int]:
    """`n` seeds from `first` on that the task's shipped reference was not built from."""
    used = set(load_reference(task).seeds)
    out: list[int] = []
    s = int(first)
    while len(out) < n:
        if s not in used:
            out.append(s)
        s += 1
    return out


def expert_check(task: str, seeds: Sequence[int]) -> ExpertCheck:
    """The task's scripted expert on `seeds` (none of its reference's: a ValueError names them),
    judged against its shipped reference."""
    ref = load_reference(task)
    clash = sorted(set(ref.seeds) & {int(s) for s in seeds})
    if clash:
        raise ValueError(f"seeds {clash} built {task}'s reference: give seeds it never saw (e.g. from {FIRST_SEED})")
    out = ExpertCheck(task=task, reference_seeds=list(ref.seeds), seeds=[int(s) for s in seeds])
    values: dict[str, list[float]] = {}
    bands: dict[str, tuple[float, float]] = {}
    for seed, ep in zip(out.seeds, expert_episodes(task, out.seeds), strict=True):
        s = score_episode(ep, ref)
        out.finished += bool(ep.success)
        out.passed += bool(s.passed)
        out.metrics_judged = max(out.metrics_judged, len(s.against_band))
        if s.findings:
            out.with_findings += 1
            out.findings[seed] = [f.line() for f in s.findings]
        for name, (v, lo, hi, ver) in s.against_band.items():
            values.setdefault(name, []).append(v)
            bands[name] = (lo, hi)
            if ver == "worse":
                out.worse[name] = out.worse.get(name, 0) + 1
    for name in out.worse:
        p10, p90 = (float(x) for x in np.percentile(values[name], [10, 90]))
        out.spread[name] = (*bands[name], p10, p90)
    return out


def poor_check(task: str, seeds: Sequence[int], noise: float | None) -> PoorCheck:
    """The expert with Gaussian action noise of `noise` (None: a zero policy) on `seeds`."""
    ref = load_reference(task)
    rng = np.random.default_rng(0)
    if noise is None:
        def perturb(a: np.ndarray) -> np.ndarray:
            return np.zeros_like(a)
    else:
        def perturb(a: np.ndarray) -> np.ndarray:
            return np.clip(a + rng.normal(0.0, noise, a.shape), -1.0, 1.0)
    out = PoorCheck(task=task, attempt="zero policy" if noise is None else f"noise {noise:g}",
                    seeds=[int(s) for s in seeds])
    first: Counter[str] = Counter()
    for seed, ep in zip(out.seeds, expert_episodes(task, out.seeds, perturb=perturb), strict=True):
        s = score_episode(ep, ref)
        out.finished += bool(ep.success)
        first[f"{s.findings[0].kind}:{base_name(s.findings[0].metric)}" if s.findings else "none"] += 1
        for f in s.findings:
            if f.kind == "band" and base_name(f.metric).startswith("rcm_error"):
                v, _, hi, _ = s.against_band[f.metric]
                out.rcm_findings.append((seed, f.metric, v, hi))
    out.first = dict(first)
    return out


def markdown(experts: Sequence[ExpertCheck], poor: Sequence[PoorCheck]) -> str:
    """The two tables as Markdown (the docs' table)."""
    lines = ["| task | reference seeds | unseen seeds | finished | passed | with a finding | metrics judged worse |",
             "|---|---|---|---|---|---|---|"]
    for e in experts:
        lines.append(f"| {e.task} | {min(e.reference_seeds)}-{max(e.reference_seeds)} | {e.seeds[0]}-{e.seeds[-1]} "
                     f"| {e.finished}/{e.runs} | {e.passed}/{e.runs} | {e.with_findings}/{e.runs} | {e.worse_text()} |")
    spread = [(e.task, k, v) for e in experts for k, v in sorted(e.spread.items())]
    if spread:
        lines += ["", "| task | metric judged worse | band | the expert's 10th-90th percentile on the unseen seeds |",
                  "|---|---|---|---|"]
        lines += [f"| {t} | {k} | {lo:.4g} to {hi:.4g} | {p10:.4g} to {p90:.4g} |"
                  for t, k, (lo, hi, p10, p90) in spread]
    lines += ["", "| task | poor attempt | finished | first finding | RCM band findings |", "|---|---|---|---|---|"]
    for p in poor:
        rcm = ", ".join(f"{m} {1e3 * v:.2f} mm (band to {1e3 * hi:.2f})" for _, m, v, hi in p.rcm_findings[:2])
        more = f" and {len(p.rcm_findings) - 2} more" if len(p.rcm_findings) > 2 else ""
        lines.append(f"| {p.task} | {p.attempt} | {p.finished}/{p.runs} | {p.first_text()} | {rcm + more or 'none'} |")
    return "\n".join(lines) + "\n"


def run(out_dir: Path | None, tasks: Sequence[str] | None = None, n: int = 20, poor_n: int = 3,
        noise: float = 0.5, console: Console | None = None) -> tuple[list[ExpertCheck], list[PoorCheck]]:
    """Both checks on `tasks` (default: every task with a shipped reference and a scripted expert):
    `n` unseen seeds for the expert, `poor_n` for each poor attempt."""
    console = console or Console()
    names = list(tasks) if tasks else [k for k, s in REGISTRY.items() if s.expert is not None and s.reference]
    experts, poor = [], []
    with console.status("the expert on unseen seeds") as status:
        for task in names:
            seeds = unseen_seeds(task, n)
            status.update(f"{task}: the expert on seeds {seeds[0]}-{seeds[-1]}")
            experts.append(expert_check(task, seeds))
            for level in (noise, None):
                status.update(f"{task}: {'a zero policy' if level is None else f'the expert with noise {level:g}'}")
                poor.append(poor_check(task, unseen_seeds(task, poor_n), level))
    t = Table(title="The scripted expert on seeds its reference never saw, judged by the findings")
    for c in ("task", "unseen seeds", "finished", "passed", "with a finding", "metrics judged worse"):
        t.add_column(c)
    for e in experts:
        t.add_row(e.task, f"{e.seeds[0]}-{e.seeds[-1]}", f"{e.finished}/{e.runs}", f"{e.passed}/{e.runs}",
                  f"{e.with_findings}/{e.runs}", e.worse_text())
    console.print(t)
    for e in experts:
        for k, (lo, hi, p10, p90) in sorted(e.spread.items()):
            console.print(f"  {e.task} {k}: band {lo:.4g} to {hi:.4g}, the expert's 10th-90th percentile {p10:.4g} "
                          f"to {p90:.4g}")
    t = Table(title="Poor attempts: what the findings put first")
    for c in ("task", "attempt", "finished", "first finding", "RCM band findings"):
        t.add_column(c)
    for p in poor:
        t.add_row(p.task, p.attempt, f"{p.finished}/{p.runs}", p.first_text(), str(len(p.rcm_findings)))
    console.print(t)
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        write_json(out_dir / "tolerance.json", {"expert": [asdict(e) for e in experts],
                                                "poor": [asdict(p) for p in poor],
                                                "unseen_seeds": n, "poor_seeds": poor_n, "noise": noise})
        (out_dir / "tolerance.md").write_text(markdown(experts, poor))
        console.print(f"wrote {out_dir / 'tolerance.json'} and {out_dir / 'tolerance.md'}")
    return experts, poor
