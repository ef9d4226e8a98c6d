"""`roboscope benchmark`: every shipped checkpoint (and any given one) on fixed held-out seeds, beside
the task's scripted expert and two floors (random and zero actions), as one table.

The protocol (docs/leaderboard.md):

- **Seeds**: episode k of every row runs with seed ``BENCHMARK_SEED + k`` (k = 0 .. N - 1, at most
  ``MAX_EPISODES``). The block is disjoint from every seed the shipped checkpoints' files record for
  their training, selection and evaluation (`recorded_seeds`; a test holds it to them), so no row is
  measured on an episode its checkpoint was trained or chosen on.
- **Episode time**: every row of a task runs to the task's own cut-off (its registered
  ``max_episode_steps``), the same for the learned rows and the references, unless ``--episode-time``
  cuts all of them shorter (a quick look; the table then says so). A checkpoint's own
  ``roboscope.json`` records the time *its* figures were measured at; the benchmark does not use it,
  so that the rows of one task are comparable.
- **Rows**: each checkpoint runs through `roboscope eval`'s own code (`policies.evaluate.make_agent`
  and `run_episode`: an SB3 baseline on its own env, a LeRobot checkpoint on the env it was recorded
  on), on the task (and task options) its files name; per task, the references run on the task's
  plain env with the same options: ``expert`` (the scripted oracle: the ceiling), ``random``
  (uniform actions in [-1, 1] on all 10 numbers, seeded per episode) and ``zero`` (all-zero rate
  commands: the tools stay where they start). The floors run the full 10-number command; an SB3
  baseline trained on one tool runs its own smaller action space.
- **Figures per row**: success with its 95 % Wilson interval, mean episode time (s), the task's own
  measure (`HEADLINE`: the mean of one of its metrics) and its outcome's share done (the task's
  ``outcome`` hook's fraction, 0-1, the same for every task), and safety stops per episode (the
  share of episodes a measured violation ended; an episode ends at its first).
- **Kept as it runs**: each row's episodes are appended, one JSON line each (flushed and synced), to
  ``<out>/episodes/<task>__<method>.jsonl``; a rerun with the same protocol reads them and runs only
  the seeds missing, so a killed run loses at most the episode it was in. The file's first line
  holds the protocol and two fingerprints (`code_fingerprint`: the package's code and data and the
  libraries' versions; `files_fingerprint`: the checkpoint's files): episodes run by other code or
  other weights are run again, never mixed into a row.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import re
import time
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium.spaces import Box
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from roboscope_gym.assessment.findings import outcome_of
from roboscope_gym.bench.provenance import provenance
from roboscope_gym.checkpoint import library_versions
from roboscope_gym.policies import evaluate
from roboscope_gym.policies.evaluate import episode_steps, run_episode
from roboscope_gym.policies.sb3 import EVAL_SEED, SPEC, WEIGHTS, is_saved_baseline, wilson
from roboscope_gym.serialize import jsonable, write_json
from roboscope_gym.tasks import REGISTRY, resolve_task_name

#: the first seed of the benchmark's block: episode k runs with seed BENCHMARK_SEED + k
BENCHMARK_SEED = 5_000_000
#: the most episodes a row may have (the block is BENCHMARK_SEED .. BENCHMARK_SEED + MAX_EPISODES - 1)
MAX_EPISODES = 1000
#: episodes per row by default: enough for a 95 % interval about +-14 points wide at a 50 % rate
DEFAULT_EPISODES = 50
#: the reference rows run on every task
REFERENCES = ("expert", "random", "zero")
#: the shipped checkpoints, one folder each (a checkout's policies/checkpoints/)
CHECKPOINTS = Path(__file__).resolve().parents[2] / "policies" / "checkpoints"
#: the task's own measure shown in the table: (metric, label, scale, unit); a task not here shows
#: only its outcome's share done
HEADLINE: dict[str, tuple[str, str, float, str]] = {
    "target_touch": ("targets_touched", "targets touched", 1.0, ""),
    "target_reach": ("distance_m", "final distance", 1e3, " mm"),
    "trajectory_tracking": ("tracking_rmse_m", "tracking RMSE", 1e3, " mm"),
    "peg_transfer": ("transfers_done", "transfers", 1.0, ""),
}
#: the results' file names in ``--out``
RESULTS_JSON, RESULTS_MD, EPISODES_DIR = "leaderboard.json", "leaderboard.md", "episodes"


@dataclass(frozen=True)
class Entry:
    """One row: `method` on `task` (a registry name) with `task_kwargs`. `policy` is what
    `policies.evaluate.make_agent` takes ("expert", a checkpoint's folder), or "random"/"zero"."""

    task: str
    task_kwargs: dict = field(default_factory=dict)
    method: str = "expert"
    policy: str = "expert"
    #: "reference", "sb3" or "lerobot"
    kind: str = "reference"

    @property
    def group(self) -> str:
        """The task and its options as one label ("trajectory_tracking {"arm": 0}")."""
        return self.task + (f" {json.dumps(self.task_kwargs, sort_keys=True)}" if self.task_kwargs else "")

    @property
    def file_stem(self) -> str:
        opts = "_".join(f"{k}-{v}" for k, v in sorted(self.task_kwargs.items()))
        return re.sub(r"[^A-Za-z0-9_.-]+", "-", f"{self.task}{'_' + opts if opts else ''}__{self.method}")


def _read_json(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise ValueError(f"{path}: cannot be read as JSON ({e}); a checkpoint's file must be the one it shipped "
                         "with") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a JSON object expected, got {type(data).__name__}")
    return data


def checkpoint_entry(path: Path) -> Entry:
    """The row of the checkpoint folder `path`: an SB3 baseline (baseline.json + policy.safetensors:
    the task and options its ``env_id`` and ``env_kwargs`` name) or a LeRobot checkpoint (config.json:
    the task and options its ``roboscope.json`` names), or a `ValueError` saying what is missing."""
    path = Path(path)
    if not path.exists():
        raise ValueError(f"checkpoint {str(path)!r} does not exist: give a folder with a LeRobot checkpoint "
                         f"(config.json, model.safetensors, roboscope.json) or an SB3 baseline ({SPEC}, {WEIGHTS})")
    if not path.is_dir():
        raise ValueError(f"checkpoint {str(path)!r} is a file, not a folder: give the checkpoint's folder")
    if is_saved_baseline(path):
        spec = _read_json(path / SPEC)
        env_id = spec.get("env_id")
        try:
            task = resolve_task_name(str(env_id))
        except ValueError as e:
            raise ValueError(f"{path / SPEC}: env_id {env_id!r}: {e}") from None
        kwargs = dict((spec.get("env_kwargs") or {}).get("task_kwargs") or {})
        return Entry(task, kwargs, path.name, str(path), "sb3")
    if (path / "config.json").is_file():
        if not (path / "roboscope.json").is_file():
            raise ValueError(f"{path} has no roboscope.json: the benchmark reads the task a LeRobot checkpoint was "
                             "trained on from it; write one with \"task\" (e.g. \"TargetTouch-v1\") and "
                             "\"task_kwargs\" ({} for the task's defaults)")
        info = _read_json(path / "roboscope.json")
        try:
            task = resolve_task_name(str(info.get("task")))
        except ValueError as e:
            raise ValueError(f"{path / 'roboscope.json'}: task {info.get('task')!r}: {e}") from None
        kwargs = info.get("task_kwargs") or {}
        if not isinstance(kwargs, dict):
            raise ValueError(f"{path / 'roboscope.json'}: task_kwargs must be an object, got {kwargs!r}")
        assert task in REGISTRY
        return Entry(task, dict(kwargs), path.name, str(path), "lerobot")
    raise ValueError(f"{path} is no checkpoint: it holds neither an SB3 baseline ({SPEC} and {WEIGHTS}) nor a "
                     "LeRobot checkpoint (config.json, model.safetensors, roboscope.json)")


def discover(folder: Path = CHECKPOINTS) -> list[Path]:
    """Every checkpoint folder under `folder` (one level down), sorted by name."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"no checkpoints folder {str(folder)!r}: give --checkpoints-dir, or --no-shipped with "
                         "--checkpoint PATH")
    return sorted(p for p in folder.iterdir() if p.is_dir() and not p.name.startswith("."))


def entries(checkpoints: Iterable[Path], references: Iterable[str] = REFERENCES) -> list[Entry]:
    """The rows: each checkpoint's, then per task (and task options) the references, grouped by task."""
    refs = list(references)
    bad = [r for r in refs if r not in REFERENCES]
    if bad:
        raise ValueError(f"unknown reference {bad[0]!r}: choose from {', '.join(REFERENCES)}")
    ckpts = [checkpoint_entry(Path(p)) for p in checkpoints]
    seen: set[str] = set()
    for e in ckpts:
        if e.policy in seen:
            raise ValueError(f"checkpoint {e.policy} is given twice")
        seen.add(e.policy)
    methods = [e.method for e in ckpts]
    if len(set(methods)) != len(methods):
        dup = next(m for m in methods if methods.count(m) > 1)
        raise ValueError(f"two checkpoints are named {dup!r} (the folder's name is the row's name): rename one")
    clash = sorted(set(methods) & set(REFERENCES))
    if clash:
        raise ValueError(f"a checkpoint folder is named {clash[0]!r}, a reference row's name: rename it")
    groups: dict[tuple[str, str], list[Entry]] = {}
    for e in ckpts:
        groups.setdefault((e.task, json.dumps(e.task_kwargs, sort_keys=True)), []).append(e)
    out: list[Entry] = []
    for (task, kw), rows in groups.items():
        out += rows + [Entry(task, json.loads(kw), r, r, "reference") for r in refs]
    return out


def recorded_seeds(path: Path) -> list[tuple[int, int, str]]:
    """The seed ranges (first, last, what) the checkpoint folder `path`'s files record: an SB3
    baseline's training seed (its env's episodes follow from it: 0, 1, ...), its learning curve's
    and its evaluation's; a LeRobot checkpoint's evaluation, its recording's episodes (0 .. the
    largest episode index its train command names, at least 0 .. 99: the sweep's recordings).
    `tests/bench/test_leaderboard.py` holds `BENCHMARK_SEED`'s block apart from these and from the
    seed ranges policies/README.md and docs/learning.md name (the selection seeds)."""
    path = Path(path)
    out: list[tuple[int, int, str]] = []
    if (path / SPEC).is_file():
        spec = _read_json(path / SPEC)
        # SB3 seeds its training env from the run's seed and counts up by episode: allow a generous
        # 1 000 000 training episodes (far more than any baseline here ran)
        seed = int(spec.get("seed", 0))
        out.append((seed, seed + 999_999, "training episodes"))
        curve = int(spec.get("curve_episodes", 0))
        if curve:
            out.append((EVAL_SEED, EVAL_SEED + curve - 1, "learning curve"))
        ev = spec.get("evaluation") or {}
        first = spec.get("eval_seed")
        if first is not None:
            out.append((int(first), int(first) + int(ev.get("episodes", spec.get("eval_episodes", 1))) - 1,
                        "evaluation"))
    if (path / "roboscope.json").is_file():
        info = _read_json(path / "roboscope.json")
        ev = info.get("evaluation") or {}
        if isinstance(ev.get("seeds"), list) and len(ev["seeds"]) == 2:
            out.append((int(ev["seeds"][0]), int(ev["seeds"][1]), "evaluation"))
        named = re.search(r"--dataset\.episodes=\[([0-9, ]*)\]", str(info.get("train_command", "")))
        eps = [int(x) for x in re.findall(r"\d+", named.group(1))] if named else []
        out.append((0, max([99, *eps]), "the recording's episodes"))
    return out


def benchmark_seeds(episodes: int) -> range:
    return range(BENCHMARK_SEED, BENCHMARK_SEED + episodes)


# ---------------------------------------------------------------------------------------------- running


def _agent(e: Entry, torch_threads: int | None):
    """(env, act, reset(seed)) of row `e` through `roboscope eval`'s own code."""
    if e.kind == "reference" and e.policy in ("random", "zero"):
        env = gym.make(REGISTRY[e.task].gym_id, task_kwargs=e.task_kwargs or None)
        space = env.action_space
        assert isinstance(space, Box), space  # the shared 10-number command
        lo, hi = space.low, space.high
        rng = [np.random.default_rng(0)]
        if e.policy == "zero":
            return env, (lambda obs: np.zeros_like(lo)), (lambda seed: None)

        def reset(seed: int) -> None:
            rng[0] = np.random.default_rng(seed)

        return env, (lambda obs: rng[0].uniform(lo, hi)), reset
    # a checkpoint trained on another action mode (absolute targets, deltas) runs in it, as
    # `roboscope eval` runs it (`evaluate.make_agent` reads the mode: `resolve_action_mode`)
    env, act, reset0 = evaluate.make_agent(e.task, e.policy, e.task_kwargs, torch_threads)
    return env, act, (lambda seed: reset0())


#: the package's files whose content makes an episode (the code, the tasks' data, the scene)
_CODE_SUFFIXES = (".py", ".json", ".xml", ".toml", ".stl", ".obj")


@functools.cache
def code_fingerprint() -> str:
    """SHA-256 over the installed package's source and data files (`_CODE_SUFFIXES`, by relative
    path and content) and the versions of the libraries that simulate and run a policy: an
    episode file written by other code, or under other versions, is not resumed."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for f in sorted(p for p in root.rglob("*") if p.suffix in _CODE_SUFFIXES and "__pycache__" not in p.parts):
        h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    h.update(json.dumps(library_versions(), sort_keys=True).encode())
    return h.hexdigest()[:16]


def files_fingerprint(folder: Path) -> str | None:
    """SHA-256 over a checkpoint folder's files (names and contents); None where it is not a folder."""
    folder = Path(folder)
    if not folder.is_dir():
        return None
    h = hashlib.sha256()
    for f in sorted(p for p in folder.rglob("*") if p.is_file()):
        h.update(f.relative_to(folder).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def _header(e: Entry, seed: int, episode_time_s: float | None) -> dict:
    # the action mode the row runs in: a resumed row whose checkpoint now says another is run again
    mode = "rate" if e.kind == "reference" else evaluate.resolve_action_mode(e.policy)["action_mode"]
    # the code and the checkpoint's files: a resumed row whose expert, task or weights changed is run again
    return {"kind": "start", "task": e.task, "task_kwargs": e.task_kwargs, "method": e.method,
            "policy": e.method if e.kind == "reference" else Path(e.policy).resolve().name, "seed": seed,
            "episode_time_s": episode_time_s, "action_mode": mode, "code": code_fingerprint(),
            "files": None if e.kind == "reference" else files_fingerprint(Path(e.policy))}


def read_done(path: Path, header: dict) -> dict[int, dict]:
    """The episodes a previous run of the same row and protocol left in `path` (by seed); {} where
    there is none or it was of another protocol. A torn last line (a run killed mid-write) is skipped."""
    if not path.is_file():
        return {}
    rows: dict[int, dict] = {}
    with path.open(encoding="utf-8") as f:
        for i, line in enumerate(f):
            try:
                rec = json.loads(line)
            except ValueError:
                continue
            if i == 0:
                if {k: rec.get(k) for k in header} != header:
                    return {}
                continue
            if rec.get("kind") == "episode":
                rows[int(rec["seed"])] = {k: v for k, v in rec.items() if k != "kind"}
    return rows


class _Appender:
    def __init__(self, path: Path, header: dict, keep: list[dict]):
        path.parent.mkdir(parents=True, exist_ok=True)
        self._f = path.open("w", encoding="utf-8")  # rewritten: the header, then what is kept
        self.write(header)
        for r in keep:
            self.write({"kind": "episode", **r})

    def write(self, record: dict) -> None:
        self._f.write(json.dumps(jsonable(record), allow_nan=False) + "\n")
        self._f.flush()
        os.fsync(self._f.fileno())

    def close(self) -> None:
        self._f.close()


def run_entry(e: Entry, seeds: range, episodes_dir: Path, episode_time_s: float | None = None,
              torch_threads: int | None = 1, on_episode: Callable[[dict, bool], None] | None = None) -> dict:
    """Row `e` over `seeds`, resuming from its JSON-lines file in `episodes_dir`; its summary."""
    path = episodes_dir / f"{e.file_stem}.jsonl"
    header = _header(e, seeds.start, episode_time_s)
    done = read_done(path, header)
    keep = [done[s] for s in seeds if s in done]
    for r in keep:
        if on_episode is not None:
            on_episode(r, True)
    todo = [s for s in seeds if s not in done]
    steps, wall = 0, 0.0
    log = _Appender(path, header, keep)
    try:
        if todo:
            env, act, reset = _agent(e, torch_threads)
            try:
                max_steps = episode_steps(env, episode_time_s)
                for s in todo:
                    t0 = time.perf_counter()
                    row, n = run_episode(env, act, lambda s=s: reset(s), s, max_steps)
                    wall += time.perf_counter() - t0
                    steps += n
                    row["outcome_fraction"] = outcome_of(e.task, row, e.task_kwargs, row["success"]).fraction
                    log.write({"kind": "episode", **row})
                    keep.append(row)
                    if on_episode is not None:
                        on_episode(row, False)
            finally:
                env.close()
    finally:
        log.close()
    rows = sorted(keep, key=lambda r: r["seed"])
    return summarize(e, rows, episode_time_s, steps / wall if wall else None, len(done))


def summarize(e: Entry, rows: list[dict], episode_time_s: float | None, steps_per_second: float | None = None,
              resumed: int = 0) -> dict:
    """A row's figures from its episodes (in seed order)."""
    n = len(rows)
    k = sum(bool(r["success"]) for r in rows)
    stops = [r["safety_stop"] for r in rows if r.get("safety_stop")]
    head = HEADLINE.get(e.task)
    headline = None
    if head is not None and all(head[0] in r for r in rows):
        headline = {"metric": head[0], "mean": float(np.mean([r[head[0]] for r in rows]))}
    return {**asdict(e), "group": e.group, "episodes": n, "seeds": [rows[0]["seed"], rows[-1]["seed"]] if rows else [],
            "episode_time_s": episode_time_s, "successes": k, "success_rate": k / n if n else 0.0,
            "success_ci95": list(wilson(k, n)), "mean_time_s": float(np.mean([r["time_s"] for r in rows])),
            "outcome_fraction": float(np.mean([r["outcome_fraction"] for r in rows])), "headline": headline,
            "safety_stops_per_episode": len(stops) / n if n else 0.0,
            "safety_stops": {rule: stops.count(rule) for rule in sorted(set(stops))},
            "steps_per_second": steps_per_second, "episodes_resumed": resumed,
            "policy": e.method if e.kind == "reference" else Path(e.policy).name}


def run(rows: list[Entry], episodes: int, out: Path, episode_time_s: float | None = None, torch_threads: int = 1,
        console=None, command: str = "") -> dict:
    """Every row over the benchmark's seeds, with a progress bar; writes ``leaderboard.json`` and
    ``leaderboard.md`` into `out` (and the episodes under ``out/episodes``) and returns the JSON."""
    if not isinstance(episodes, int) or isinstance(episodes, bool) or not 1 <= episodes <= MAX_EPISODES:
        raise ValueError(f"episodes must be a whole number from 1 to {MAX_EPISODES} (the benchmark's seed block), "
                         f"got {episodes!r}")
    if episode_time_s is not None and not (np.isfinite(episode_time_s) and episode_time_s > 0):
        raise ValueError(f"--episode-time must be a positive number of seconds, got {episode_time_s}")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {str(out)!r} is a file: give a folder")
    out.mkdir(parents=True, exist_ok=True)
    console = console or Console()
    seeds = benchmark_seeds(episodes)
    t0 = time.perf_counter()
    results = []
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  console=console, disable=not console.is_terminal) as bar:
        total = bar.add_task("benchmark", total=len(rows) * episodes)
        for i, e in enumerate(rows):
            label = f"[{i + 1}/{len(rows)}] {e.method} on {e.group}"
            t = bar.add_task(label, total=episodes)

            def tick(row: dict, resumed: bool, t=t, label=label) -> None:
                bar.advance(t)
                bar.advance(total)
                if not console.is_terminal and not resumed:  # a log or a pipe: one line per episode
                    console.print(f"{label}: seed {row['seed']} {'success' if row['success'] else 'no success'}, "
                                  f"{row['time_s']:.1f} s", highlight=False)
                    console.file.flush()

            results.append(run_entry(e, seeds, out / EPISODES_DIR, episode_time_s, torch_threads, tick))
            bar.remove_task(t)
    prov = provenance()
    prov["machine"].pop("host", None)  # the committed copy names no machine
    doc = {"what": "roboscope benchmark", "command": command, "episodes": episodes,
           "seeds": [seeds.start, seeds.stop - 1], "benchmark_seed": BENCHMARK_SEED,
           "episode_time_s": episode_time_s, "wall_s": round(time.perf_counter() - t0, 1),
           "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
           **prov, "rows": results}
    write_json(out / RESULTS_JSON, doc)
    (out / RESULTS_MD).write_text(markdown(doc) + "\n")
    return doc


# ---------------------------------------------------------------------------------------------- the table


def _pct(x: float) -> str:
    return f"{100 * x:.0f} %"


def cells(r: dict) -> list[str]:
    """One row's cells: method (a learned one in bold, with its kind), success k/n with the rate and
    its 95 % interval, mean time, the task's measure, share done, safety stops per episode."""
    lo, hi = r["success_ci95"]
    head = r.get("headline")
    measure = "—"
    if head:
        spec = HEADLINE.get(r["task"])
        if spec is not None:
            _, label, scale, unit = spec
            measure = f"{label} {head['mean'] * scale:.3g}{unit}"
    kind = {"sb3": "SB3", "lerobot": "LeRobot"}.get(r["kind"], r["kind"])
    stops = f"{r['safety_stops_per_episode']:.2f}" + (
        f" ({', '.join(f'{k} {n}' for k, n in r['safety_stops'].items())})" if r["safety_stops"] else "")
    return [f"**{r['method']}** ({kind})" if r["kind"] != "reference" else r["method"],
            f"{r['successes']}/{r['episodes']}: {_pct(r['success_rate'])} ({100 * lo:.0f}–{_pct(hi)})",
            f"{r['mean_time_s']:.1f} s", measure, f"{r['outcome_fraction']:.2f}", stops]


HEAD = ["method", "success (95 % CI)", "mean time", "task's measure (mean)", "share done", "safety stops / episode"]


def markdown(doc: dict) -> str:
    """The table in Markdown: one section per task (and task options)."""
    groups: dict[str, list[dict]] = {}
    for r in doc["rows"]:
        groups.setdefault(r["group"], []).append(r)
    cut = (f"episodes cut off at {doc['episode_time_s']:g} s (a quick look, not the protocol)"
           if doc.get("episode_time_s") else "each task's own cut-off")
    first, last = (f"{x:,}".replace(",", " ") for x in doc["seeds"])
    parts = [(f"{doc['episodes']} episodes per row, seeds {first}–{last}, {cut}; the references (expert, random, "
              "zero) run the task's plain env.")]

    for rows in groups.values():
        gym_id = REGISTRY[rows[0]["task"]].gym_id if rows[0]["task"] in REGISTRY else rows[0]["task"]
        kw = rows[0]["task_kwargs"]
        opts = f" (task options `{json.dumps(kw, sort_keys=True)}`)" if kw else ""
        parts.append(f"### {gym_id}{opts}\n\n"
                     + "\n".join(["| " + " | ".join(HEAD) + " |", "|" + "---|" * len(HEAD)]
                                 + ["| " + " | ".join(cells(r)) + " |" for r in rows]))
    return "\n\n".join(parts)
