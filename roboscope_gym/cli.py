"""The `roboscope` command line."""

from __future__ import annotations

import math
import os
from contextlib import contextmanager
from pathlib import Path

import typer

app = typer.Typer(
    help="roboscope-gym: RCM control, safety guard and MuJoCo digital twin of the RoboScope trainer "
    "(two UR3 arms holding laparoscopic forceps through the ports of a training box).",
    no_args_is_help=True,
    pretty_exceptions_show_locals=False,
)
bench = typer.Typer(help="Benchmarks that print their figures and write them to a results folder.", no_args_is_help=True)
model = typer.Typer(help="The digital twin's model: export, render, reachability.", no_args_is_help=True)
app.add_typer(bench, name="bench")
app.add_typer(model, name="model")
score_app = typer.Typer(help="Skill assessment: expert references, synthetic trainees, the learned scorer.",
                        no_args_is_help=True)
app.add_typer(score_app, name="score")
from roboscope_gym.rig.cli import rig_app  # noqa: E402 (the set-up procedures' commands)

app.add_typer(rig_app, name="rig")

OUT = typer.Option(Path("results"), "--out", "-o", help="Folder for the JSON results and plots.")


BACKEND = typer.Option("sim", "--backend", help="sim (the MuJoCo twin) or ur (the real UR3s through ur_rtde, or "
                                                  "their stand-in; needs --rig).")
RIG = typer.Option(None, "--rig", help="With --backend ur: the trainer's rig file (roboscope rig init writes a template).")


def _backend(name: str) -> str:
    if name not in ("sim", "ur"):
        raise UserError(f"unknown --backend {name!r}: sim (the MuJoCo twin) or ur (the real arms, --rig)")
    return name


class UserError(Exception):
    """A mistake in the command's input that the user can fix: `_user_errors` prints it."""


def _out_dir(path: Path, option: str = "--out") -> Path:
    """`path` as a folder to write results into, made now, before any long work: a `UserError`
    that says why not (a file of that name, a folder that cannot be made or written)."""
    if path.exists() and not path.is_dir():
        raise UserError(f"{option} {path} is a file, not a folder: give a folder to write the results into")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise UserError(f"{option} {path}: cannot make the folder ({e.strerror or e}); "
                        "give a folder you can write into") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise UserError(f"{option} {path}: this user cannot write into the folder; give a folder you can write into")
    return path


def _task_kwargs(text: str | None) -> dict:
    """--task-kwargs: a JSON object of the task's options ({} when not given), or a `UserError`."""
    import json

    if not text:
        return {}
    try:
        kwargs = json.loads(text)
    except json.JSONDecodeError as e:
        raise UserError(f"--task-kwargs is not JSON ({e}): give an object, e.g. '{{\"n_objects\": 2}}'") from None
    if not isinstance(kwargs, dict):
        raise UserError(f"--task-kwargs must be a JSON object, got {text}")
    return kwargs


def _checked_task_kwargs(task: str, text: str | None) -> dict:
    """--task-kwargs for `task` (a name or a Gymnasium id), checked by building the task with them
    before anything is written or run: a `UserError` naming what the task does not take."""
    from roboscope_gym.tasks import resolve_task_name, task_class

    kwargs = _task_kwargs(text)
    if kwargs:
        try:
            task_class(resolve_task_name(task))(**kwargs)
        except (TypeError, ValueError) as e:
            raise UserError(f"--task-kwargs {text}: {e}") from None
    return kwargs


RAY = typer.Option(False, "--ray", help="Shard the episodes over Ray workers: a local Ray instance on this machine, "
                   "or the cluster at --ray-address (needs the ray extra: pip install 'roboscope-gym[ray]').")
RAY_ADDRESS = typer.Option(None, "--ray-address", metavar="ADDRESS",
                           help="With --ray (implied): a running Ray cluster to join, HOST:6379 (`ray start --head` "
                                "on HOST), ray://HOST:10001 or auto; default: start a local instance.")
WORKERS = typer.Option(None, "--workers", "-w", min=1, help="With --ray: Ray workers running episodes at once "
                       "(one CPU each; default: every CPU of the local instance or the cluster).")
#: fault injection for the tests: the first attempt at this episode (0-based) kills its Ray worker
RAY_KILL = typer.Option(None, "--ray-kill-episode", hidden=True)


def _ray_options(ray: bool, address: str | None, workers: int | None, kill_episode: int | None):
    """The `distributed.RayOptions` of --ray / --ray-address / --workers, or None (one process)."""
    if not ray and address is None:
        if workers is not None or kill_episode is not None:
            raise UserError("--workers is for --ray: add --ray (a local Ray instance) or --ray-address HOST:6379")
        return None
    from roboscope_gym.distributed import RayOptions

    return RayOptions(address=address, workers=workers, kill_episode=kill_episode)


def _ray_errors() -> tuple[type[BaseException], ...]:
    from roboscope_gym.distributed import RayUnavailable

    return (RayUnavailable,)


def _positive(value: float, option: str, unit: str) -> float:
    """`value` if it is a finite positive number, else a `UserError` (NaN passes `<= 0` checks)."""
    if not (math.isfinite(value) and value > 0):
        raise UserError(f"{option} must be a positive number of {unit}, got {value}")
    return value


@bench.command("rcm")
def bench_rcm(
    out: Path = OUT,
    teleop_seconds: float = typer.Option(60.0, help="Length of the random teleoperation run (s)."),
    speed: float = typer.Option(0.01, help="Tool-tip speed along the cone and pyramid (m/s)."),
    quick: bool = typer.Option(False, help="A 10 s teleoperation run instead of 60 s, for a fast check."),
) -> None:
    """Reproduce the paper's Table II: tip tracking and RCM error on a truncated cone and pyramid,
    for both controllers, (a) from the commanded joints and (b) on the simulated robot."""
    from roboscope_gym.bench import rcm

    if quick:
        teleop_seconds = 10.0
    with _user_errors((UserError,)):
        if not (0.0 < speed <= 0.05):
            raise UserError(f"--speed: speed must be in (0, 0.05] m/s, got {speed}")
        _positive(teleop_seconds, "--teleop-seconds", "seconds")
        _out_dir(out)
    rcm.run_all(out, teleop_seconds=teleop_seconds, speed=speed)


@bench.command("tick")
def bench_tick(
    out: Path = OUT,
    seconds: float = typer.Option(30.0, help="Seconds of teleoperation input to time (125 ticks per second)."),
) -> None:
    """Time one control tick for both arms (controller + safety guard) and its parts."""
    from roboscope_gym.bench import tick

    with _user_errors((UserError,)):
        _positive(seconds, "--seconds", "seconds")
        _out_dir(out)
    tick.run_all(out, seconds=seconds)


@bench.command("teleop")
def bench_teleop(
    out: Path = OUT,
    task: str = typer.Option("peg_transfer", help="Task to drive."),
    seconds: float = typer.Option(20.0, min=2.0, help="Seconds of each real-time run."),
    rate: float = typer.Option(None, help="Control rate (Hz): 125 (UR3 CB3, the default) or 500 (e-Series)."),
) -> None:
    """Input-to-command latency and loop jitter of the teleoperation loop; real-time recording
    with the 240 x 320 endoscope (jitter, dropped frames, encode cost per frame)."""
    from roboscope_gym.bench import teleop

    with _user_errors((UserError,)):  # the task, the rate and the folder, checked before the runs
        _positive(seconds, "--seconds", "seconds")
        try:
            teleop.check_args(task, rate)
        except ValueError as e:
            raise UserError(f"{e} (--task {task}, --rate {rate if rate is not None else 'default'})") from None
        _out_dir(out)
    teleop.run_all(out, task=task, seconds=seconds, rate_hz=rate)


@bench.command("standin")
def bench_standin(
    out: Path = OUT,
    task: str = typer.Option("peg_transfer", help="Task to drive."),
    seconds: float = typer.Option(10.0, min=2.0, help="Seconds of each real-time run."),
    rounds: int = typer.Option(2, min=1, help="Alternating rounds (simulation, stand-in) in this one run."),
) -> None:
    """The teleoperation loop's period jitter against the ur_rtde stand-in (MuJoCo playing both UR3s,
    paced by initPeriod / waitPeriod), beside the same loop on the simulation."""
    from roboscope_gym.bench import standin

    with _user_errors((UserError, ValueError)):
        _out_dir(out)
        standin.run_all(out, task=task, seconds=seconds, rounds=rounds)


@bench.command("serve")
def bench_serve(
    out: Path = OUT,
    task: str = typer.Option("peg_transfer", help="Task to drive."),
    seconds: float = typer.Option(20.0, min=2.0, help="Seconds of key presses measured."),
    client: list[str] = typer.Option(None, "--client", help="browser (Debian's Chromium through Playwright, the real "
                                     "page) and/or python (a websocket client, no browser); default: both, in turn."),
    twin_fps: float = typer.Option(5.0, min=1.0, max=30.0, help="The twin view's frame rate during the run."),
) -> None:
    """The off-site console's latency over loopback: key-down to the simulated tool's motion, the input
    round trip, frame capture to display and the endoscope's frame rate, median and p99."""
    from roboscope_gym.bench import serve

    with _user_errors((UserError, ValueError, TimeoutError)):
        _out_dir(out)
        serve.run_all(out, task=task, seconds=seconds, clients=tuple(client or ("browser", "python")), twin_fps=twin_fps)


@app.command("eval")
def eval_cmd(
    task: str = typer.Option(..., "--task", "-t", help="Task: its Gymnasium id (PegTransfer-v1, RoboScope/TargetTouch-v1, ...) "
                                                         "or its name (peg_transfer, target_touch, ...)."),
    policy: str = typer.Option("expert", "--policy", "-p",
                               help="Policy to run: 'expert' (the task's scripted oracle), a LeRobot checkpoint folder "
                                    "(lerobot-train's .../pretrained_model) or a stable-baselines3 baseline's folder "
                                    "(a policies/ script's output: baseline.json + policy.safetensors)."),
    episodes: int = typer.Option(10, "--episodes", "-n", min=1, help="Seeded episodes to run."),
    seed: int = typer.Option(0, help="Seed of the first episode."),
    out: Path = typer.Option(None, "--out", "-o", help="Folder for a JSON of every episode (optional)."),
    task_kwargs: str = typer.Option(None, help='The task\'s options as JSON, e.g. \'{"n_objects": 1, "round_trip": false}\' '
                                    "(default: the task's own); a LeRobot checkpoint's must be those of the recording "
                                    "it was trained on, which is checked where that recording is on disk."),
    episode_time: float = typer.Option(None, help="End each episode after this many seconds if it has not ended "
                                       "(default: the task's cut-off, which a failed episode runs to)."),
    ray: bool = RAY,
    ray_address: str = RAY_ADDRESS,
    workers: int = WORKERS,
    ray_kill_episode: int = RAY_KILL,
) -> None:
    """Run a policy on a task and report success rate, mean time and the task's metrics
    (with --ray: the episodes shared out over Ray workers, the same figures)."""
    from roboscope_gym.policies import evaluate

    # a bad --out is refused before the episodes (which can take long), so no result is lost;
    # ValueError: an unknown task or policy, or a checkpoint that fails load_checkpoint's checks
    with _user_errors((UserError, ValueError) + _ray_errors()):
        options = _ray_options(ray, ray_address, workers, ray_kill_episode)
        kwargs = _checked_task_kwargs(task, task_kwargs)
        if episode_time is not None:
            _positive(episode_time, "--episode-time", "seconds")
        if out is not None:
            _out_dir(out)
        evaluator = None
        if options is not None:
            from functools import partial

            from roboscope_gym.distributed import evaluate as distributed

            evaluator = partial(distributed.evaluate, options=options)
        evaluate.run(task, policy, episodes, seed, out, task_kwargs=kwargs or None, episode_time_s=episode_time,
                     evaluator=evaluator)


@bench.command("env")
def bench_env(
    out: Path = OUT,
    steps: int = typer.Option(1500, min=100, help="Environment steps to time per configuration."),
) -> None:
    """Environment steps per second: state observations, the 240 x 320 endoscope, a 2-worker async
    vector env; and what a step is made of (physics, control, rendering, Python). Then 8 envs in one
    process against 2 workers x 1 env and 2 workers x 4 envs (BatchedVectorEnv), alternating rounds."""
    from roboscope_gym.bench import env

    with _user_errors((UserError,)):
        _out_dir(out)
    env.run_all(out, steps=steps)


@bench.command("ray")
def bench_ray(
    out: Path = OUT,
    task: str = typer.Option("target_touch", "--task", "-t", help="Task whose scripted expert is evaluated."),
    episodes: int = typer.Option(8, "--episodes", "-n", min=2, help="Seeded episodes per run."),
    rounds: int = typer.Option(3, min=1, help="Rounds (each runs every configuration once, alternating)."),
    workers: list[int] = typer.Option([1, 2], "--workers", "-w", help="Ray worker counts to time (repeat)."),
) -> None:
    """Episodes and env steps per second of `roboscope eval` in one process and with --ray on a
    local Ray instance of 1, 2, ... workers (the same seeds; the results checked equal), medians."""
    from roboscope_gym.bench import ray_scaling

    with _user_errors((UserError, ValueError) + _ray_errors()):
        if any(w < 1 for w in workers):
            raise UserError(f"--workers must be at least 1, got {workers}")
        _out_dir(out)
        ray_scaling.run_all(out, task=task, episodes=episodes, rounds=rounds, workers=tuple(workers))


@bench.command("guard")
def bench_guard(
    out: Path = OUT,
    steps: int = typer.Option(2000, min=10, help="Environment steps per task and action pattern."),
    task: list[str] = typer.Option(None, "--task", "-t", help="Only these tasks (repeat; default: every task)."),
) -> None:
    """The safety guard under adversarial actions (random, bang-bang, held at +1 / -1, one axis,
    roll only, mixed holds) on every task: the measured RCM error, joints past their limits and the
    force on the tools after every control tick, against the goals of docs/safety.md."""
    from roboscope_gym.bench import guard
    from roboscope_gym.tasks import resolve_task_name

    with _user_errors((ValueError,)):
        tasks = tuple(resolve_task_name(t) for t in task) if task else None
    guard.run_all(out, steps=steps, tasks=tasks)


@bench.command("assist")
def bench_assist(
    task: str = typer.Option("target_reach", "--task", "-t", help="Task (name or Gymnasium id)."),
    policy: str = typer.Option(..., "--policy", "-p", help="The assistant's policy: a baseline's folder (a policies/ "
                                                          "script's output) or 'expert' (the scripted oracle)."),
    subjects: int = typer.Option(10, min=1, help="Synthetic subjects per skill level."),
    episodes: int = typer.Option(10, min=1, help="Episodes per subject (seeded; the same in every condition)."),
    level: list[str] = typer.Option(["novice", "intermediate", "expert"], "--level", help="Skill levels (repeat)."),
    authority: float = typer.Option(0.5, help="Shared control's authority (0 = the trainee alone, 1 = the policy)."),
    seed: int = typer.Option(0, help="Seed of the subjects and episodes."),
    out: Path = OUT,
) -> None:
    """The learned assistance's benefit on synthetic trainees: success, time, path length, RCM error
    and force with each mode against none, per skill level, with 95 % intervals (JSON and PNG)."""
    from roboscope_gym.assessment.synthetic import SKILL_LEVELS
    from roboscope_gym.bench import assist

    with _user_errors((UserError, ValueError)):
        bad = [lv for lv in level if lv not in SKILL_LEVELS]
        if bad:
            raise UserError(f"unknown skill level(s) {bad}; choose from {list(SKILL_LEVELS)}")
        _out_dir(out)
        assist.run(task, policy, out, tuple(level), subjects, episodes, authority, seed)


@bench.command("hashes")
def bench_hashes(out: Path = OUT) -> None:
    """Fingerprints of the simulation (control ticks, every task's expert, random actions, camera
    images): run before and after a change; a stream that changes needs a reason."""
    from roboscope_gym.bench import hashes

    with _user_errors((UserError,)):
        _out_dir(out)
    hashes.run_all(out)


@bench.command("mjwarp")
def bench_mjwarp(
    out: Path = OUT,
    device: str = typer.Option("cpu", help="Warp device: cuda (a GPU) or cpu (Warp's CPU back end: slow, a check)."),
    worlds: list[int] = typer.Option([1, 8, 64], "--worlds", "-w", min=1, help="World counts to time (repeat)."),
    steps: int = typer.Option(20, min=1, help="Batched steps to time per world count."),
) -> None:
    """Physics only, batched: PegTransfer's model stepped as many worlds at once by MuJoCo Warp
    (the prototype of docs/gpu_batched_envs.md), against MuJoCo's mj_step on one core. Needs the
    mjwarp extra (uv sync --extra mjwarp)."""
    from roboscope_gym.bench import batched_physics

    with _user_errors((UserError, ValueError, batched_physics.MissingMujocoWarp)):
        _out_dir(out)
        batched_physics.run(out, worlds, device=device, steps=steps)


@contextmanager
def _user_errors(errors: tuple[type[BaseException], ...]):
    """Errors a user can act on: their message in red on stderr and exit status 2, no traceback."""
    try:
        yield
    except errors as e:
        text = f"{e.strerror}: {e.filename}" if isinstance(e, OSError) and e.strerror and e.filename else str(e)
        typer.secho(f"error: {text}", fg="red", err=True)
        raise typer.Exit(2) from None


@app.command("record")
def record_cmd(
    task: str = typer.Option(..., "--task", "-t", help="Task: its name (peg_transfer, trajectory_tracking, target_touch, ...) "
                                                         "or its Gymnasium id (PegTransfer-v1)."),
    root: Path = typer.Option(..., "--root", help="New folder for the LeRobot dataset (e.g. datasets/peg_alice)."),
    device: str = typer.Option("keyboard", "--device", "-d",
                               help="keyboard (window), terminal (keyboard without a window), touch, gamepad, spacemouse, "
                                    "expert (the task's scripted expert, headless) or policy (a trained LeRobot policy, --policy-path)."),
    episodes: int = typer.Option(1, "--episodes", "-n", min=1, help="Episodes to save."),
    repo_id: str = typer.Option(None, help="Dataset id (default: local/<folder name>)."),
    camera: list[str] = typer.Option(None, "--camera", "-c", help="Camera to record (repeat for several; default: endoscope)."),
    no_camera: bool = typer.Option(False, "--no-camera", help="Record no camera: the state and the environment state only, "
                                   "nothing rendered (state-based policies; with --device expert or policy)."),
    task_kwargs: str = typer.Option(None, help='The task\'s options as JSON, e.g. \'{"n_objects": 1, "round_trip": false}\' '
                                    "(stored with every episode; replay and --resume use them)."),
    trainee: str = typer.Option("anonymous", help="Trainee id stored with every episode."),
    seed: int = typer.Option(0, help="Seed of the first episode (episode k uses seed + k)."),
    reset_time: float = typer.Option(None, min=0.0, help="Seconds to get ready before each episode (default 5 for people, 0 for experts)."),
    episode_time: float = typer.Option(None, min=0.1, help="Longest episode (s); default: the task's cut-off."),
    speed: float = typer.Option(None, min=0.1, max=1.0, help="Starting speed setting (default 0.5 for people, 1.0 for experts)."),
    rate: float = typer.Option(None, help="Control rate (Hz): 125 (UR3 CB3, the default) or 500 (e-Series)."),
    vcodec: str = typer.Option("h264", help="Video codec (h264 plays everywhere; libsvtav1 is LeRobot's default)."),
    realtime: bool = typer.Option(None, "--realtime/--fast", help="Keep wall-clock time (default for people) or run as fast as possible (default for experts)."),
    window: bool = typer.Option(True, "--window/--no-window", help="The on-site window (endoscope view and overlay)."),
    twin: bool = typer.Option(False, "--twin", help="Also open MuJoCo's viewer on the digital twin (needs a display)."),
    resume: bool = typer.Option(False, "--resume", help="Add episodes to an existing dataset at --root."),
    stereo: bool = typer.Option(False, "--stereo", help="Also record the stereo pair and show it side by side (VR headset)."),
    policy_path: Path = typer.Option(None, help="With --device policy: a LeRobot checkpoint (lerobot-train's pretrained_model folder)."),
    assist: str = typer.Option(None, "--assist", help="Learned assistance to start with: off, shared (shared control), "
                                                      "haptic (guidance force on the Touch) or ghost (the policy's next "
                                                      "second drawn); F5 / F6 / F7 switch mode and authority in the window."),
    assist_policy: str = typer.Option(None, "--assist-policy", help="The assistant's policy: a baseline's folder "
                                                                    "(a policies/ script's output) or 'expert'."),
    authority: float = typer.Option(0.5, "--authority", help="Shared control's authority: 0 = the trainee alone, 1 = the policy."),
    ray: bool = typer.Option(False, "--ray", help="With --device expert or policy: record the episodes on Ray workers (a "
                             "local Ray instance, or the cluster at --ray-address), one dataset per episode, merged with "
                             "LeRobot's aggregate_datasets into --root (needs the ray extra: pip install 'roboscope-gym[ray]')."),
    ray_address: str = RAY_ADDRESS,
    workers: int = WORKERS,
    ray_kill_episode: int = RAY_KILL,
    backend: str = BACKEND,
    rig: Path = RIG,
) -> None:
    """Record demonstrations into a LeRobot v3 dataset: a trainee at a device, or the scripted expert.

    Keys during an episode (as in LeRobot's recorder): Right arrow = next episode (save this one),
    Left arrow = re-record this one, Esc = stop (save and finish); with --assist, F5 cycles the
    assistance's mode and F6 / F7 lower / raise shared control's authority."""
    from roboscope_gym.recording import console

    with _user_errors(console.USER_ERRORS + (UserError,) + _ray_errors()):
        options = _ray_options(ray, ray_address, workers, ray_kill_episode)
        if no_camera and (camera or stereo):
            raise UserError("--no-camera records no camera: leave out --camera and --stereo")
        if no_camera and device not in console.POLICY_DEVICES:
            raise UserError(f"--no-camera is for --device expert or policy: a person at --device {device} needs the endoscope")
        cameras = () if no_camera else tuple(camera or ["endoscope"]) + (("stereo_left", "stereo_right") if stereo else ())
        kwargs = _checked_task_kwargs(task, task_kwargs)
        console.record(task=task, root=root, device=device, episodes=episodes, repo_id=repo_id, cameras=tuple(dict.fromkeys(cameras)),
                       trainee=trainee, seed=seed, reset_time=reset_time, episode_time=episode_time, speed=speed,
                       rate=rate, vcodec=vcodec, realtime=realtime, window=window, twin=twin, resume=resume,
                       policy_path=policy_path, assist=assist, assist_policy=assist_policy, authority=authority,
                       task_kwargs=kwargs or None, ray=options, backend=_backend(backend), rig=rig)


@app.command("serve")
def serve_cmd(
    task: str = typer.Option("peg_transfer", "--task", "-t", help="Task: its name (peg_transfer, trajectory_tracking, ...) "
                                                                     "or its Gymnasium id (PegTransfer-v1)."),
    backend: str = BACKEND,
    rig: Path = RIG,
    host: str = typer.Option("127.0.0.1", "--host", help="Address to listen on: loopback by default (put a reverse proxy "
                                                          "with TLS in front for a remote trainee; see the README)."),
    port: int = typer.Option(8765, "--port", help="Port to listen on (0: any free one)."),
    allow_remote: bool = typer.Option(False, "--allow-remote", help="Allow a --host other than loopback (other machines "
                                                                     "then reach the console directly, without TLS)."),
    allow_origin: list[str] = typer.Option(None, "--allow-origin", help="A page origin allowed besides the server's own, "
                                           "e.g. the reverse proxy's https://trainer.example.org (repeat for several)."),
    root: Path = typer.Option(None, "--root", help="New folder for the session's LeRobot dataset (default: "
                                                   "recordings/<task>-<UTC time>)."),
    trainee: str = typer.Option("anonymous", help="Trainee id stored with every episode."),
    episodes: int = typer.Option(10, "--episodes", "-n", min=1, help="Episodes to record in this session."),
    seed: int = typer.Option(0, help="Seed of the first episode (episode k uses seed + k)."),
    episode_time: float = typer.Option(None, min=0.1, help="Longest episode (s); default: the task's cut-off."),
    task_kwargs: str = typer.Option(None, help="The task's options as JSON (stored with every episode)."),
    rate: float = typer.Option(None, help="Control rate (Hz): 125 (UR3 CB3, the default) or 500 (e-Series)."),
    twin_fps: float = typer.Option(5.0, min=1.0, max=30.0, help="Frames per second of each page's twin view "
                                   "(rendered on the server: on a machine without a GPU each one costs CPU)."),
    resume: bool = typer.Option(False, "--resume", help="Add episodes to an existing dataset at --root."),
) -> None:
    """The off-site console: a web page that drives the trainer with the keyboard (Table I), with
    the live endoscope, the digital twin, the safety status and the scorecard; sessions are recorded
    like on-site ones (mode remote). Prints one URL per role (operator, supervisor, observer,
    instructor), each with its own token; Ctrl-C saves the episode in progress and stops."""
    from roboscope_gym.remote.settings import ServeConfig, ServeError

    with _user_errors((UserError, ServeError)):  # a refused setting is refused at once, before any import
        cfg = ServeConfig(task=task, backend=_backend(backend), rig=rig, host=host, port=port, allow_remote=allow_remote,
                          allow_origins=tuple(allow_origin or ()), root=root, trainee=trainee, episodes=episodes,
                          seed=seed, episode_time_s=episode_time, control_rate_hz=rate, twin_fps=twin_fps,
                          resume=resume).checked()
    from roboscope_gym.recording import console

    with _user_errors(console.USER_ERRORS + (UserError, ServeError)):
        from roboscope_gym.remote import cli as remote_cli

        cfg.task_kwargs = _checked_task_kwargs(task, task_kwargs) or None
        remote_cli.serve(cfg)


@app.command("replay")
def replay_cmd(
    root: Path = typer.Option(..., "--root", help="The dataset folder."),
    episode: int = typer.Option(0, "--episode", "-e", min=0, help="Episode index."),
    repo_id: str = typer.Option(None, help="Dataset id (default: local/<folder name>)."),
    out: Path = typer.Option(None, "--out", "-o", help="Folder for a plot of the joint error per frame (optional)."),
) -> None:
    """Replay a recorded episode through the same command path in the sim and report how closely it
    reproduces the recorded joints."""
    from roboscope_gym.recording import console

    with _user_errors(console.USER_ERRORS):
        console.replay(root, episode, repo_id, out)


@app.command("recover")
def recover_cmd(root: Path = typer.Option(..., "--root", help="The dataset folder a recording left unfinished.")) -> None:
    """Tidy a dataset whose recording was killed (temporary files of the lost episode) and check
    that every saved episode loads."""
    from roboscope_gym.recording import console

    with _user_errors(console.USER_ERRORS):
        console.recover(root)


@app.command("report")
def report_cmd(
    datasets: list[Path] = typer.Argument(..., help="Dataset folders that `roboscope record` wrote (one or more)."),
    trainee: str = typer.Option(None, "--trainee", help="Only this trainee's episodes."),
    task: str = typer.Option(None, "--task", "-t", help="Only this task's episodes (name or Gymnasium id)."),
    reference: Path = typer.Option(None, "--reference",
                                   help="Expert reference: a JSON that `roboscope score reference` wrote, or a dataset of "
                                        "expert recordings (default: the scripted experts' that ship with the package)."),
    scorer: Path = typer.Option(None, "--scorer", help="A trained learned scorer; its verdict is shown beside the score."),
    out: Path = typer.Option(None, "--out", "-o", help="HTML file to write (one self-contained page; opens offline)."),
    text: bool = typer.Option(False, "--text", help="Print a summary per trainee and task in the terminal."),
) -> None:
    """The instructor's report of recorded episodes: scores and pass / fail, metrics against the
    expert band, tool paths, RCM error, forces and events, progress across days, the class view."""
    from roboscope_gym.assessment import report
    from roboscope_gym.recording.dataset import RecordingError

    with _user_errors((UserError, RecordingError)):
        if out is None and not text:
            raise UserError("give --out report.html for the page, or --text for a summary in the terminal")
        if out is not None:  # checked before the datasets are read; nothing is made or written on an error
            if out.is_dir():
                raise UserError(f"--out {out} is a folder: give the HTML file to write (e.g. {out / 'report.html'})")
            if not out.parent.is_dir():
                raise UserError(f"--out {out}: the folder {out.parent} does not exist; make it, or give another path")
            if not os.access(out.parent, os.W_OK | os.X_OK):
                raise UserError(f"--out {out}: this user cannot write into {out.parent}; give a folder you can write into")
        report.report(datasets, out=out, text=text, trainee=trainee, task=task, reference=reference, scorer=scorer)
    if out is not None:
        typer.echo(f"wrote {out}")


@score_app.command("generate")
def score_generate(
    task: str = typer.Option(..., "--task", "-t", help="Task: its name (target_touch, peg_transfer, ...) or its Gymnasium id."),
    subjects_per_level: int = typer.Option(2, min=1, help="Synthetic subjects of each level (novice, intermediate, expert)."),
    episodes_per_subject: int = typer.Option(2, min=1, help="Episodes each subject records (the same scenes for every subject)."),
    root: Path = typer.Option(..., "--root", help="New folder for the LeRobot dataset."),
    seed: int = typer.Option(0, min=0, help="Seed of the first subject of each level and of the first scene."),
    camera: list[str] = typer.Option([], "--camera", "-c", help="Camera to record (repeat for several; default: none, kinematics only)."),
    task_kwargs: str = typer.Option(None, help='The task\'s arguments as JSON, e.g. \'{"n_objects": 2, "round_trip": false}\'.'),
    objects: int = typer.Option(None, min=1, max=6, help="peg_transfer: objects to transfer, one way (n_objects=N, round_trip=false)."),
    episode_time: float = typer.Option(None, min=0.1, help="Longest episode (s); default: the task's cut-off."),
    vcodec: str = typer.Option("h264", help="Video codec, with --camera."),
) -> None:
    """Record synthetic trainees (the scripted expert degraded by per-subject skill factors) of
    every level into one LeRobot dataset, with each episode's true skill and factors in
    meta/roboscope_episodes.jsonl; print the subjects and per-level figures."""
    from roboscope_gym.assessment import synthetic
    from roboscope_gym.recording import console
    from roboscope_gym.tasks import resolve_task_name

    with _user_errors(console.USER_ERRORS + (UserError,)):
        name = resolve_task_name(task)
        kwargs = _task_kwargs(task_kwargs)
        if objects is not None:
            if name != "peg_transfer":
                raise UserError(f"--objects is peg_transfer's; {name} has none (use --task-kwargs)")
            kwargs.update(n_objects=objects, round_trip=False)
        from roboscope_gym.tasks import task_class

        try:
            task_class(name)(**kwargs)  # its arguments, checked before anything is written
        except TypeError as e:
            raise UserError(f"--task-kwargs {kwargs}: {e}") from None
        synthetic.run_generate(name, root, subjects_per_level, episodes_per_subject, seed=seed,
                               cameras=tuple(dict.fromkeys(camera)), task_kwargs=kwargs or None,
                               episode_time_s=episode_time, vcodec=vcodec)


DATA = typer.Argument(..., help="Dataset folders that `roboscope record` or `roboscope score generate` wrote.")


@score_app.command("reference")
def score_reference(
    task: str = typer.Option(..., "--task", "-t", help="Task: its name or its Gymnasium id."),
    episodes: int = typer.Option(8, min=1, help="Scripted-expert episodes (seeds from --seed)."),
    seed: int = typer.Option(7331, help="First seed."),
    data: list[Path] = typer.Option(None, "--data", help="Expert recordings to take the reference from instead "
                                    "(repeat for several datasets)."),
    out: Path = typer.Option(None, "--out", "-o", help="JSON to write (default: the package's reference for the task, "
                             "which the scores and the report use)."),
    task_kwargs: str = typer.Option(None, help='The task\'s options as JSON, e.g. \'{"n_objects": 2, "round_trip": false}\' '
                                    "(with --out: the package's references are of the defaults)."),
) -> None:
    """The expert reference of a task (median time and score, each metric's 10th-90th percentile
    band): from the scripted experts by default, or from recordings of real experts (--data)."""
    from roboscope_gym.assessment import console
    from roboscope_gym.recording.console import USER_ERRORS

    with _user_errors(USER_ERRORS + (UserError,)):
        if out is not None and out.is_dir():
            raise UserError(f"--out {out} is a folder: give the JSON file to write")
        console.reference(task, episodes, seed, out, data or None, _task_kwargs(task_kwargs) or None)


@score_app.command("train")
def score_train(
    data: list[Path] = DATA,
    task: str = typer.Option(None, "--task", "-t", help="The task to train on, when the data holds several."),
    out: Path = typer.Option(..., "--out", "-o", help="New folder for the scorer (weights, config, model card)."),
    epochs: int = typer.Option(100, min=1, help="Training epochs."),
    seed: int = typer.Option(0, help="Seed of the initial weights and the batch order."),
) -> None:
    """Train the learned skill scorer on labelled episodes (synthetic trainees, or real recordings
    with skill labels)."""
    from roboscope_gym.assessment import console
    from roboscope_gym.recording.console import USER_ERRORS

    with _user_errors(USER_ERRORS + (UserError,)):
        console.train(data, task, out, epochs, seed)


@score_app.command("eval")
def score_eval(
    data: list[Path] = DATA,
    task: str = typer.Option(None, "--task", "-t", help="The task, when the data holds several."),
    out: Path = OUT,
    epochs: int = typer.Option(100, min=1, help="Training epochs of each fold's scorer."),
    seed: int = typer.Option(0, help="Seed of each fold's initial weights and batch order."),
    reference: Path = typer.Option(None, "--reference", help="Reference JSON of the baseline's score (default: the package's)."),
) -> None:
    """Leave-one-subject-out: a scorer trained without each subject judges that subject's episodes,
    against the metric-score baseline; prints accuracy and rank correlation, writes loso.json and
    loso.png."""
    from roboscope_gym.assessment import console
    from roboscope_gym.recording.console import USER_ERRORS

    with _user_errors(USER_ERRORS + (UserError,)):
        _out_dir(out)
        console.evaluate(data, task, out, epochs, seed, reference)


@model.command("export")
def model_export(out: Path = typer.Option(Path("results/model"), "--out", "-o", help="Folder to write into.")) -> None:
    """Write the scene MJCF (with tuned servos) and the single-arm MJCF that Pinocchio reads."""
    from roboscope_gym.model import mjcf, scene

    with _user_errors((UserError, OSError)):
        _out_dir(out)
        (out / "roboscope_scene.xml").write_text(scene.scene_xml_with_gains())
        (out / "ur3_forceps.xml").write_text(mjcf.arm_xml())
    typer.echo(f"wrote {out / 'roboscope_scene.xml'} and {out / 'ur3_forceps.xml'}")


@model.command("render")
def model_render(
    out: Path = typer.Option(Path("results/twin.png"), "--out", "-o", help="PNG to write."),
    width: int = typer.Option(480, min=64, max=1280, help="Width of each camera's image (px)."),
    height: int = typer.Option(360, min=48, max=960, help="Height of each camera's image (px)."),
) -> None:
    """Render every camera of the twin at home into one PNG (headless: MUJOCO_GL=egl): the images
    at --width x --height px each, as the environment renders them, in a grid of three columns
    with each camera's name above its image."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import mujoco

    from roboscope_gym.model.cameras import CAMERAS, make_renderer, render_cameras
    from roboscope_gym.model.scene import build_model, reset_home

    with _user_errors((UserError,)):  # where the PNG goes, before the rendering
        if out.is_dir():
            raise UserError(f"--out {out} is a folder: give the PNG file to write (e.g. {out / 'twin.png'})")
        _out_dir(out.parent, "--out's folder")
    m = build_model()
    d = mujoco.MjData(m)
    reset_home(m, d)
    renderer = make_renderer(m, height, width)
    try:
        images = render_cameras(renderer, m, mujoco.MjData(m), (d.qpos, d.mocap_pos, d.mocap_quat), CAMERAS)
    finally:
        renderer.close()
    cols = min(3, len(images))
    rows = -(-len(images) // cols)
    dpi, title = 100, 28  # px of the title band above each image
    fig = plt.figure(figsize=(cols * width / dpi, rows * (height + title) / dpi), dpi=dpi)
    W, H = cols * width, rows * (height + title)
    for k, (cam, img) in enumerate(images.items()):
        r, c = divmod(k, cols)
        # one axes per image, placed in pixels so that each image pixel is one PNG pixel
        ax = fig.add_axes((c * width / W, 1 - (r * (height + title) + title + height) / H, width / W, height / H))
        ax.imshow(img, interpolation="nearest", aspect="auto")
        ax.set_axis_off()
        fig.text((c + 0.5) * width / W, 1 - (r * (height + title) + title / 2) / H, cam, ha="center", va="center",
                 fontsize=12)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    typer.echo(f"wrote {out} ({W} x {H} px: {len(images)} cameras at {width} x {height})")


@model.command("reach")
def model_reach() -> None:
    """How much of the box workspace each tool reaches through its port."""
    from roboscope_gym.model.placement import reach_map

    for arm in ("left", "right"):
        r = reach_map(arm)
        typer.echo(f"{arm}: {r.cone_fraction:.0%} of the workspace grid lies in the port's tilt cone; "
                   f"the arm reaches {r.coverage:.1%} of those ({int(r.reached.sum())}/{int(r.in_cone.sum())})")


def main() -> None:  # pragma: no cover
    app()
