"""Evaluate a policy on a task over seeded episodes: success rate, time, and the task's metrics."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import TimeLimit
from rich.console import Console
from rich.progress import Progress
from rich.table import Table

import roboscope_gym  # noqa: F401  (registers the environments)
from roboscope_gym.checkpoint import CARD, CheckpointError, load_checkpoint, recorded_episode_time
from roboscope_gym.policies.sb3 import is_saved_baseline, load_policy, wilson
from roboscope_gym.rcm.action import ACTION_MODES
from roboscope_gym.serialize import jsonable, read_json, write_json
from roboscope_gym.tasks import REGISTRY, resolve_task_name
from roboscope_gym.teleop.devices.policy import expert_device, lerobot_policy_device

#: PyTorch threads a checkpoint or baseline runs with unless told otherwise: its small model's
#: forward pass is faster on one thread than on several fighting the simulation for the cores
#: (a LeRobot ACT on a 2-core machine: 15 env steps/s at torch's default, 98 with one thread)
TORCH_THREADS = 1


def evaluate(task: str, policy: str = "expert", episodes: int = 10, seed: int = 0, progress=None,
             task_kwargs: dict | None = None, episode_time_s: float | None = None,
             torch_threads: int | None = TORCH_THREADS, action_mode: str | None = None,
             delta_horizon: int | None = None) -> dict:
    """`policy` on `task` over `episodes` seeded episodes (seeds `seed`, `seed` + 1, ...).
    `task_kwargs`: the task's options (None: its defaults; a checkpoint's are checked against the
    recording it was trained on, where that is on disk); `episode_time_s`: end each episode after
    that long (s) if it has not ended before (None: the task's cut-off), which a failed episode
    otherwise runs to. `torch_threads`: PyTorch's threads for a checkpoint or baseline
    (`set_torch_threads`; None: torch's own default). `progress(row)` (optional) is called with
    each episode's row as it ends. The episodes run in this process, one after the other
    (`run_episode`); `roboscope_gym.distributed.evaluate` runs the same episodes over Ray workers.
    `action_mode` / `delta_horizon`: the env's action mode (`resolve_action_mode`; None: the
    checkpoint's own, else rates); the result says which ran and where it came from."""
    task, task_kwargs = check_args(task, episodes, episode_time_s, task_kwargs, seed)
    mode = resolve_action_mode(policy, action_mode, delta_horizon)
    env, act, reset = make_agent(task, policy, task_kwargs, torch_threads, mode["action_mode"], mode["delta_horizon"])
    max_steps = episode_steps(env, episode_time_s)
    rows = []
    t0 = time.perf_counter()
    steps = 0
    try:
        for ep in range(episodes):
            row, n = run_episode(env, act, reset, seed + ep, max_steps)
            rows.append(row)
            steps += n
            if progress is not None:
                progress(row)
    finally:
        env.close()
    return summarize(task, policy, task_kwargs, episode_time_s, seed, rows, steps / (time.perf_counter() - t0)) | mode


def check_args(task: str, episodes: int, episode_time_s: float | None, task_kwargs: dict | None,
               seed: int = 0) -> tuple[str, dict]:
    """The task's name (from a name or a Gymnasium id) and its options, or a `ValueError`."""
    task = resolve_task_name(task)
    if not isinstance(episodes, int | np.integer) or isinstance(episodes, bool) or episodes < 1:
        raise ValueError(f"episodes must be a whole number >= 1, got {episodes!r}")
    if not isinstance(seed, int | np.integer) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"seed must be a whole number >= 0 (episode k runs with seed + k; Gymnasium takes no "
                         f"negative seed), got {seed!r}")
    if episode_time_s is not None and not (np.isfinite(episode_time_s) and episode_time_s > 0):
        raise ValueError(f"episode_time_s must be a positive number of seconds, got {episode_time_s}")
    return task, dict(task_kwargs or {})


def set_torch_threads(n: int | None) -> None:
    """PyTorch's intra-op threads for the policy's forward pass (None: leave torch's default)."""
    if n is None:
        return
    if not isinstance(n, int | np.integer) or isinstance(n, bool) or n < 1:
        raise ValueError(f"torch_threads must be a whole number >= 1 (or None: PyTorch's default), got {n!r}")
    import torch  # deferred: PyTorch (~2 s), only where a checkpoint or a baseline runs

    torch.set_num_threads(int(n))


def make_agent(task: str, policy: str, task_kwargs: dict | None = None, torch_threads: int | None = TORCH_THREADS,
               action_mode: str | None = None, delta_horizon: int | None = None):
    """(env, act, reset) of `policy` ("expert", a baseline's folder or a LeRobot checkpoint) on `task`;
    a checkpoint or baseline runs on `torch_threads` PyTorch threads (`set_torch_threads`), a
    checkpoint in the action mode `resolve_action_mode` gives for `action_mode` / `delta_horizon`."""
    task_kwargs = dict(task_kwargs or {})
    mode = resolve_action_mode(policy, action_mode, delta_horizon)
    if policy == "expert":
        env = gym.make(REGISTRY[task].gym_id, task_kwargs=task_kwargs or None)
        agent = expert_device(env.unwrapped)
        return env, agent.policy, agent.reset
    set_torch_threads(torch_threads)
    if is_saved_baseline(policy):
        return _baseline_agent(task, Path(policy), task_kwargs)
    return _checkpoint_agent(REGISTRY[task].gym_id, Path(policy), task_kwargs, mode["action_mode"],
                             mode["delta_horizon"])


def card_action_mode(path: Path) -> dict | None:
    """The action mode a checkpoint's card (`CARD`, ``roboscope.json``) records for it
    (``"action_mode"``, and ``"delta_horizon"`` for delta): ``{"action_mode", "delta_horizon"}``, or
    None where there is no card or it names none. Read as data (size-limited); a mode that is not
    one of `ACTION_MODES`, or a horizon that is not a whole number >= 0, is a `CheckpointError`
    naming the file. The action mode is how the policy's output is read (a task setting, like the
    episode time), not a robot, backend or safety setting."""
    card = Path(path) / CARD
    if not card.is_file():
        return None
    data = read_json(card, error=CheckpointError)
    if not isinstance(data, dict) or data.get("action_mode") is None:
        return None
    return _checked_mode(data, card, "correct the card, or remove the key and give --action-mode")


def _checked_mode(data: dict, file: Path, fix: str) -> dict:
    """``{"action_mode", "delta_horizon"}`` from a card's or a recording's JSON (`data`, read from
    `file`), or a `CheckpointError` naming the file and `fix`: a mode that is not one of
    `ACTION_MODES`, or a horizon that is not a whole number >= 0 (1 where a delta mode names none),
    or one given with another mode."""
    mode = data.get("action_mode")
    if not isinstance(mode, str) or mode not in ACTION_MODES:
        raise CheckpointError(f"{file}: action_mode is {mode!r}, not one of {list(ACTION_MODES)}; {fix}")
    horizon = data.get("delta_horizon", 1 if mode == "delta" else 0)
    if isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 0 or (mode != "delta" and horizon):
        raise CheckpointError(f"{file}: delta_horizon is {horizon!r}: a whole number of steps >= 0, and only with "
                              f"action_mode 'delta'; {fix}")
    return {"action_mode": mode, "delta_horizon": horizon}


def recording_action_mode(path: Path) -> dict | None:
    """The action mode of the recording a LeRobot checkpoint was trained on, where
    lerobot-train's ``train_config.json`` (read as data) names a dataset root on disk: that
    dataset's ``meta/roboscope_actions.json`` (`roboscope datasets convert-actions` writes it), or
    rates for a recording without one (``meta/roboscope_episodes.jsonl`` but no actions file);
    ``{"action_mode", "delta_horizon", "root"}``, or None where no such dataset is on disk."""
    try:
        cfg = json.loads((Path(path) / "train_config.json").read_text())
        root = cfg["dataset"]["root"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if not isinstance(root, str):
        return None
    meta = Path(root) / "meta"
    if (meta / "roboscope_actions.json").is_file():
        file = meta / "roboscope_actions.json"
        data = read_json(file, error=CheckpointError)
        fix = "`roboscope datasets convert-actions` writes it: convert the recording again"
        return _checked_mode(data if isinstance(data, dict) else {}, file, fix) | {"root": root}
    if (meta / "roboscope_episodes.jsonl").is_file():  # a recording: the rate actions it was recorded with
        return {"action_mode": "rate", "delta_horizon": 0, "root": root}
    return None


def resolve_action_mode(policy: str, action_mode: str | None = None, delta_horizon: int | None = None,
                        flag: str = "--action-mode") -> dict:
    """The action mode `policy` runs in: ``{"action_mode", "delta_horizon", "action_mode_from"}``.

    - The scripted expert and a stable-baselines3 baseline command rates (a baseline runs on its
      own env): another `action_mode` is a `ValueError`.
    - A LeRobot checkpoint: what it says of itself, its card's ``action_mode`` (`card_action_mode`)
      or, where its training dataset is on disk, that dataset's (`recording_action_mode`); the
      two must agree. A given `action_mode` (``--action-mode``) that differs from what the
      checkpoint says is a `ValueError` naming both: a policy trained on absolute targets read as
      rates (or the other way) moves the tools anywhere. Given where the checkpoint says nothing,
      it is used; neither: rates (what `roboscope record` records).
    `delta_horizon` (delta only; None: the checkpoint's, else 1, `convert-actions`' default).
    `flag`: how the messages name the setting (lerobot-eval's plugin: its env_kwargs)."""
    if action_mode is not None and action_mode not in ACTION_MODES:
        raise ValueError(f"unknown action mode {action_mode!r}; choose one of {list(ACTION_MODES)}")
    if delta_horizon is not None:
        if isinstance(delta_horizon, bool) or not isinstance(delta_horizon, int | np.integer) or delta_horizon < 0:
            raise ValueError(f"--delta-horizon must be a whole number of steps >= 0, got {delta_horizon!r}")
        if delta_horizon and action_mode not in (None, "delta"):
            raise ValueError(f"--delta-horizon is for --action-mode delta, not {action_mode}")
    if policy == "expert" or is_saved_baseline(policy):
        who = ("the scripted expert" if policy == "expert"
               else f"{policy} (a stable-baselines3 baseline, on its own env)")
        if action_mode not in (None, "rate"):
            raise ValueError(f"{who} commands rates; {flag} {action_mode} is for a LeRobot checkpoint trained "
                             "on converted actions: leave it out")
        return {"action_mode": "rate", "delta_horizon": 0, "action_mode_from": "expert" if policy == "expert"
                else "baseline"}
    path = Path(policy)
    card = card_action_mode(path) if (path / "config.json").is_file() else None
    rec = recording_action_mode(path) if (path / "config.json").is_file() else None
    if card and rec and (card["action_mode"], card["delta_horizon"]) != (rec["action_mode"], rec["delta_horizon"]):
        raise CheckpointError(f"{path / CARD} says action_mode {card['action_mode']!r} (horizon {card['delta_horizon']}"
                              f"), but the dataset it was trained on, {rec['root']}, holds {rec['action_mode']!r} "
                              f"actions (horizon {rec['delta_horizon']}); correct the card")
    own, where = (card, f"the checkpoint's ({path / CARD})") if card else (
        (rec, f"its training dataset's ({rec['root']})") if rec else (None, ""))
    if own is not None:
        if action_mode is not None and (action_mode != own["action_mode"] or (
                action_mode == "delta" and delta_horizon is not None and delta_horizon != own["delta_horizon"])):
            given = action_mode + (f" (horizon {delta_horizon})" if delta_horizon is not None else "")
            mine = own["action_mode"] + (f" (horizon {own['delta_horizon']})" if own["action_mode"] == "delta" else "")
            raise ValueError(f"{path} was trained on {mine} actions, as {where} says, not {given}: leave out "
                             f"{flag} (or give {flag} {own['action_mode']})")
        return {"action_mode": own["action_mode"], "delta_horizon": own["delta_horizon"],
                "action_mode_from": "checkpoint" if card else "training dataset"}
    if action_mode is None:
        return {"action_mode": "rate", "delta_horizon": 0, "action_mode_from": "default"}
    horizon = (1 if delta_horizon is None else int(delta_horizon)) if action_mode == "delta" else 0
    return {"action_mode": action_mode, "delta_horizon": horizon, "action_mode_from": "given"}


def episode_steps(env, episode_time_s: float | None) -> int | None:
    """The steps an episode is cut off at for `episode_time_s` (None: the task's own cut-off)."""
    return None if episode_time_s is None else max(1, round(episode_time_s / env.unwrapped.dt))


def run_episode(env, act, reset, seed: int, max_steps: int | None = None, on_step=None) -> tuple[dict, int]:
    """One evaluation episode with seed `seed`: its row of `evaluate`'s ``episodes_detail`` and its
    steps. Every episode, in one process or on a Ray worker, is run by this function; `on_step(n)`
    (optional) is called after each step."""
    obs, info = env.reset(seed=seed)
    reset()
    n = 0
    while True:
        obs, _, term, trunc, info = env.step(act(obs))
        n += 1
        if on_step is not None:
            on_step(n)
        if max_steps is not None and n >= max_steps and not term:
            trunc = True  # --episode-time: cut off here, as the task's TimeLimit would at its cut-off
        if term or trunc:
            break
    row = {"seed": seed, "success": bool(info["is_success"]), "time_s": info["time"],
           "truncated": bool(trunc), "safety_stop": info.get("safety_stop", {}).get("rule", ""),
           **info["metrics"]}
    return row, n


def summarize(task: str, policy: str, task_kwargs: dict, episode_time_s: float | None, seed: int, rows: list[dict],
              steps_per_second: float) -> dict:
    """`evaluate`'s result from its episodes' rows (in seed order); everything in it but
    ``steps_per_second`` follows from the rows, wherever they were run."""
    keys = [k for k in rows[0] if k not in ("seed", "success", "truncated", "safety_stop")]
    successes = sum(bool(r["success"]) for r in rows)
    return {
        "task": task,
        "env_id": REGISTRY[task].gym_id,
        "policy": policy,
        "task_kwargs": task_kwargs,
        "episode_time_s": episode_time_s,
        "seed": seed,
        "episodes": len(rows),
        "success_rate": float(np.mean([r["success"] for r in rows])),
        "successes": successes,
        #: the 95 % Wilson score interval of the success rate (`policies.sb3.wilson`)
        "success_ci95": list(wilson(successes, len(rows))),
        #: episodes a measured violation ended (safety.measured), by rule
        "safety_stops": {rule: sum(r["safety_stop"] == rule for r in rows)
                         for rule in sorted({r["safety_stop"] for r in rows} - {""})},
        "mean": {k: float(np.mean([r[k] for r in rows])) for k in keys},
        "episodes_detail": rows,
        "steps_per_second": steps_per_second,
    }


def _baseline_agent(task: str, path: Path, task_kwargs: dict | None = None):
    """(env, act, reset) for a stable-baselines3 baseline saved by `policies.sb3.train`: its own env
    (the tools, velocities and task options it was trained with), the weights from safetensors."""
    loaded = load_policy(path)
    trained_on = resolve_task_name(loaded.spec["env_id"])
    if trained_on != task:
        raise ValueError(f"{path} was trained on {loaded.spec['env_id']} ({trained_on}), not on {task}: "
                         f"give --task {trained_on}")
    own = loaded.spec["env_kwargs"].get("task_kwargs") or {}
    if task_kwargs and task_kwargs != own:
        raise ValueError(f"{path} was trained with the task options {json.dumps(own)}, not {json.dumps(task_kwargs)}: "
                         "a baseline runs on its own env; leave out --task-kwargs")
    return loaded.env(), loaded.act, loaded.reset


def trained_on(path: Path) -> dict | None:
    """What the recording a LeRobot checkpoint was trained on says about its task, where
    lerobot-train's ``train_config.json`` (read as data) names a dataset root that is on disk with
    ``meta/roboscope_episodes.jsonl``: ``{"root", "tasks", "task_kwargs"}`` (the sets of task names
    and of task options, as JSON text, of its episodes); None where there is no such recording."""
    # deferred: the writer pulls in MuJoCo and Pinocchio (~0.4 s); importing this module stays light
    from roboscope_gym.dataset.writer import read_episode_info

    try:
        cfg = json.loads((path / "train_config.json").read_text())
        root = cfg["dataset"]["root"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if not isinstance(root, str) or not (Path(root) / "meta" / "roboscope_episodes.jsonl").is_file():
        return None
    info = read_episode_info(Path(root))
    return {"root": root, "tasks": sorted({i.get("task") for i in info} - {None}),
            "task_kwargs": sorted({json.dumps(i.get("task_kwargs") or {}, sort_keys=True) for i in info})}


def check_trained_on(path: Path, task: str, task_kwargs: dict) -> None:
    """A `ValueError` when the recording `path` was trained on (`trained_on`) is of another task,
    or of other task options, than the env it is about to be evaluated on."""
    rec = trained_on(path)
    if rec is None:
        return
    if rec["tasks"] and rec["tasks"] != [task]:
        raise ValueError(f"{path} was trained on {rec['root']}, a recording of {', '.join(rec['tasks'])}, not {task}: "
                         f"give --task {rec['tasks'][0]}")
    given = json.dumps(task_kwargs, sort_keys=True)
    if rec["task_kwargs"] and rec["task_kwargs"] != [given]:
        hint = ("its episodes differ" if len(rec["task_kwargs"]) > 1 else "leave out --task-kwargs"
                if rec["task_kwargs"] == ["{}"] else f"give --task-kwargs '{rec['task_kwargs'][0]}'")
        raise ValueError(f"{path} was trained on {rec['root']}, recorded with the task options "
                         f"{' / '.join(rec['task_kwargs'])}, not {given}: {hint}")


def _checkpoint_agent(gym_id: str, path: Path, task_kwargs: dict | None = None, action_mode: str = "rate",
                      delta_horizon: int = 0):
    """(env, act, reset) for a LeRobot policy checkpoint, loaded by `load_checkpoint` (LeRobot's
    own processor steps only, safetensors weights). The env is the one `roboscope record` records
    on, so the policy sees what it was trained on: `RoboScopeEnv` with pixels and agent_pos (for the
    goal task too, not its goal view), at the cameras and image size of the policy's inputs (from
    its config.json), or, for a policy with no image input, the state observation (nothing
    rendered); with `task_kwargs` (the task's options), behind a `TimeLimit` at the task's cut-off.
    Where the recording the checkpoint was trained on is on disk, its task and task options must
    be these (`check_trained_on`). The env takes `action_mode` actions (`delta_horizon` for delta):
    what the policy outputs (`resolve_action_mode` says which)."""
    # deferred: the env pulls in MuJoCo and Pinocchio (~0.4 s), only where a checkpoint is run
    from roboscope_gym.envs.base import RoboScopeEnv

    if not (path / "config.json").exists():
        raise ValueError(f"unknown policy {str(path)!r}: give 'expert' (the scripted oracle), a LeRobot checkpoint "
                         "folder (lerobot-train's .../pretrained_model, with a config.json) or a baseline's folder "
                         "(baseline.json and policy.safetensors, from a script in policies/)")
    task = resolve_task_name(gym_id)
    task_kwargs = dict(task_kwargs or {})
    ckpt = load_checkpoint(path)
    check_trained_on(path, task, task_kwargs)
    features = ckpt.cfg.input_features
    images = {k: tuple(f.shape) for k, f in features.items() if k.startswith("observation.images.")}
    cams = [k.split(".")[-1] for k in images]
    if cams:
        if len(set(images.values())) > 1:  # the env renders every camera at one size
            raise ValueError(f"{path / 'config.json'}: the image features have different shapes {images}; the env "
                             "renders every camera at one size")
        first = next(iter(images))
        try:
            inner = RoboScopeEnv(task, obs_type="pixels_agent_pos", cameras=tuple(cams),
                                 image_size=(int(images[first][1]), int(images[first][2])),
                                 task_kwargs=task_kwargs or None, action_mode=action_mode,
                                 delta_horizon=delta_horizon)
        except ValueError as e:  # a camera the twin lacks, an image size the renderer cannot make
            raise ValueError(f"{path / 'config.json'}: input feature {first!r} {list(images[first])}: {e}") from None
    else:  # a state-based policy: no camera to render
        inner = RoboScopeEnv(task, obs_type="state", cameras=(), task_kwargs=task_kwargs or None,
                             action_mode=action_mode, delta_horizon=delta_horizon)
    env = TimeLimit(inner, inner.max_episode_steps)
    try:
        dev = lerobot_policy_device(inner, ckpt)
    except BaseException:
        env.close()
        raise
    return env, dev.policy, dev.reset


def run(task: str, policy: str, episodes: int, seed: int, out: Path | None, console=None,
        task_kwargs: dict | None = None, episode_time_s: float | None = None, evaluator=None,
        torch_threads: int | None = TORCH_THREADS, action_mode: str | None = None,
        delta_horizon: int | None = None) -> dict:
    """Evaluate, show the progress over the episodes, print the summary and write the JSON.
    `evaluator`: what runs the episodes, with `evaluate`'s arguments and result (default: `evaluate`,
    in this process; `roboscope eval --ray` passes `distributed.evaluate.evaluate`, which runs them on
    Ray workers with the same result).

    - Without `episode_time_s`, a LeRobot checkpoint whose ``roboscope.json`` records the episode
      time its figures were evaluated at (`checkpoint.recorded_episode_time`) runs at that time,
      and the output says so; the result's ``episode_time_from`` says where the time came from
      ("given", "checkpoint" or "task cut-off").
    - With `out`, every episode's row is appended to ``<results>.episodes.jsonl`` beside the final
      JSON as it ends (flushed and synced: a killed eval leaves the episodes done), after a first
      line that says what runs, and the summary is its last line.
    - On a terminal a progress bar; otherwise (a log, a pipe) one plain line per episode."""
    console = console or Console()
    gym_id = REGISTRY[resolve_task_name(task)].gym_id  # an unknown task fails before the folder below is made
    path = None if out is None else out / f"eval_{gym_id.split('/')[-1]}_{policy_label(policy)}.json"
    if out is not None and path is not None:  # before the episodes, which may take long: a bad --out loses nothing
        out.mkdir(parents=True, exist_ok=True)
        if path.is_dir():
            raise ValueError(f"{path} is a folder: the results file cannot be written there; give another --out")
    time_from = "given"
    if episode_time_s is None and policy != "expert" and (Path(policy) / "config.json").is_file():
        episode_time_s = recorded_episode_time(Path(policy))
        if episode_time_s is not None:
            time_from = "checkpoint"
            console.print(f"episode time {episode_time_s:g} s: the checkpoint's own evaluation time "
                          f"({Path(policy) / 'roboscope.json'}); give --episode-time to change it")
    if episode_time_s is None:
        time_from = "task cut-off"
    mode = resolve_action_mode(policy, action_mode, delta_horizon)  # a mismatch is refused before any episode
    if mode["action_mode_from"] in ("checkpoint", "training dataset"):
        horizon = f", horizon {mode['delta_horizon']}" if mode["action_mode"] == "delta" else ""
        console.print(f"action mode {mode['action_mode']}{horizon}: the {mode['action_mode_from']}'s own")
    log = None if path is None else EpisodeLog(path.with_suffix(".episodes.jsonl"), {
        "task": resolve_task_name(task), "env_id": gym_id, "policy": policy, "episodes": episodes, "seed": seed,
        "task_kwargs": dict(task_kwargs or {}), "episode_time_s": episode_time_s, "episode_time_from": time_from,
        **mode})
    done = [0]

    def line(row: dict) -> None:  # a plain progress line where no progress bar can be drawn
        done[0] += 1
        end = ("success" if row["success"] else f"safety stop {row['safety_stop']}" if row["safety_stop"]
               else "cut off" if row["truncated"] else "ended")
        console.print(f"episode {done[0]}/{episodes} (seed {row['seed']}): {end}, {row['time_s']:.1f} s",
                      highlight=False)
        console.file.flush()  # a log or a pipe is block-buffered: each line out as its episode ends

    try:
        with Progress(console=console, transient=True, disable=not console.is_terminal) as bar:
            t = bar.add_task(f"{policy} on {task}", total=episodes)

            def progress(row: dict) -> None:
                if console.is_terminal:
                    bar.advance(t)
                else:
                    line(row)
                if log is not None:
                    log.episode(row)

            res = (evaluator or evaluate)(task, policy, episodes, seed, progress=progress, task_kwargs=task_kwargs,
                                          episode_time_s=episode_time_s, torch_threads=torch_threads,
                                          action_mode=mode["action_mode"], delta_horizon=mode["delta_horizon"])
        res["episode_time_from"] = time_from
        if log is not None:
            log.summary(res)
    finally:
        if log is not None:
            log.close()
    cut = {"given": "", "checkpoint": " (the checkpoint's)"}.get(time_from, "")
    options = (f", task options {json.dumps(res['task_kwargs'])}" if res["task_kwargs"] else "") + (
        f", {mode['action_mode']} actions" if mode["action_mode"] != "rate" else "") + (
        f", episodes cut off at {episode_time_s:g} s{cut}" if episode_time_s is not None else "")
    table = Table(title=f"{policy_label(policy)} on {res['env_id']}{options}: {episodes} seeded episodes "
                        f"(seeds {seed}..{seed + episodes - 1})")
    table.add_column("metric")
    table.add_column("value", justify="right")
    lo, hi = res["success_ci95"]
    table.add_row("success rate", f"{res['success_rate']:.1%} ({res['successes']} of {episodes}; 95% CI "
                                  f"{lo:.1%}-{hi:.1%}, Wilson)")
    stops = sum(res["safety_stops"].values())
    table.add_row("ended by a safety stop",
                  f"{stops}" + (f" ({', '.join(f'{k} {n}' for k, n in res['safety_stops'].items())})" if stops else ""))
    for k, v in res["mean"].items():
        table.add_row(f"mean {k}", f"{v:.4g}")
    table.add_row("env steps / s", f"{res['steps_per_second']:.0f}")
    if "ray" in res:
        table.add_row("Ray workers", f"{res['ray']['workers']} ({res['ray']['address']})")
    console.print(table)
    if "ray" in res:
        console.print(res["ray"]["retry_text"])
    if path is not None:
        write_json(path, res)
        console.print(f"wrote {path} (and each episode as it ended: {path.with_suffix('.episodes.jsonl').name})")
    return res


class EpisodeLog:
    """`roboscope eval`'s JSON-lines file: a first line that says what runs (``"kind": "start"``),
    one line per episode as it ends (``"kind": "episode"``, its row of ``episodes_detail``), and the
    summary (``"kind": "summary"``: the final JSON without ``episodes_detail``); each line written,
    flushed and synced, so a killed eval leaves every finished episode. A new run replaces the file."""

    def __init__(self, path: Path, start: dict):
        self.path = path
        self._f = path.open("w", encoding="utf-8")
        self._write({"kind": "start", **start})

    def _write(self, record: dict) -> None:
        self._f.write(json.dumps(jsonable(record), allow_nan=False) + "\n")
        self._f.flush()
        os.fsync(self._f.fileno())

    def episode(self, row: dict) -> None:
        self._write({"kind": "episode", **row})

    def summary(self, res: dict) -> None:
        self._write({"kind": "summary", **{k: v for k, v in res.items() if k != "episodes_detail"}})

    def close(self) -> None:
        self._f.close()


def policy_label(policy: str) -> str:
    """A short name for a policy in file names and titles: "expert", or a checkpoint's training
    run and step (``outputs/act_peg/checkpoints/last/pretrained_model`` -> ``act_peg-last``)."""
    if policy == "expert":
        return policy
    parts = Path(policy).resolve().parts
    if "checkpoints" in parts:
        i = len(parts) - 1 - parts[::-1].index("checkpoints")
        run = parts[i - 1] if i > 0 else "run"
        step = parts[i + 1] if i + 1 < len(parts) else ""
        return f"{run}-{step}" if step else run
    p = Path(policy).resolve()
    return (p.parent.name if p.name == "pretrained_model" else p.name) or "checkpoint"
