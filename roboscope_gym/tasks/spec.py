"""What a task declares about itself: a `TaskSpec`, one per task folder.

A task is one folder (a package) ``<name>/``: its `Task` class, its scripted expert, the hooks
of its assessment, its expert reference (``reference.json``) and, in its ``__init__.py``, its
``SPEC``. The spec names the classes and hooks as ``"module:attribute"`` strings, so that reading
every spec (`import roboscope_gym` registers every task's Gymnasium id) stays light: a task's code
is imported when it is first used. Everything the package does with a task (the environment, the
experts, `roboscope eval`, the assessment, the scorecard, the report, the simulation's hashes,
the docs' task pages) reads it from the spec; none of them names a task.

The assessment reads what a task adds to the generic skill metrics (`assessment.metrics`):
- `events`: each task event kind the task reports (`Task.emit`) and the metric that counts it
  (a `TaskMetric`: its unit, what it measures, whether lower is better, its source);
- `penalties`: seconds per unit of a metric in the FLS-style raw score, with the words the
  report uses for each (`penalty_words`), the errors that fail a proficiency attempt whatever the
  time (`fail_on`, `fail_words`), and what to do about each (`advice`);
- `outcome` (``"module:function"``; every task of this package declares it):
  ``outcome(task_metrics, task_kwargs, success)`` -> an `Outcome`: the task's own result in its
  own words ("targets 1 of 4", "transfers 9 of 12"), how much of the task was done (0..1), and
  what success still lacked; the scorecard's first line and the report's completion column;
- `tolerances`: {metric: `Tolerance`} where the task's own reason overrides the generic tolerance
  of a metric's kind (`assessment.findings.TOLERANCES`) around the expert reference;
- hooks (``"module:function"``, each optional): `extra_penalties(metrics, task_metrics)` ->
  {cause: s} for penalties that are not a count times seconds; `scorecard_lines(metrics)` ->
  [(text, level)] for the trainee's card (level "ok", "warn" or "fail"); `report_section(attempts)`
  -> a `ReportSection` (a titled table) for the instructor's report, from each attempt's
  `AttemptFacts`.
Hooks get and return plain data: a task's folder never imports the assessment.
"""

from __future__ import annotations

import importlib
import importlib.util
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

#: a scorecard line's levels (the card's colours: white, yellow, red)
LINE_LEVELS = ("ok", "warn", "fail")
#: task kinds: "plain" -> `RoboScopeEnv`; "goal" -> `RoboScopeGoalEnv` (achieved / desired goal, for HER)
KINDS = ("plain", "goal")


@dataclass(frozen=True)
class TaskMetric:
    """A metric a task adds to the assessment: a count of one of its task events (per episode,
    both tools together)."""

    name: str
    unit: str
    what: str
    lower_is_better: bool = True
    source: str = "ours"


@dataclass(frozen=True)
class AttemptFacts:
    """What a `report_section` hook gets of one attempt: its number (1.. in recording order), when
    it was recorded, its end, the task's own final metrics (``info["metrics"]``), the episode's
    skill metrics (`assessment.metrics.episode_metrics`) and its score (None without a reference)."""

    number: int
    recorded_at: str | None
    success: bool
    end_reason: str
    task_metrics: Mapping[str, float]
    metrics: Mapping[str, float]
    normalised: float | None
    passed: bool | None


@dataclass(frozen=True)
class ReportSection:
    """A task's own section of the report: a titled table (cells are text or numbers; the report
    escapes and formats them) with a line that says what it shows."""

    title: str
    note: str
    columns: tuple[str, ...]
    rows: list[tuple[Any, ...]]


@dataclass(frozen=True)
class Outcome:
    """What an `outcome` hook says of one attempt: the task's own result in words ("targets 1 of
    4"), the fraction of the task done (0..1: the report's completion), what success still lacked
    ("" when it succeeded, or when the text says it all: "the floor force peaked at 2.6 N, over the
    2 N limit"), and the metrics the line already reports (the findings do not repeat them)."""

    text: str
    fraction: float
    missing: str = ""
    covers: tuple[str, ...] = ()

    def __post_init__(self):
        if not isinstance(self.text, str) or not self.text:
            raise ValueError(f"an Outcome's text is the result in words (e.g. 'targets 1 of 4'), got {self.text!r}")
        f = float(self.fraction)
        if not 0.0 <= f <= 1.0:
            raise ValueError(f"an Outcome's fraction is the share of the task done, 0 to 1; got {self.fraction!r}")
        object.__setattr__(self, "fraction", f)
        object.__setattr__(self, "covers", tuple(self.covers))


@dataclass(frozen=True)
class Tolerance:
    """How far beyond the expert reference's episodes a metric may lie and still count as theirs
    ("in the band"): the larger of `absolute` (in the metric's unit) and `relative` (a fraction of
    the value's size), with the reason for it in words. The band judged against is the reference
    episodes' 10th-90th percentiles widened by this on each side (`assessment.findings.judged_band`)."""

    absolute: float
    relative: float = 0.0
    reason: str = ""

    def __post_init__(self):
        for name in ("absolute", "relative"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ValueError(f"a Tolerance's {name} must be a number >= 0, got {v!r}")
        if not self.reason:
            raise ValueError("a Tolerance says why it is what it is: give its reason")

    def around(self, value: float) -> float:
        """The tolerance at `value` (the metric's unit): the larger of the absolute and the relative one."""
        return max(float(self.absolute), float(self.relative) * abs(float(value)))


def _frozen(mapping: Mapping | None) -> Mapping:
    return MappingProxyType(dict(mapping or {}))


@dataclass(frozen=True)
class TaskSpec:
    """One task's declaration (see the module docstring)."""

    #: registry name ("peg_transfer"): `make_task(name)`, the recordings' ``task``
    name: str
    #: Gymnasium id with its version ("RoboScope/PegTransfer-v1"); a change of the task's reward,
    #: observation or success makes a new version (`versions`)
    gym_id: str
    #: the `Task` class, "module:Class"
    task: str
    #: the scripted expert, "module:Class" (called as ``expert(view, task, obs)`` after
    #: ``expert.reset(view, task)``), or None
    expert: str | None = None
    kind: str = "plain"
    events: Mapping[str, TaskMetric] = field(default_factory=dict)
    penalties: Mapping[str, float] = field(default_factory=dict)
    penalty_words: Mapping[str, str] = field(default_factory=dict)
    fail_on: tuple[str, ...] = ()
    fail_words: Mapping[str, str] = field(default_factory=dict)
    #: a penalty cause, failing error or metric of the task -> what to do about it, in a few words
    #: (the scorecard's and the report's findings: "close the jaws around the object")
    advice: Mapping[str, str] = field(default_factory=dict)
    #: FLS's figures by hand, for context: (cut-off s, proficiency s), where FLS has the task
    fls_hand: tuple[float, float] | None = None
    #: the attempt's own result in words, "module:function" (see the module docstring); None only for a
    #: task from outside the package that declares none (the card then says finished or not)
    outcome: str | None = None
    #: metric (a name as `episode_metrics` gives it, with or without ``.left``/``.right``) -> its
    #: `Tolerance` around the reference, where the task has its own reason
    tolerances: Mapping[str, Tolerance] = field(default_factory=dict)
    extra_penalties: str | None = None
    scorecard_lines: str | None = None
    report_section: str | None = None
    #: the scripted experts' reference, a file beside the task's module (None: none ships)
    reference: str | None = "reference.json"
    #: env steps of the expert that `roboscope bench hashes` fingerprints
    hash_steps: int = 300
    #: the task's cut-off (s), its `Task.cutoff_time` (the task class is checked against it when it
    #: loads): `register_task` registers ``max_episode_steps`` from it (the cut-off at the default
    #: 25 Hz step) without importing the task's code. None (a task from outside that declares
    #: none): no ``max_episode_steps`` in the registry, the env keeps its own `TimeLimit`
    cutoff_time: float | None = None
    #: (version, date, what changed for a learner), oldest first; the last is `gym_id`'s
    versions: tuple[tuple[str, str, str], ...] = ()

    def __post_init__(self):
        for name in ("events", "penalties", "penalty_words", "fail_words", "advice", "tolerances"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))
        check_spec(self)

    @property
    def folder(self) -> Path:
        """The folder of the task's module (where its reference lies)."""
        module = importlib.util.find_spec(self.task.partition(":")[0])
        if module is None or module.origin is None:
            raise ValueError(f"task {self.name!r}: its module {self.task.partition(':')[0]!r} cannot be found")
        return Path(module.origin).parent

    @property
    def reference_path(self) -> Path | None:
        return None if self.reference is None else self.folder / self.reference

    @property
    def version(self) -> str:
        """The version of `gym_id` ("v1")."""
        return self.gym_id.rsplit("-", 1)[1]

    @property
    def metrics(self) -> dict[str, TaskMetric]:
        """The task's own metrics by name (those its events count)."""
        return {m.name: m for m in self.events.values()}


def check_spec(spec: TaskSpec) -> None:
    """A `ValueError` naming what is wrong with `spec` (and what is allowed)."""
    where = f"task spec {spec.name!r}"
    if not (isinstance(spec.name, str) and spec.name.isidentifier() and spec.name.islower()):
        raise ValueError(f"{where}: the name must be a lower-case Python identifier (e.g. 'needle_pass')")
    ns, _, rest = spec.gym_id.rpartition("/")
    env, _, version = rest.rpartition("-v")
    if not (ns and env and version.isdigit()):
        raise ValueError(f"{where}: gym_id {spec.gym_id!r} must be 'Namespace/Name-vN' "
                         "(e.g. 'RoboScope/NeedlePass-v0')")
    for attr in ("task", "expert", "outcome", "extra_penalties", "scorecard_lines", "report_section"):
        ref = getattr(spec, attr)
        if ref is not None and (not isinstance(ref, str) or ref.count(":") != 1 or not all(ref.partition(":")[::2])):
            raise ValueError(f"{where}: {attr} must be 'package.module:name', got {ref!r}")
    if spec.kind not in KINDS:
        raise ValueError(f"{where}: kind {spec.kind!r}; choose one of {list(KINDS)}")
    names = [m.name for m in spec.events.values()]
    if len(set(names)) != len(names):
        raise ValueError(f"{where}: two event kinds are counted by one metric: {names}")
    for metric, tol in spec.tolerances.items():
        if not isinstance(tol, Tolerance):
            raise ValueError(f"{where}: tolerance {metric!r} must be a roboscope_gym.tasks.spec.Tolerance, got {tol!r}")
    for metric, seconds in spec.penalties.items():
        if not (isinstance(seconds, int | float) and seconds >= 0):
            raise ValueError(f"{where}: penalty {metric!r} must be seconds >= 0, got {seconds!r}")
    if spec.cutoff_time is not None and not (isinstance(spec.cutoff_time, int | float)
                                             and not isinstance(spec.cutoff_time, bool)
                                             and math.isfinite(spec.cutoff_time) and spec.cutoff_time > 0):
        raise ValueError(f"{where}: cutoff_time must be a positive number of seconds (the task's "
                         f"Task.cutoff_time) or None, got {spec.cutoff_time!r}")
    if spec.versions and spec.versions[-1][0] != spec.version:
        raise ValueError(f"{where}: the last version of its history is {spec.versions[-1][0]!r}, its gym_id's "
                         f"{spec.version!r}: add the new version's line to `versions`")


def load(ref: str) -> Any:
    """The attribute a ``"module:attribute"`` string names (the module imported now)."""
    module, _, attr = ref.partition(":")
    return getattr(importlib.import_module(module), attr)
