"""One episode as the skill metrics see it: what was measured each frame, the task and safety
events, and who did it. From a LeRobot dataset that `roboscope record` wrote (`load_episodes`),
or built live from the environment's step infos (`LiveEpisode`, for the trainee's scorecard); and
whether it is the trainee's own (`not_own`: not driven by the scripted expert or a policy, without
learned assistance, no supervisor's takeover or emergency stop, no stop of the real arms).

Frames are the environment's steps (25 per second by default); every array is frames first.
What each column is and where it comes from is in `roboscope_gym.dataset.writer`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from roboscope_gym.dataset import durability
from roboscope_gym.dataset.writer import (
    ASSESS_FEATURES,
    LEROBOT_COLUMNS,
    RecordingError,
    read_episode_info,
    require_dataset,
    task_event_feature,
)
from roboscope_gym.safety import LEVEL_CODE

TOOLS = ("left", "right")


# --- who drove --------------------------------------------------------------------------------------

#: the devices that are not a person at the trainer (`roboscope record --device`)
NOT_A_PERSON = {"expert": "driven by the scripted expert", "policy": "driven by a trained policy"}


def interventions_of(value: Any, where: str) -> list[dict]:
    """The ``interventions`` of an episode's metadata line (a list of {"kind": "takeover" or
    "estop", "t_s": seconds, ...}; absent or None: none), checked; a ValueError naming `where`."""
    if value is None:
        return []
    if not isinstance(value, list) or not all(isinstance(x, dict) and isinstance(x.get("kind"), str) for x in value):
        raise ValueError(f"{where}: 'interventions' must be a list of {{'kind': ..., 't_s': ...}}, got {value!r}")
    return list(value)


def _t(x: dict) -> str:
    t = x.get("t_s")
    return f" at {float(t):.1f} s" if isinstance(t, int | float) and math.isfinite(t) else ""


def not_own(device: str | None, assistance: Mapping | None = None, interventions: Sequence[Mapping] = (),
            hardware_stop: Mapping | None = None) -> list[str]:
    """Why an attempt is not the trainee's own, in words (empty: it is): the device that drove it,
    learned assistance, a supervisor's takeover or emergency stop, the real arms' stop."""
    out = []
    if device in NOT_A_PERSON:
        out.append(NOT_A_PERSON[str(device)])
    assist = dict(assistance or {})
    modes = assist.get("frames_by_mode") or {}
    if any(n > 0 for m, n in modes.items() if m != "off"):
        out.append("with learned assistance" + (f" ({assist['policy']})" if assist.get("policy") else ""))
    for x in interventions:
        kind = x.get("kind")
        if kind == "takeover":
            out.append(f"the supervisor took over{_t(dict(x))}")
        elif kind == "estop":
            out.append(f"emergency stop by the supervisor{_t(dict(x))}")
        else:
            out.append(f"a supervisor's intervention ({kind}){_t(dict(x))}")
    if hardware_stop:
        out.append("ended by the real arms' stop (" + str(hardware_stop.get("reason") or "hardware") + ")")
    return out


def not_own_of_line(line: Mapping) -> list[str]:
    """`not_own` of an episode's metadata line (``meta/roboscope_episodes.jsonl``)."""
    where = f"episode {line.get('episode_index', '?')}"
    return not_own(line.get("device"), line.get("assistance"), interventions_of(line.get("interventions"), where),
                   line.get("hardware_stop"))


class AssessmentError(RecordingError):
    """A user's mistake in what was given to assess (a folder, an episode, a trainee): the message
    says what is missing and what to do. A `RecordingError`, so the command line shows it as one."""


@dataclass
class Episode:
    """One episode's measurements (SI units; tools in the order left, right)."""

    source: str  # the dataset folder, or "live"
    index: int  # episode index in its dataset
    task: str
    trainee: str
    fps: float
    ticks_per_step: int
    tip: np.ndarray  # (T, 2, 3) m, after each step
    axis: np.ndarray  # (T, 2, 3) unit shaft directions
    jaw: np.ndarray  # (T, 2) rad per jaw
    rcm_error: np.ndarray  # (T, 2) m
    force_port: np.ndarray  # (T, 2) N, each step's peak on the port (NaN where not measurable)
    force_tissue: np.ndarray  # (T, 2) N, each step's peak from everything else
    action: np.ndarray  # (T, 10)
    #: kind -> (T, 2) counts per step and tool
    task_events: dict[str, np.ndarray] = field(default_factory=dict)
    #: rule -> (T * ticks_per_step, 2) levels (0 none, 1 warn, 2 clip, 3 stop) per control tick
    safety: dict[str, np.ndarray] = field(default_factory=dict)
    success: bool = False
    end_reason: str = ""
    seed: int | None = None
    device: str = ""
    recorded_at: str | None = None
    task_metrics: dict = field(default_factory=dict)
    labels: dict | None = None
    task_kwargs: dict | None = None  # the task's options (None: its defaults)
    #: an assisted episode's assistance (`EpisodeInfo.assistance`: policy, frames per mode); None: none
    assistance: dict | None = None
    #: how the dataset is named in `key` (its folder's name; `load_many` makes names that clash longer)
    label: str = ""
    #: "onsite" or "remote" (`EpisodeInfo.mode`; "" where the recording predates it)
    mode: str = ""
    #: a supervisor's interventions: {"kind": "takeover" or "estop", "t_s": s, ...} (none where absent)
    interventions: list[dict] = field(default_factory=list)
    #: the real arms' stop that ended the episode (`EpisodeInfo.hardware_stop`), or None
    hardware_stop: dict | None = None

    @property
    def not_own(self) -> list[str]:
        """Why the attempt is not the trainee's own, in words (empty: it is): the device that drove it
        (the scripted expert, a policy), learned assistance, a supervisor's takeover or emergency
        stop, the real arms' stop (`findings.not_own`)."""
        return not_own(self.device, self.assistance, self.interventions, self.hardware_stop)

    @property
    def assisted(self) -> bool:
        """Whether any of the episode's frames had learned assistance on (a mode other than off)."""
        modes = (self.assistance or {}).get("frames_by_mode") or {}
        return any(n > 0 for m, n in modes.items() if m != "off")

    @property
    def frames(self) -> int:
        return len(self.tip)

    @property
    def dt(self) -> float:
        return 1.0 / self.fps

    @property
    def duration_s(self) -> float:
        return self.frames / self.fps

    @property
    def key(self) -> str:
        return f"{self.label or Path(self.source).name}#{self.index}"


#: what the metrics need of a recording, beyond LeRobot's own columns
NEEDED = (*(f"assess.{k}" for k in ASSESS_FEATURES), "action")


def _frames(table, name: str, dtype) -> np.ndarray:
    return np.asarray(table[name].to_pylist(), dtype=dtype)


def load_episodes(root: Path, trainee: str | None = None, task: str | None = None) -> list[Episode]:
    """Every saved episode of the dataset at `root` (of `trainee` and `task`, when given), read
    from its parquet files with pyarrow (no video decoded). An `AssessmentError` names what is
    wrong: not a dataset, left unfinished by a killed recording, recorded before the assessment
    features existed, no episode of that trainee, or an episode with no frames."""
    # deferred: pyarrow (~75 ms with compute and parquet) reads the recorded files; a live episode needs none
    import pyarrow.parquet as pq

    try:
        root = require_dataset(Path(root), "; give the folder `roboscope record --root` wrote")
        durability.require_consistent(root)
    except RecordingError as e:
        raise AssessmentError(str(e)) from None
    info = durability.read_info(root)
    fps = info.get("fps") if isinstance(info, dict) else None
    if not isinstance(fps, (int, float)) or isinstance(fps, bool) or not math.isfinite(fps) or fps <= 0:
        raise AssessmentError(f"{root / 'meta' / 'info.json'}: fps {fps!r} is not a frame rate (a positive number of "
                              "frames a second); the file is damaged: restore it from a backup")
    feats = info.get("features", {})
    missing = [k for k in NEEDED if k not in feats]
    if missing:
        raise AssessmentError(
            f"{root} has no {', '.join(missing)}: it was recorded before the recorder stored what the skill metrics "
            "need (tool tips, forces, RCM errors). Record it again with this version of `roboscope record`; replaying "
            "it cannot recover the forces")
    lines = {int(m["episode_index"]): m for m in read_episode_info(root)}
    if not lines:
        raise AssessmentError(f"{root} holds no saved episode (meta/roboscope_episodes.jsonl is empty)")
    chosen = [m for m in lines.values() if (trainee is None or m.get("trainee") == trainee)
              and (task is None or m.get("task") == task)]
    if not chosen:
        have = sorted({m.get("trainee", "?") for m in lines.values()})
        what = " and ".join(x for x in (f"trainee {trainee!r}" if trainee else "", f"task {task!r}" if task else "")
                            if x)
        raise AssessmentError(f"{root} has no episode of {what}; its trainees are {', '.join(have)}")
    events = sorted(k[len("task_event."):] for k in feats if k.startswith("task_event."))
    rules = sorted(k.split(".")[1] for k in feats if k.startswith("safety.") and k.endswith(".level"))
    columns = [*NEEDED, *(task_event_feature(k) for k in events), *(f"safety.{r}.level" for r in rules),
               "episode_index", "frame_index"]
    files = sorted(root.glob("data/*/*.parquet"))
    tables = [pq.read_table(f, columns=columns) for f in files]
    # deferred with pyarrow.parquet above
    import pyarrow as pa
    import pyarrow.compute as pc

    table = pa.concat_tables(tables) if tables else None
    out = []
    for m in sorted(chosen, key=lambda m: int(m["episode_index"])):
        k = int(m["episode_index"])
        t = table.filter(pc.equal(table["episode_index"], k)).sort_by("frame_index") if table is not None else None
        if t is None or t.num_rows == 0:
            raise AssessmentError(f"episode {k} of {root} has no frames (an empty or truncated episode); "
                                  "record it again, or leave it out with --trainee/--task")
        ticks = int(feats[f"safety.{rules[0]}.level"]["shape"][0]) if rules else 1
        out.append(Episode(
            source=str(root), index=k, task=m.get("task", "?"), trainee=m.get("trainee", "anonymous"),
            fps=float(info["fps"]), ticks_per_step=ticks,
            tip=_frames(t, "assess.tip", np.float64).reshape(-1, 2, 3),
            axis=_frames(t, "assess.axis", np.float64).reshape(-1, 2, 3),
            jaw=_frames(t, "assess.jaw", np.float64).reshape(-1, 2),
            rcm_error=_frames(t, "assess.rcm_error", np.float64).reshape(-1, 2),
            force_port=_frames(t, "assess.force_port", np.float64).reshape(-1, 2),
            force_tissue=_frames(t, "assess.force_tissue", np.float64).reshape(-1, 2),
            action=_frames(t, "action", np.float64).reshape(-1, 10),
            task_events={e: _frames(t, task_event_feature(e), np.int64).reshape(-1, 2) for e in events},
            safety={r: _frames(t, f"safety.{r}.level", np.uint8).reshape(-1, 2) for r in rules},
            success=bool(m.get("success", False)), end_reason=m.get("end_reason", ""), seed=m.get("seed"),
            device=m.get("device", ""), recorded_at=m.get("recorded_at"), task_metrics=dict(m.get("metrics") or {}),
            labels=m.get("labels"), task_kwargs=m.get("task_kwargs") or None, assistance=m.get("assistance"),
            mode=m.get("mode", ""), interventions=_interventions(m, root, k), hardware_stop=m.get("hardware_stop"),
        ))
    return out


def _interventions(line: dict, root: Path, k: int) -> list[dict]:
    try:
        return interventions_of(line.get("interventions"), f"episode {k} of {root}")
    except ValueError as e:
        raise AssessmentError(f"{e}; the line in meta/roboscope_episodes.jsonl is not what the recorder writes: fix "
                              "or remove its 'interventions'") from None


def load_many(roots, trainee: str | None = None, task: str | None = None) -> list[Episode]:
    """`load_episodes` over several datasets; a trainee or task missing from all of them is an
    `AssessmentError` (one that is missing from some is fine)."""
    roots = [Path(r) for r in roots]
    if not roots:
        raise AssessmentError("no dataset given: name one or more folders that `roboscope record` wrote")
    out, misses = [], []
    for r in roots:
        try:
            out.extend(load_episodes(r, trainee, task))
        except AssessmentError as e:
            if (trainee or task) and "has no episode of" in str(e):
                misses.append(str(e))
                continue
            raise
    if not out:
        raise AssessmentError("; ".join(misses))
    _label_sources(out)
    return out


def _label_sources(episodes: list[Episode]) -> None:
    """Name each dataset by its folder's name, or, where two folders share a name (``a/alice``,
    ``b/alice``), by as many trailing path parts as tell them apart, so that episode keys stay unique."""
    roots = sorted({str(Path(e.source).resolve()) for e in episodes})
    parts = {r: Path(r).parts for r in roots}
    depth = 1
    while depth < max(len(p) for p in parts.values()):
        names = [Path(*parts[r][-depth:]).as_posix() for r in roots]
        if len(set(names)) == len(names):
            break
        depth += 1
    label = {r: Path(*parts[r][-depth:]).as_posix() for r in roots}
    for e in episodes:
        e.label = label[str(Path(e.source).resolve())]


class LiveEpisode:
    """An `Episode` built step by step from the environment's infos (the trainee's window).

    ``add(action, info)`` after every step with the step's ``info``; `episode()` gives what the
    metrics take, at any point."""

    def __init__(self, env, trainee: str = "anonymous", seed: int | None = None, task_kwargs: dict | None = None):
        self.env, self.trainee, self.seed, self.task_kwargs = env, trainee, seed, task_kwargs or None
        self.rows: list[tuple[np.ndarray, dict, list]] = []  # (action, info["assess"], info["task_events"])
        self.events: list = []
        self.info: dict = {}

    def add(self, action, info: dict) -> None:
        self.rows.append((np.asarray(action, float).reshape(10), info["assess"], list(info.get("task_events", ()))))
        self.events.extend(info.get("safety_events", ()))
        self.info = info

    def episode(self, end_reason: str = "") -> Episode:
        env = self.env
        if not self.rows:
            raise AssessmentError("the episode has no steps yet: nothing to assess")
        n = len(self.rows)
        a = {k: np.array([r[1][k] for r in self.rows], float) for k in ASSESS_FEATURES}
        kinds = env.task.event_kinds
        ev = {k: np.zeros((n, 2), np.int64) for k in kinds}
        for t, (_, _, events) in enumerate(self.rows):
            for kind, arm in events:
                ev[kind][t, arm] += 1
        ticks = env.ticks_per_step
        safety = {r: np.zeros((n * ticks, 2), np.uint8) for r in env.runtime.safety_rules}
        for e in self.events:
            t = e.tick  # ticks count from the episode's reset
            if e.rule in safety and 0 <= t < n * ticks:
                cols = (0, 1) if e.arm == "both" else (TOOLS.index(e.arm),)
                for c in cols:
                    safety[e.rule][t, c] = max(safety[e.rule][t, c], LEVEL_CODE[e.level])
        return Episode(
            source="live", index=0, task=env.task_name, trainee=self.trainee, fps=1.0 / env.dt, ticks_per_step=ticks,
            tip=a["tip"].reshape(n, 2, 3), axis=a["axis"].reshape(n, 2, 3), jaw=a["jaw"], rcm_error=a["rcm_error"],
            force_port=a["force_port"], force_tissue=a["force_tissue"], action=np.array([r[0] for r in self.rows]),
            task_events=ev, safety=safety, success=bool(self.info.get("is_success", False)), end_reason=end_reason,
            seed=self.seed, task_metrics=dict(self.info.get("metrics", {})), task_kwargs=self.task_kwargs,
        )


__all__ = ["LEROBOT_COLUMNS", "AssessmentError", "Episode", "LiveEpisode", "load_episodes", "load_many", "not_own",
           "not_own_of_line"]
