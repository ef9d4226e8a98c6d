"""LeRobot ACT and diffusion baselines trained on the scripted expert's recordings: success rate
against the number of demonstrations.

For one task (and its options) and one policy type, for each demonstration count N:

1. the expert's recording (`roboscope record --device expert --no-camera`, state only: the
   observation.state and observation.environment_state a state-based policy reads) is made once,
   or reused, or topped up with `--resume` to the largest N;
2. a training copy of it with only the columns a policy reads (observation.state,
   observation.environment_state, action; LeRobot's `remove_feature`) is made once: LeRobot's
   loader reads every column of a frame it samples, and the recordings' ~50 (safety events per
   tick, assessment figures) made each training sample ~0.3 s instead of ~7 ms here;
3. `lerobot-train` trains on its first N episodes (`--dataset.episodes='[0,...,N-1]'`), offline on
   the CPU, a model sized for it; its log is ``<run>/train.log`` and its checkpoint
   ``<run>/train/checkpoints/last/pretrained_model``;
4. `roboscope eval` runs the checkpoint over `--eval-episodes` seeded episodes, seeds from
   `--eval-seed` (1 000 000: disjoint from the recording's 0, 1, ...), into ``<run>/eval/``.

With ``--action-mode absolute`` (or delta) the recording is first converted once into
``<data>_absolute`` (`roboscope datasets convert-actions`: each frame's action the tools' targets in
port coordinates), the training copy is made of that, and eval runs the env in that mode (the
checkpoint's card, ``roboscope.json``, records it, so a later `roboscope eval` does too). With
``--variants n1 te0.01 ...`` (ACT) each inference setting (k actions of each chunk executed, or
temporal ensembling) is evaluated on ``--select-episodes`` episodes from ``--select-seed``
(2 000 000), the best one (most successes, then most progress) is evaluated on the evaluation seeds
and carded: the evaluation seeds choose nothing.

Then ``<out>/table.json`` and ``<out>/success_vs_demos.png`` are written from every run's eval
JSON under `--out` (several calls, one per task and policy, add up into one table and plot):
success rate with its 95 % Wilson interval against N, one line per policy and task.

    uv run python policies/lerobot_demos_sweep.py --task TargetTouch-v1 --policy act --demos 10 25 50 100 --steps 1000

``--save-every K`` keeps a checkpoint every K steps besides the last (``<run>/train/checkpoints/<step>``,
to evaluate by hand; the run evaluates the last); ``--num-workers 1`` loads the next batch in a
process of its own while the model updates (on 2 cores the loader took about as much CPU as the
update).

Normalisation statistics: lerobot-train takes them from the dataset's ``meta/stats.json``, which
covers all its recorded episodes, also those left out by ``--dataset.episodes``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

POLICIES = ("act", "diffusion")
#: training and evaluation seeds: the recording's episodes use 0, 1, ..., the evaluation these on
EVAL_SEED = 1_000_000
#: the seeds the inference settings (`--variants`) are chosen on: never the evaluation's
SELECT_SEED = 2_000_000
#: action modes a policy can be trained on (`roboscope datasets convert-actions` makes the copy)
ACTION_MODES = ("rate", "absolute", "delta")
#: ACT's inference settings (`--variants`), each a change of the checkpoint's config.json:
#: re-planning every step (n1), executing k actions of each chunk (n<k>), or temporal ensembling
#: of the overlapping chunks with weight exp(-coeff * i) (te<coeff>, n_action_steps 1)
#: the offline flags of the README's recipe (no download, no Weights & Biases, no upload, CPU)
OFFLINE = ["--policy.device=cpu", "--policy.push_to_hub=false", "--wandb.enable=false"]
#: small models for the CPU. ACT: no VAE (the expert is deterministic), no backbone (no image), a
#: chunk of 20 actions predicted and the first executed, re-planned every step (n_action_steps=1:
#: on 10 selection episodes, seeds 2 000 000-2 000 009, a 5000-step policy touched 1.8 targets per
#: episode this way and succeeded in 1, against 1.7 and 0 with 5 steps executed per chunk and 0.3 and
#: 0 with all 20; see policies/README.md).
#: Diffusion: a 2-level U-Net, 16-step horizon, DDIM with 10 denoising steps at inference.
#: Both: the environment state normalised too. LeRobot's default `normalization_mapping` names
#: VISUAL, STATE and ACTION only, so an ENV feature passes as it is (IDENTITY): target and tip
#: positions in metres, whose millimetre differences the policy must tell apart.
POLICY_FLAGS = {
    "act": ["--policy.type=act", "--policy.pretrained_backbone_weights=null", "--policy.dim_model=128",
            "--policy.n_heads=4", "--policy.dim_feedforward=512", "--policy.n_encoder_layers=2",
            "--policy.n_decoder_layers=1", "--policy.chunk_size=20", "--policy.n_action_steps=1",
            "--policy.use_vae=false",
            '--policy.normalization_mapping={"VISUAL":"MEAN_STD","STATE":"MEAN_STD","ENV":"MEAN_STD","ACTION":"MEAN_STD"}'],
    "diffusion": ["--policy.type=diffusion", "--policy.down_dims=[64,128]", "--policy.diffusion_step_embed_dim=64",
                  "--policy.n_obs_steps=2", "--policy.horizon=16", "--policy.n_action_steps=8",
                  "--policy.drop_n_last_frames=7", "--policy.noise_scheduler_type=DDIM",
                  "--policy.num_inference_steps=10",
                  '--policy.normalization_mapping={"VISUAL":"MEAN_STD","STATE":"MIN_MAX","ENV":"MIN_MAX","ACTION":"MIN_MAX"}'],
}
#: the columns a state-based policy reads (LeRobot adds its index columns)
TRAIN_COLUMNS = ("observation.state", "observation.environment_state", "action")
LEROBOT_COLUMNS = ("timestamp", "frame_index", "episode_index", "index", "task_index")
#: the metric that shows partial progress, per task (the table keeps every mean metric)
PROGRESS_METRIC = {"target_touch": "targets_touched", "peg_transfer": "transfers_done"}


def exe(name: str) -> str:
    """An executable of this Python's environment (roboscope, lerobot-train)."""
    path = Path(sys.executable).with_name(name)
    return str(path) if path.exists() else name


def slug(task: str, task_kwargs: dict) -> str:
    """A folder name for a task and its options: ``target_touch``, ``peg_transfer_n_objects-1_round_trip-False``."""
    from roboscope_gym.tasks import resolve_task_name

    extra = "_".join(f"{k}-{v}" for k, v in sorted(task_kwargs.items()))
    return resolve_task_name(task) + (f"_{extra}" if extra else "")


def child_env() -> dict:
    """The environment of the commands run here: offline, headless, and one thread each (this
    runs beside other work on few cores: more threads than cores only wait for each other)."""
    return {**os.environ, "HF_HUB_OFFLINE": "1", "HF_DATASETS_OFFLINE": "1", "WANDB_MODE": "disabled",
            "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")}


def run_logged(cmd: list[str], log: Path, on_line=None) -> float:
    """Run `cmd`, its output into `log` (and each line to `on_line`); its wall time (s). A failure
    raises with the log's tail."""
    log.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    with open(log, "w") as f:
        f.write("$ " + shlex.join(cmd) + "\n")
        f.flush()
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=child_env(), text=True,
                                bufsize=1)
        for line in proc.stdout:
            f.write(line)
            if on_line is not None:
                on_line(line)
        rc = proc.wait()
    wall = time.perf_counter() - t0
    if rc != 0:
        tail = log.read_text()[-3000:]
        raise RuntimeError(f"{cmd[0]} failed (exit {rc}); its log is {log}:\n{tail}")
    return wall


# --- 1, 2: the recording and its training copy ------------------------------------------------------

def record_command(task: str, task_kwargs: dict, root: Path, episodes: int, resume: bool,
                   dart: float | None = None) -> list[str]:
    cmd = [exe("roboscope"), "record", "--task", task, "--device", "expert", "--episodes", str(episodes),
           "--no-camera", "--root", str(root)]
    if task_kwargs:
        cmd += ["--task-kwargs", json.dumps(task_kwargs)]
    if dart:
        cmd += ["--dart", repr(dart)]
    return cmd + (["--resume"] if resume else [])


def top_up_dart(info: list[dict], root: Path, episodes: int) -> float | None:
    """The DART noise that topping up the recording at `root` (episodes `info`) to `episodes` must
    record with: the one its episodes were recorded with (None: clean), so that the new episodes are
    of the same kind. A recording that holds DAgger rollouts or episodes of different noise is
    refused: appending the clean expert would mix a kind of demonstration into it silently."""
    if any("dagger" in (i.get("labels") or {}) for i in info):
        raise SystemExit(f"{root} holds DAgger rollouts and {len(info)} episodes, fewer than the {episodes} asked for: "
                         "the sweep cannot top it up (give --demos up to its size, or record more with "
                         "`roboscope record --device policy --dagger` and `roboscope datasets merge`)")
    darts = {(i.get("labels") or {}).get("dart_sigma") for i in info}
    if len(darts) > 1:
        raise SystemExit(f"{root} mixes episodes of DART noise {sorted(darts, key=str)}: the sweep cannot tell which "
                         f"to top it up with to {episodes} (give --demos up to its size, {len(info)})")
    return darts.pop() if darts else None


def ensure_recording(task: str, task_kwargs: dict, root: Path, episodes: int, say) -> dict:
    """The expert's recording at `root` with at least `episodes` episodes of `task` with
    `task_kwargs`: recorded, or topped up, or reused as it is. Returns what was done."""
    from roboscope_gym.dataset.writer import read_episode_info
    from roboscope_gym.tasks import resolve_task_name

    name = resolve_task_name(task)
    have = 0
    if root.exists():
        info = read_episode_info(root)
        tasks = {i.get("task") for i in info}
        options = {json.dumps(i.get("task_kwargs") or {}, sort_keys=True) for i in info}
        if info and (tasks != {name} or options != {json.dumps(task_kwargs, sort_keys=True)}):
            raise SystemExit(f"{root} holds {sorted(tasks)} episodes with the options {sorted(options)}, not {name} "
                             f"with {json.dumps(task_kwargs)}: give another --data")
        # the expert's own episodes, or a policy's labelled with the expert's command (`record --dagger`)
        if any(i.get("device") != "expert" and "dagger" not in (i.get("labels") or {}) for i in info):
            raise SystemExit(f"{root} holds episodes whose actions are not the scripted expert's (a person's, or a "
                             "policy's without --dagger): give another --data")
        have = len(info)
    if have >= episodes:
        say(f"reusing {root}: {have} episodes with the expert's actions (seeds {info[0]['seed']}..{info[-1]['seed']})")
        return {"root": str(root), "recorded_now": 0, "episodes": have, "wall_s": 0.0}
    dart = top_up_dart(info, root, episodes) if have else None
    cmd = record_command(task, task_kwargs, root, episodes - have, resume=have > 0, dart=dart)
    say(f"recording {episodes - have} expert episode(s) into {root}" + (f" (after its {have})" if have else "")
        + f": {shlex.join(cmd)}")
    from roboscope_gym.cli import app

    t0 = time.perf_counter()  # that command, run by `roboscope`'s own code in this process
    code = app(cmd[1:], prog_name="roboscope", standalone_mode=False)
    if code:  # a refusal, printed on stderr as "error: ..."
        raise SystemExit(f"`{shlex.join(cmd)}` failed (exit status {code})")
    return {"root": str(root), "recorded_now": episodes - have, "episodes": episodes,
            "wall_s": round(time.perf_counter() - t0, 1), "command": shlex.join(cmd)}


def converted_copy(root: Path, mode: str, say) -> Path:
    """``<root>_<mode>``: the recording at `root` with its actions in `mode` (`roboscope datasets
    convert-actions`, in this process: `dataset.convert.convert_actions`, delta with horizon 1), made
    once and remade when `root` has more episodes than the copy; `root` itself for rates."""
    if mode == "rate":
        return root
    from roboscope_gym.dataset.convert import convert_actions
    from roboscope_gym.dataset.writer import read_episode_info

    dst = root.with_name(f"{root.name}_{mode}")
    n = len(read_episode_info(root))
    if dst.exists():
        if (dst / "meta" / "roboscope_episodes.jsonl").exists() and len(read_episode_info(dst)) == n:
            return dst
        set_aside(dst, n, say)
    say(f"converting {root}'s {n} episodes to {mode} actions into {dst} (roboscope datasets convert-actions)")
    return build_atomically(dst, lambda tmp: convert_actions(root, mode, tmp), say)


def set_aside(dst: Path, n: int, say) -> None:
    """Move a derived copy that is out of date (fewer episodes than its recording's `n`) or
    incomplete out of the way, to ``<dst>.old-<k>`` (k: the first free number), rather than delete
    it: another sweep may be training from it now."""
    k = 1
    while (old := dst.with_name(f"{dst.name}.old-{k}")).exists():
        k += 1
    dst.rename(old)
    say(f"{dst} is out of date or incomplete (its recording has {n} episodes): set aside as {old}")


def build_atomically(dst: Path, build, say) -> Path:
    """`build(tmp)` writes the copy into a fresh folder beside `dst`, which is then renamed to
    `dst` in one step: a sweep running beside this one (ACT and diffusion on one recording) sees
    either no copy or a whole one. Where the other sweep's copy landed first, it is used and this
    one's own folder (made by this call, so provably its own) is removed."""
    tmp = dst.with_name(f"{dst.name}.building-{os.getpid()}")
    build(tmp)
    try:
        tmp.rename(dst)
    except OSError:  # dst exists: another sweep made the same copy meanwhile
        if not (dst / "meta" / "info.json").exists():
            raise
        say(f"{dst} was made by another sweep meanwhile: using it")
        shutil.rmtree(tmp)
    return dst


def training_copy(root: Path, say) -> Path:
    """``<root>_train``: `root` with only `TRAIN_COLUMNS` (and LeRobot's index columns), made with
    LeRobot's `remove_feature`, plus the recording's ``meta/roboscope_episodes.jsonl`` (the task and
    its options: `roboscope eval` checks a checkpoint against them). Remade when `root` has more
    episodes than the copy."""
    from lerobot.datasets.dataset_tools import remove_feature
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from roboscope_gym.dataset.writer import read_episode_info
    from roboscope_gym.dataset.video import video_backend

    dst = root.with_name(root.name + "_train")
    n = len(read_episode_info(root))
    if dst.exists():
        info_file = dst / "meta" / "info.json"
        if info_file.exists() and json.loads(info_file.read_text()).get("total_episodes") == n:
            return dst
        set_aside(dst, n, say)
    say(f"making {dst}: {root}'s {n} episodes with the columns {', '.join(TRAIN_COLUMNS)} only")

    def build(tmp: Path) -> None:
        src = LeRobotDataset(f"local/{root.name}", root=root, video_backend=video_backend())
        drop = [k for k in src.meta.features if k not in TRAIN_COLUMNS + LEROBOT_COLUMNS]
        remove_feature(src, drop, output_dir=tmp, repo_id=f"local/{dst.name}")
        shutil.copy2(root / "meta" / "roboscope_episodes.jsonl", tmp / "meta" / "roboscope_episodes.jsonl")
        if (root / "meta" / "roboscope_actions.json").exists():  # converted actions: eval reads the mode here too
            shutil.copy2(root / "meta" / "roboscope_actions.json", tmp / "meta" / "roboscope_actions.json")

    return build_atomically(dst, build, say)


# --- 3, 4: training and evaluation -------------------------------------------------------------------

def train_command(policy: str, data: Path, demos: int, steps: int, batch_size: int, lr: float | None, seed: int,
                  out: Path, save_every: int | None = None, num_workers: int = 0) -> list[str]:
    cmd = [exe("lerobot-train"), f"--dataset.repo_id=local/{data.name}", f"--dataset.root={data}",
           "--dataset.video_backend=pyav", f"--dataset.episodes={json.dumps(list(range(demos)), separators=(',', ':'))}",
           *POLICY_FLAGS[policy], *OFFLINE, f"--steps={steps}", f"--batch_size={batch_size}",
           f"--num_workers={num_workers}", f"--log_freq={max(1, steps // 20)}", f"--save_freq={save_every or steps}",
           f"--seed={seed}", f"--output_dir={out}"]
    if lr is not None:
        cmd.append(f"--policy.optimizer_lr={lr}")
    return cmd


def eval_command(task: str, task_kwargs: dict, ckpt: Path, episodes: int, seed: int, episode_time: float | None,
                 out: Path, action_mode: str = "rate") -> list[str]:
    cmd = [exe("roboscope"), "eval", "--task", task, "--policy", str(ckpt), "--episodes", str(episodes),
           "--seed", str(seed), "--out", str(out)]
    if action_mode != "rate":
        cmd += ["--action-mode", action_mode]
    if task_kwargs:
        cmd += ["--task-kwargs", json.dumps(task_kwargs)]
    if episode_time is not None:
        cmd += ["--episode-time", f"{episode_time:g}"]
    return cmd


def wilson(k: int, n: int) -> tuple[float, float]:
    from roboscope_gym.policies.sb3 import wilson as w

    return w(k, n)


def write_card(ckpt: Path, ev: dict, train_command: str, versions: dict, extra: dict | None = None) -> Path:
    """The checkpoint's card (``roboscope.json`` beside its files, `roboscope_gym.checkpoint.CARD`):
    its task and task options, the action mode it was trained on (which `roboscope eval` runs it
    in), how it was trained, its evaluation (the episode time included, which `roboscope eval` then
    takes by default) and the versions of the libraries that made it; `extra`: more keys."""
    from roboscope_gym.checkpoint import CARD

    n = ev["episodes"]
    k = sum(bool(e["success"]) for e in ev["episodes_detail"])
    card = {"task": ev["env_id"].split("/", 1)[1], "task_kwargs": ev.get("task_kwargs") or {},
            "action_mode": ev.get("action_mode", "rate"), **(extra or {}), "train_command": train_command,
            "evaluation": {"episodes": n, "seeds": [ev["seed"], ev["seed"] + n - 1],
                           "episode_time_s": ev.get("episode_time_s"), "successes": k,
                           "success_rate": ev["success_rate"], "ci95": list(wilson(k, n)), "mean": ev["mean"]},
            "versions": versions}
    path = ckpt / CARD
    path.write_text(json.dumps(card, indent=2))
    return path


def parse_variant(name: str) -> dict:
    """An ACT inference setting (`--variants`) as config.json changes: ``n<k>`` executes k actions
    of each predicted chunk before predicting again (n1: re-plans every step); ``te<coeff>`` re-plans
    every step and executes the temporal ensemble of the overlapping chunks (ACT's
    `temporal_ensemble_coeff`: weights exp(-coeff * i), i = 0 for the oldest prediction)."""
    m = re.fullmatch(r"n(\d+)|te(\d*\.?\d+)", name)
    if not m:
        raise SystemExit(f"unknown --variants entry {name!r}: give n<k> (k actions of each chunk) or te<coeff> "
                         "(temporal ensembling), e.g. n1 n5 te0.01")
    if m.group(1):
        return {"n_action_steps": int(m.group(1)), "temporal_ensemble_coeff": None}
    return {"n_action_steps": 1, "temporal_ensemble_coeff": float(m.group(2))}


def variant_checkpoint(ckpt: Path, name: str, dst: Path) -> Path:
    """A copy of the checkpoint folder `ckpt` at `dst` with the inference setting `name`
    (`parse_variant`) written into its config.json; the weights are the same."""
    if dst.exists():
        shutil.rmtree(dst)
    shutil.copytree(ckpt, dst)
    cfg = json.loads((dst / "config.json").read_text())
    change = parse_variant(name)
    if change["n_action_steps"] > cfg.get("chunk_size", change["n_action_steps"]):
        raise SystemExit(f"--variants {name}: more actions than the chunk ({cfg.get('chunk_size')})")
    cfg.update(change)
    (dst / "config.json").write_text(json.dumps(cfg, indent=4))
    return dst


def run_eval(args, ckpt: Path, episodes: int, seed: int, out: Path, progress) -> tuple[dict, float]:
    """`roboscope eval` of `ckpt` (in this process, the same code) into `out`: its JSON and wall time."""
    from roboscope_gym.policies import evaluate

    t0 = time.perf_counter()
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    evaluate.run(args.task, str(ckpt), episodes, seed, out, console=progress.console,
                 task_kwargs=args.task_kwargs or None, episode_time_s=args.episode_time,
                 action_mode=args.action_mode)
    files = sorted(out.glob("eval_*.json"))
    if len(files) != 1:
        raise RuntimeError(f"expected one eval JSON in {out}, found {[f.name for f in files]}")
    return json.loads(files[0].read_text()) | {"_file": str(files[0])}, time.perf_counter() - t0


def run_one(args, policy: str, demos: int, data: Path, run_dir: Path, progress, bar) -> dict:
    """Train and evaluate one (policy, N); a finished run (its ``run.json``) with the same commands
    and settings is reused, and a finished training (``train.json``) with the same command too.
    With `args.variants` (ACT), each inference setting is evaluated on `args.select_episodes`
    selection episodes (seeds from `args.select_seed`) and the best (most successes, then the most
    progress) is the one evaluated on the evaluation seeds and carded."""
    train_out = run_dir / "train"
    ckpt = train_out / "checkpoints" / "last" / "pretrained_model"
    tcmd = train_command(policy, data, demos, args.steps, args.batch_size, args.lr, args.train_seed, train_out,
                         args.save_every, args.num_workers)
    variants = list(args.variants or []) if policy == "act" else []
    settings = {"eval_episodes": args.eval_episodes, "eval_seed": args.eval_seed, "episode_time": args.episode_time,
                "action_mode": args.action_mode, "variants": variants, "select_seed": args.select_seed,
                "select_episodes": args.select_episodes}
    record = run_dir / "run.json"
    if record.exists():
        old = json.loads(record.read_text())
        if old.get("train_command") == shlex.join(tcmd) and old.get("settings") == settings:
            progress.update(bar, completed=2, description=f"{policy} N={demos}: reused {record}")
            return old
    trained = run_dir / "train.json"
    if trained.exists() and ckpt.exists() and json.loads(trained.read_text()).get("train_command") == shlex.join(tcmd):
        train_wall = json.loads(trained.read_text())["train_wall_s"]
        progress.console.print(f"{policy} N={demos}: reusing the training in {train_out}")
    else:
        if train_out.exists():
            shutil.rmtree(train_out)  # an unfinished or different run: lerobot-train refuses an existing folder
        progress.update(bar, description=f"{policy} N={demos}: training", completed=0)

        def on_line(line: str) -> None:
            m = re.search(r"\bstep:(\d+)(K?)\b", line)
            if m:
                step = int(m.group(1)) * (1000 if m.group(2) else 1)
                progress.update(bar, completed=min(step / args.steps, 1.0),
                                description=f"{policy} N={demos}: training, step {step}/{args.steps}")

        train_wall = run_logged(tcmd, run_dir / "train.log", on_line)
        trained.write_text(json.dumps({"train_command": shlex.join(tcmd), "train_wall_s": round(train_wall, 1)}))
    chosen, selection, select_wall = ckpt, [], 0.0
    if variants:
        for name in variants:
            progress.update(bar, description=f"{policy} N={demos}: {name} on {args.select_episodes} selection episodes")
            vckpt = variant_checkpoint(ckpt, name, run_dir / "variants" / name / "pretrained_model")
            ev, wall = run_eval(args, vckpt, args.select_episodes, args.select_seed,
                                run_dir / "variants" / name / "eval", progress)
            select_wall += wall
            key = PROGRESS_METRIC.get(ev["task"])
            selection.append({"variant": name, "successes": ev["successes"], "episodes": ev["episodes"],
                              "progress": ev["mean"].get(key) if key else None, "eval_json": ev["_file"],
                              "checkpoint": str(vckpt), "wall_s": round(wall, 1)})
            progress.console.print(f"  selection {name}: {ev['successes']}/{ev['episodes']}"
                                   + (f", {key} {ev['mean'][key]:.2f}" if key else ""))
        best = max(selection, key=lambda r: (r["successes"], r["progress"] or 0.0))
        chosen = Path(best["checkpoint"])
    progress.update(bar, completed=1, description=f"{policy} N={demos}: {args.eval_episodes} eval episodes")
    ecmd = eval_command(args.task, args.task_kwargs, chosen, args.eval_episodes, args.eval_seed, args.episode_time,
                        run_dir / "eval", args.action_mode)
    ev, eval_wall = run_eval(args, chosen, args.eval_episodes, args.eval_seed, run_dir / "eval", progress)
    from roboscope_gym.checkpoint import library_versions

    res = {"policy": policy, "demos": demos, "steps": args.steps, "batch_size": args.batch_size, "lr": args.lr,
           "train_seed": args.train_seed, "action_mode": args.action_mode, "train_wall_s": round(train_wall, 1),
           "eval_wall_s": round(eval_wall, 1), "select_wall_s": round(select_wall, 1),
           "inference": best["variant"] if variants else None, "selection": selection,
           "select_seeds": [args.select_seed, args.select_seed + args.select_episodes - 1] if variants else None,
           "checkpoint": str(chosen), "eval_json": ev["_file"], "train_log": str(run_dir / "train.log"),
           "train_command": shlex.join(tcmd), "eval_command": shlex.join(ecmd), "settings": settings,
           "versions": library_versions()}
    extra: dict = {"delta_horizon": ev["delta_horizon"]} if args.action_mode == "delta" else {}
    if variants:
        extra["inference"] = {"chosen": best["variant"], "on_selection_seeds": res["select_seeds"],
                              "selection": [{k: r[k] for k in ("variant", "successes", "episodes", "progress")}
                                            for r in selection]}
    write_card(chosen, {k: v for k, v in ev.items() if k != "_file"}, shlex.join(tcmd), res["versions"], extra)
    record.write_text(json.dumps(res, indent=2))
    progress.update(bar, completed=2, description=f"{policy} N={demos}: done")
    return res


# --- the table and the plot -------------------------------------------------------------------------

def collect(out: Path) -> list[dict]:
    """One row per run under `out` (``*/*/n*/run.json``), its figures read from its eval JSON."""
    rows = []
    for record in sorted(out.glob("*/*/n*/run.json")):
        run = json.loads(record.read_text())
        ev = json.loads(Path(run["eval_json"]).read_text())
        n = ev["episodes"]
        k = sum(bool(e["success"]) for e in ev["episodes_detail"])
        lo, hi = wilson(k, n)
        progress_key = PROGRESS_METRIC.get(ev["task"])
        rows.append({
            "task": ev["task"], "env_id": ev["env_id"], "task_kwargs": ev.get("task_kwargs") or {},
            "policy": run["policy"], "action_mode": run.get("action_mode", "rate"), "inference": run.get("inference"),
            "select_seeds": run.get("select_seeds"), "demos": run["demos"], "steps": run["steps"],
            "batch_size": run["batch_size"],
            "lr": run.get("lr"), "eval_episodes": n, "eval_seeds": [ev["seed"], ev["seed"] + n - 1],
            "episode_time_s": ev.get("episode_time_s"), "successes": k, "success_rate": ev["success_rate"],
            "ci95": [lo, hi], "progress_metric": progress_key,
            "progress_mean": ev["mean"].get(progress_key) if progress_key else None, "mean": ev["mean"],
            "train_wall_s": run["train_wall_s"], "eval_wall_s": run["eval_wall_s"], "checkpoint": run["checkpoint"],
            "eval_json": run["eval_json"], "train_log": run["train_log"], "train_command": run["train_command"],
            "eval_command": run["eval_command"]})
    rows.sort(key=lambda r: (r["task"], json.dumps(r["task_kwargs"], sort_keys=True), r["policy"], r["action_mode"],
                             r["demos"]))
    return rows


def curve_label(row: dict) -> str:
    opts = ", ".join(f"{k}={v}" for k, v in sorted(row["task_kwargs"].items()))
    mode = row.get("action_mode", "rate")
    return (f"{row['policy']}{'' if mode == 'rate' else f' ({mode} actions)'} on {row['env_id'].split('/')[-1]}"
            + (f" ({opts})" if opts else ""))


def recording_name(row: dict) -> str:
    """The name of the recording a row was trained on (its training copy's folder without
    ``_train``, from the row's lerobot-train command), or "" where the command names none."""
    m = re.search(r"--dataset\.root=(\S+)", row.get("train_command", ""))
    return Path(m.group(1).strip("'\"")).name.removesuffix("_train") if m else ""


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    curves: dict[str, list[dict]] = {}
    for r in rows:  # one curve per policy, task, training budget and recording (clean or DART, another expert)
        data = recording_name(r)
        curves.setdefault(f"{curve_label(r)}, {r['steps']} steps" + (f"\n  on {data}" if data else ""), []).append(r)
    for i, (label, rs) in enumerate(curves.items()):
        rs = sorted(rs, key=lambda r: r["demos"])
        dodge = 1 + 0.04 * (i - (len(curves) - 1) / 2)  # side by side, so that the intervals do not hide each other
        x = [r["demos"] * dodge for r in rs]
        y = [r["success_rate"] for r in rs]
        err = [[r["success_rate"] - r["ci95"][0] for r in rs], [r["ci95"][1] - r["success_rate"] for r in rs]]
        ax.errorbar(x, y, yerr=err, marker="o", capsize=4, label=label)
    ax.set_xscale("log")
    xs = sorted({r["demos"] for r in rows})
    ax.set_xticks(xs, [str(v) for v in xs])
    ax.minorticks_off()
    ax.set_ylim(-0.03, 1.03)
    ax.set_xlabel("expert demonstrations trained on")
    ax.set_ylabel("success rate (95 % Wilson interval)")
    n = sorted({r["eval_episodes"] for r in rows})
    ax.set_title(f"LeRobot policies, state only, CPU: {'/'.join(map(str, n))} seeded episodes each", fontsize=10)
    ax.grid(alpha=0.3)
    # below the axes: with several recordings' curves a legend inside covers their points
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2 if len(curves) > 2 else 1)
    fig.set_size_inches(6.4, 4.0 + 0.3 * ((len(curves) + 1) // 2))
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def markdown(rows: list[dict]) -> str:
    """The table as Markdown (policies/README.md's)."""
    lines = ["| task | policy | demos | steps | success | rate (95 % CI) | progress | train | eval |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        prog = f"{r['progress_metric']} {r['progress_mean']:.2f}" if r["progress_metric"] else ""
        mode = "" if r["action_mode"] == "rate" else f", {r['action_mode']}"
        inf = f", {r['inference']}" if r.get("inference") else ""
        lines.append(f"| {curve_label(r).split(' on ', 1)[1]} | {r['policy']}{mode}{inf} | {r['demos']} | {r['steps']} | "
                     f"{r['successes']}/{r['eval_episodes']} | {r['success_rate']:.0%} ({r['ci95'][0]:.0%}-{r['ci95'][1]:.0%}) | "
                     f"{prog} | {r['train_wall_s'] / 60:.1f} min | {r['eval_wall_s'] / 60:.1f} min |")
    return "\n".join(lines) + "\n"


def write_table(out: Path, also: list[Path] = ()) -> list[dict]:
    """`out`'s table.json, table.md and success_vs_demos.png, from the runs under `out` and the
    folders `also` (other sweeps' --out, e.g. another training budget)."""
    rows = collect(out) + [r for a in also for r in collect(a)]
    rows.sort(key=lambda r: (r["task"], json.dumps(r["task_kwargs"], sort_keys=True), r["policy"], r["action_mode"],
                             r["steps"], r["demos"]))
    (out / "table.json").write_text(json.dumps({"rows": rows}, indent=2))
    (out / "table.md").write_text(markdown(rows))
    if rows:
        plot(rows, out / "success_vs_demos.png")
    return rows


# --- the command line -------------------------------------------------------------------------------

def parse(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", help="the task: its Gymnasium id or name (TargetTouch-v1, peg_transfer)")
    p.add_argument("--task-kwargs", type=json.loads, default={},
                   help='the task\'s options as JSON, e.g. \'{"n_objects": 1, "round_trip": false}\'')
    p.add_argument("--policy", choices=POLICIES, nargs="+", default=["act"], help="policy type(s), run one after the other")
    p.add_argument("--demos", type=int, nargs="+", default=[10, 25, 50, 100], help="demonstration counts")
    p.add_argument("--steps", type=int, default=1000, help="lerobot-train steps per run")
    p.add_argument("--batch-size", type=int, default=32)
    p.add_argument("--lr", type=float, default=1e-4, help="the policy's optimizer_lr (ACT's default is 1e-5)")
    p.add_argument("--save-every", type=int, default=None,
                   help="also keep a checkpoint every this many steps (lerobot-train's --save_freq; default: the last "
                        "only). The run evaluates the last; the others can be evaluated by hand")
    p.add_argument("--num-workers", type=int, default=0,
                   help="lerobot-train's data loader processes (1: loading the next batch overlaps the update)")
    p.add_argument("--train-seed", type=int, default=1000, help="lerobot-train's --seed")
    p.add_argument("--eval-episodes", type=int, default=50)
    p.add_argument("--eval-seed", type=int, default=EVAL_SEED, help="seed of the first evaluation episode")
    p.add_argument("--episode-time", type=float, default=None,
                   help="end each evaluation episode after this many seconds (default: the task's cut-off)")
    p.add_argument("--action-mode", choices=ACTION_MODES, default="rate",
                   help="train on the recording's actions in this mode (absolute: the tools' targets in port "
                        "coordinates; converted once into <data>_<mode>, delta with horizon 1) and evaluate in it")
    p.add_argument("--variants", nargs="*", default=[],
                   help="ACT inference settings to choose from on the selection seeds: n<k> (k actions of each chunk "
                        "executed), te<coeff> (temporal ensembling), e.g. n1 n5 te0.01 (default: the trained n1 only)")
    p.add_argument("--select-seed", type=int, default=SELECT_SEED, help="seed of the first selection episode")
    p.add_argument("--select-episodes", type=int, default=20, help="selection episodes per --variants entry")
    p.add_argument("--data", type=Path, default=None,
                   help="the expert recording (default: datasets/expert_state_<task>[_<options>])")
    p.add_argument("--out", type=Path, default=Path("results/lerobot_demos"))
    p.add_argument("--no-progress", action="store_true", help="no progress bar (logs only)")
    p.add_argument("--also", type=Path, nargs="*", default=[],
                   help="other sweeps' --out folders whose runs join the table and plot (another training budget)")
    p.add_argument("--table-only", action="store_true", help="only write the table and plot from the runs there are")
    args = p.parse_args(argv)
    if not args.table_only and not args.task:
        p.error("--task is required (unless --table-only)")
    if not isinstance(args.task_kwargs, dict):
        p.error("--task-kwargs must be a JSON object")
    if min(args.demos) < 1 or args.steps < 1 or args.eval_episodes < 1:
        p.error("--demos, --steps and --eval-episodes must be at least 1")
    return args


def main(argv: list[str] | None = None) -> list[dict]:
    import torch
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    args = parse(argv)
    if args.table_only:
        rows = write_table(args.out, args.also)
        print(f"wrote {args.out / 'table.json'}, {args.out / 'table.md'} and {args.out / 'success_vs_demos.png'} "
              f"({len(rows)} runs)")
        return rows
    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "1")))  # the in-process evaluation's
    console = Console()
    name = slug(args.task, args.task_kwargs)
    data = args.data or Path("datasets") / f"expert_state_{name}"
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rec = ensure_recording(args.task, args.task_kwargs, data, max(args.demos), console.print)
    train_data = training_copy(converted_copy(data, args.action_mode, console.print), console.print)
    columns = (TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed:.2f}/{task.total:.0f}"),
               TimeElapsedColumn())
    runs = []
    with Progress(*columns, console=console, disable=args.no_progress) as progress:
        todo = [(policy, demos) for policy in dict.fromkeys(args.policy) for demos in sorted(set(args.demos))]
        overall = progress.add_task(f"{'+'.join(dict.fromkeys(args.policy))} on {name}", total=len(todo))
        for policy, demos in todo:
            bar = progress.add_task(f"{policy} N={demos}", total=2)
            folder = policy if args.action_mode == "rate" else f"{policy}_{args.action_mode}"
            res = run_one(args, policy, demos, train_data, args.out / name / folder / f"n{demos:03d}", progress, bar)
            runs.append(res)
            progress.advance(overall)
            console.print(f"{policy} N={demos}: trained in {res['train_wall_s']:.0f} s, evaluated in "
                          f"{res['eval_wall_s']:.0f} s; training log {res['train_log']}")
    rows = write_table(args.out, args.also)
    summary = {"task": args.task, "task_kwargs": args.task_kwargs, "policies": list(args.policy), "recording": rec,
               "wall_s": round(time.perf_counter() - t0, 1), "runs": runs}
    (args.out / f"sweep_{name}_{'+'.join(dict.fromkeys(args.policy))}.json").write_text(json.dumps(summary, indent=2))
    from rich.table import Table

    table = Table(title=f"success rate against demonstrations ({args.out / 'table.json'})")
    for c in ("task", "policy", "demos", "steps", "success", "95 % CI", "train s", "eval s"):
        table.add_column(c)
    for r in rows:
        table.add_row(curve_label(r).split(" on ", 1)[1], r["policy"], str(r["demos"]), str(r["steps"]),
                      f"{r['successes']}/{r['eval_episodes']}", f"{r['ci95'][0]:.2f}-{r['ci95'][1]:.2f}",
                      f"{r['train_wall_s']:.0f}", f"{r['eval_wall_s']:.0f}")
    console.print(table)
    console.print(f"wrote {args.out / 'table.json'} and {args.out / 'success_vs_demos.png'} "
                  f"({summary['wall_s']:.0f} s in all)")
    return rows


if __name__ == "__main__":
    main()
