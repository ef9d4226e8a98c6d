"""`roboscope record / replay / recover`: the options, and what the commands do for a person at a
terminal: build the device and the window, show progress, print what was saved. The work itself
is in `recording.session`, `recording.replay` and `dataset.writer`."""

# heavy imports (the env, LeRobot, pygame, Ray) inside the functions: `roboscope --help` stays fast

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from roboscope_gym.cli.options import (
    ASSIST_POLICY_HELP,
    AUTHORITY,
    RAY_ERRORS,
    Authority,
    Backend,
    Cameras,
    Dataset,
    Episodes,
    EpisodeTime,
    NewRoot,
    Questionnaire,
    Rate,
    Ray,
    RayAddress,
    RayKillEpisode,
    RepoId,
    Resume,
    Rig,
    Seed,
    Task,
    TaskKwargs,
    Trainee,
    UserError,
    Vcodec,
    Workers,
    checked_task_kwargs,
    progress_bars,
    questionnaires,
    ray_options,
    recording_errors,
    refuse_inside_datasets,
    user_errors,
)
from roboscope_gym.cli.options import backend as checked_backend
from roboscope_gym.dataset.durability import recover as recover_dataset
from roboscope_gym.dataset.durability import require_dataset, saved_episodes
from roboscope_gym.dataset.video import video_backend
from roboscope_gym.display import display_available
from roboscope_gym.distributed import record as distributed
from roboscope_gym.hardware.errors import HardwareError
from roboscope_gym.hardware.recovery import RecoveryAborted, TerminalGuide
from roboscope_gym.recording import warmup
from roboscope_gym.recording.settings import SessionConfig
from roboscope_gym.serialize import terminal_text
from roboscope_gym.tasks import task_spec

#: what the window says while the session loads
LOADING_LINES = ("building the scene (a few seconds)",
                 "the first run after an install then compiles the controls while the scene shows")
#: the devices that are not a person: the scripted expert and a trained policy
POLICY_DEVICES = ("expert", "policy")
#: the reset phase before each episode when a person records (s): time to get ready
PERSON_RESET_S = 5.0
DEVICE_HELP = ("keyboard (window), terminal (keyboard without a window), touch, gamepad, spacemouse, expert (the "
               "task's "
               "scripted expert, headless) or policy (a trained LeRobot policy, --policy-path).")


def record_cmd(
    ctx: typer.Context,
    task: Task,
    root: NewRoot,
    device: Annotated[str, typer.Option("--device", "-d", help=DEVICE_HELP)] = SessionConfig.device,
    episodes: Episodes = SessionConfig.episodes,
    repo_id: RepoId = SessionConfig.repo_id,
    camera: Cameras = list(SessionConfig.cameras),  # noqa: B006 - typer hands the command a new list on each call
    no_camera: Annotated[bool, typer.Option("--no-camera", help="Record no camera: the state and the environment "
                                            "state only, nothing rendered (state-based policies; with --device expert "
                                            "or policy).")] = False,
    task_kwargs: TaskKwargs = None,
    trainee: Trainee = SessionConfig.trainee,
    seed: Seed = SessionConfig.seed,
    reset_time: Annotated[float | None, typer.Option(
        min=0.0, help=f"Seconds to get ready before each episode (default {PERSON_RESET_S:g} for people, "
                      f"{SessionConfig.reset_time_s:g} for experts).")] = None,
    episode_time: EpisodeTime = SessionConfig.episode_time_s,
    speed: Annotated[float | None, typer.Option(min=0.1, max=1.0, help="Starting speed setting (default 0.5 for "
                                                "people, 1.0 for experts).")] = None,
    rate: Rate = SessionConfig.control_rate_hz,
    vcodec: Vcodec = SessionConfig.vcodec,
    realtime: Annotated[bool | None, typer.Option("--realtime/--fast", help="Keep wall-clock time (default for people) "
                                                  "or run as fast as possible (default for experts).")] = None,
    window: Annotated[bool | None, typer.Option("--window/--no-window", help="The on-site window (endoscope view "
                                                "and overlay). Default: on for people, off for --device expert or "
                                                "policy, where --window opens one to watch it, in real time unless "
                                                "--fast; close the window to stop.")] = None,
    twin: Annotated[bool, typer.Option("--twin", help="Also open MuJoCo's viewer on the digital twin (needs a "
                                       "display).")] = False,
    resume: Resume = SessionConfig.resume,
    stereo: Annotated[bool, typer.Option("--stereo", help="Also record the stereo pair and show it side by side (VR "
                                         "headset).")] = False,
    policy_path: Annotated[Path | None, typer.Option(help="With --device policy: a LeRobot checkpoint (lerobot-train's "
                                                     "pretrained_model folder).")] = None,
    assist: Annotated[str | None, typer.Option(
        "--assist", help="Learned assistance to start with: off, shared (shared control), haptic (guidance force on "
        "the Touch) or ghost (the policy's next second drawn); F5 / F6 / F7 switch mode and authority in the "
        "window.")] = None,
    assist_policy: Annotated[str | None, typer.Option("--assist-policy", help=ASSIST_POLICY_HELP)] = None,
    authority: Authority = AUTHORITY,
    ray: Ray = False,
    ray_address: RayAddress = None,
    workers: Workers = None,
    ray_kill_episode: RayKillEpisode = None,
    backend: Backend = SessionConfig.backend,
    rig: Rig = None,
    questionnaire: Questionnaire = None,
    dart: Annotated[float | None, typer.Option(
        "--dart", min=0.0, max=1.0, help="With --device expert: DART demonstrations, the expert's command executed "
        "with Gaussian noise of this standard deviation (of the [-1, 1] command) on each tool's tip rates, drawn "
        "per step and seeded by the episode's seed; the frames' action is the expert's command without the noise "
        "(the executed one is in tick_commands).")] = None,
    dagger: Annotated[bool, typer.Option(
        "--dagger", help="With --device policy: DAgger's data, the policy drives and each frame's action is what the "
        "task's scripted expert would command in that state (the executed command is in tick_commands); train again "
        "on these with the demonstrations.")] = False,
    expert_options: Annotated[str | None, typer.Option(
        "--expert-options", help="With --device expert: the scripted expert's options as a JSON object, given to "
        "its constructor, e.g. '{\"jaw_opening\": 1.0}' for PegTransfer (its jaws fully open, a held grasp "
        "command, for demonstrations a policy learns from); stored in each episode's labels.")] = None,
) -> None:
    """Record demonstrations into a LeRobot v3 dataset: a trainee at a device, or the scripted expert.

    Keys during an episode (as in LeRobot's recorder): Right arrow = next episode (save this one),
    Left arrow = re-record this one, Esc = end this attempt (saved; Esc again on the scorecard ends the
    session); with --assist, F5 cycles the
    assistance's mode and F6 / F7 lower / raise shared control's authority. With --ray (--device
    expert or policy) each episode is recorded on a Ray worker into a dataset of its own, and
    LeRobot's aggregate_datasets merges them into --root."""
    with user_errors(*recording_errors(), *RAY_ERRORS):
        options = ray_options(ray, ray_address, workers, ray_kill_episode)
        source = ctx.get_parameter_source("camera")
        camera_given = source is not None and source.name == "COMMANDLINE"
        if no_camera and (camera_given or stereo):
            raise UserError("--no-camera records no camera: leave out --camera and --stereo")
        if no_camera and device not in POLICY_DEVICES:
            raise UserError(f"--no-camera is for --device expert or policy: a person at --device {device} needs the "
                            "endoscope")
        if dart is not None and device != "expert":
            raise UserError(f"--dart adds noise to the scripted expert's command: it is for --device expert, not "
                            f"{device}")
        if dart is not None and options is not None:
            raise UserError("--dart records in this process: leave out --ray")
        expert_opts = None
        if expert_options is not None:
            if device != "expert":
                raise UserError(f"--expert-options are the scripted expert's: they are for --device expert, not "
                                f"{device}")
            if options is not None:
                raise UserError("--expert-options records in this process: leave out --ray")
            try:
                expert_opts = json.loads(expert_options)
            except json.JSONDecodeError as e:
                raise UserError(f"--expert-options is not JSON ({e}): give an object, e.g. "
                                "'{\"jaw_opening\": 1.0}'") from e
            if not isinstance(expert_opts, dict):
                raise UserError(f"--expert-options must be a JSON object of the expert's options, not {expert_options}")
        if dagger and device != "policy":
            raise UserError(f"--dagger labels a trained policy's states with the scripted expert: it is for --device "
                            f"policy (with --policy-path), not {device}")
        if dagger and options is not None:
            raise UserError("--dagger records in this process: leave out --ray")
        asked = questionnaires(questionnaire)
        if asked and device in POLICY_DEVICES:
            raise UserError(f"--questionnaire asks a person: leave it out with --device {device}")
        cameras = () if no_camera else tuple(camera or ()) + (("stereo_left", "stereo_right") if stereo else ())
        person = device not in POLICY_DEVICES
        if window is None:
            window = person
        elif window and not person:  # watching the expert or a policy: in real time, unless --fast
            if no_camera:
                raise UserError("--window shows the endoscope: leave out --no-camera")
            if options is not None:
                raise UserError("--ray records on headless workers: leave out --window")
            realtime = True if realtime is None else realtime
        backend = checked_backend(backend)
        if backend == "ur":
            if rig is None:
                raise UserError("--backend ur needs --rig: the trainer's rig file (a template: roboscope rig init "
                                "rig.toml)")
            if options is not None:
                raise UserError("--ray records on simulated workers: leave it out with --backend ur (one trainer, one "
                                "session)")
            if realtime is False:
                raise UserError("--fast is for the simulation: the real arms run in real time (leave out --fast with "
                                "--backend ur)")
            realtime = True
        elif rig is not None:
            raise UserError("--rig is for --backend ur (the real arms); the simulation needs no rig file")
        assistance = None
        if assist is not None:  # checked before anything is built or written
            from roboscope_gym.policies.assist import Assistance

            assistance = Assistance(mode=assist, authority=authority)
            if assist_policy is None:
                raise UserError("--assist needs --assist-policy: a baseline's folder (a policies/ script's output), a "
                                "LeRobot checkpoint (lerobot-train's .../pretrained_model) or 'expert' (the scripted "
                                "oracle)")
        cfg = SessionConfig(
            task=task, root=root, episodes=episodes, device=device, repo_id=repo_id,
            cameras=tuple(dict.fromkeys(cameras)),
            trainee=trainee, seed=seed, realtime=person if realtime is None else realtime, backend=backend, rig=rig,
            reset_time_s=(PERSON_RESET_S if person else SessionConfig.reset_time_s) if reset_time is None
            else reset_time,
            episode_time_s=episode_time, speed=speed, control_rate_hz=rate, vcodec=vcodec, resume=resume,
            assistance=assistance, assist_policy=assist_policy, questionnaires=asked,
            task_kwargs=checked_task_kwargs(task, task_kwargs) or None)
        record(cfg, policy_path=policy_path, window=window, twin=twin, ray=options, dart=dart or 0.0, dagger=dagger,
               expert_options=expert_opts)


def replay_cmd(
    root: Dataset,
    episode: Annotated[int, typer.Option("--episode", "-e", min=0, help="Episode index.")] = 0,
    repo_id: RepoId = None,
    out: Annotated[Path | None, typer.Option("--out", "-o", help="Folder for a plot of the joint error per frame "
                                             "(optional).")] = None,
) -> None:
    """Replay a recorded episode through the same command path in the sim and report how closely it
    reproduces the recorded joints."""
    with user_errors(*recording_errors()):
        refuse_inside_datasets(out, [root])
        replay(root, episode, repo_id, out)


def recover_cmd(
    root: Annotated[Path, typer.Option("--root", help="The dataset folder a recording left unfinished.")],
) -> None:
    """Tidy a dataset whose recording was killed (temporary files of the lost episode) and check
    that every saved episode loads."""
    with user_errors(*recording_errors()):
        recover(root)


def episode_line(n: int, episodes: int, info) -> str:
    """The terminal's line for a saved episode (an `EpisodeInfo`): outcome, time, score and pass
    or fail (`info.assessment`, the scorecard's figures), and the task's metrics."""
    # deferred: the window's module pulls in the safety rules (numba, MuJoCo, ~1 s) that `roboscope --help` needs not
    from roboscope_gym.teleop.window import metric_text

    a = info.assessment or {}
    if a.get("normalised") is not None:
        score = (f"; score {a['normalised']:.1f} (raw {a['raw']:.1f} s), "
                 + ("[green]passed[/]" if a.get("passed") else "[red]not passed[/]"))
    elif a:
        score = "; no expert reference for this task yet"
    else:
        score = ""
    return (f"episode {n} of {episodes} (dataset episode {info.episode_index}): "
            f"{'success' if info.success else 'no success'} in {info.duration_s:.1f} s ({info.end_reason}){score}"
            + (f"; {', '.join(metric_text(k, v) for k, v in info.metrics.items())}" if info.metrics else ""))


def terminal_recovery(console: Console, input_fn=input):
    """The recorder's guided recovery on the terminal: the fault, then each step of
    `UrBackend.recover`; True to go on recording, False (q, or no terminal) to stop."""

    def recover(env, stop: dict, episode: int | None) -> bool:
        saved = (f"episode {episode} was saved (truncated)" if episode is not None
                 else "the next episode could not start")
        console.print(f"[red]hardware stop[/] ({stop.get('reason')}, {stop.get('arm') or 'both'} arm): "
                      f"{escape(str(stop.get('message')))}\n{saved}; the recovery guides you through getting the arms "
                      "ready")
        guide = TerminalGuide(input_fn=input_fn, print_fn=lambda text: console.print(escape(text)))
        try:
            guide.step("Recover the arms and go on recording?")
            env.runtime.recover(guide)
        except (RecoveryAborted, HardwareError) as e:
            console.print(f"[yellow]recording stopped: {escape(str(e))}; every saved episode stays (add more with "
                          "--resume)")
            return False
        return True

    return recover


def record(cfg: SessionConfig, *, policy_path: Path | None = None, window: bool | None = None, twin: bool = False,
           ray=None, recovery_input=input, questionnaire_input=None, dart: float = 0.0, dagger: bool = False,
           expert_options: dict | None = None) -> dict:
    """Record the session `cfg` at a terminal: a progress bar, each episode's line, what was saved.
    `policy_path`: --device policy's checkpoint; `window`: the on-site window (a person's devices);
    `twin`: MuJoCo's viewer too. `ray` (a `distributed.RayOptions`, with --device expert or policy):
    the episodes are recorded on Ray workers and merged into one dataset (`distributed.record`).
    With the ur backend, after a hardware stop the episode is saved and the guided recovery asks on
    the terminal (`recovery_input`) whether to go on. With `cfg.questionnaires` the trainee answers
    them at the end, in the window (or on the terminal, `questionnaire_input`, where there is none).
    `dart` > 0: the expert's command executed with that noise, recorded without it (`DartDevice`).
    `dagger` (--device policy): the policy drives, the expert's command is recorded (`DaggerDevice`).
    `expert_options` (--device expert): the scripted expert's constructor options (`tasks.make_expert`)."""
    from roboscope_gym.dataset.writer import check_destination
    from roboscope_gym.teleop.device import DeviceUnavailable

    console = Console()
    asked: list[dict] | None = None  # the questionnaires' records, once asked
    root, device, episodes = Path(cfg.root), cfg.device, cfg.episodes
    person = device not in POLICY_DEVICES
    window = person if window is None else window  # people see the window; the expert when asked
    if cfg.backend == "ur" and cfg.recovery is None:
        cfg = replace(cfg, recovery=terminal_recovery(console, recovery_input))
    # before the env is built: a quick, clear refusal (DemoWriter checks again, with the env's features)
    if ray is not None:
        if person:
            raise ValueError(f"--ray records the scripted expert or a policy (--device expert or policy), "
                             f"not a person at --device {device}")
        if cfg.resume or twin:
            raise ValueError("--ray records into a new dataset, headless: leave out "
                             + ("--resume" if cfg.resume else "--twin"))
        if device == "policy" and policy_path is None:
            raise ValueError("--device policy needs --policy-path (a lerobot-train pretrained_model folder)")
    if cfg.resume:
        require_dataset(root, "; --resume adds episodes to an existing dataset")
    else:
        check_destination(root)
    if ray is not None:
        return _record_on_ray(cfg, device, policy_path, ray, console)
    if twin and not display_available():
        raise DeviceUnavailable("--twin opens MuJoCo's viewer, which needs a display (DISPLAY and WAYLAND_DISPLAY "
                                "are unset); record without --twin, or where there is a display")
    view = None
    if window and device != "terminal":
        # the window first, with a loading frame: building the scene and compiling the safety checks
        # (numba, the first run after an install) take seconds in which the trainee would see nothing
        from roboscope_gym.teleop.window import DisplayUnavailable, OnsiteWindow

        view = OnsiteWindow(title=f"RoboScope: {task_spec(cfg.task).name}")
        try:
            view.open()
        except DisplayUnavailable as e:
            if device == "keyboard" or not person:  # the keyboard reads the window; --window was asked for
                hint = "use --device terminal, or --device expert" if person else "leave out --window"
                raise DeviceUnavailable(f"{e}. Without a display {hint}") from None
            console.print(f"[yellow]no on-site window ({e}); recording without it")
            view = None
        else:
            view.show_message(f"{task_spec(cfg.task).name}: loading", LOADING_LINES)
    # on a fresh install, the control kernels compile in a child process on the other core while the
    # window shows the scene (`recording.warmup`); None when numba's cache has them
    warm = warmup.start(cfg.task, cfg.task_kwargs) if view is not None else None
    # deferred past the loading frame: the session imports LeRobot (seconds)
    from roboscope_gym.recording.session import make_env, open_device, record_session

    try:
        env = make_env(cfg)
        if cfg.speed is None and person:
            cfg = replace(cfg, speed=env.cfg.command.speed_default)
        dev = open_device(device, env, view, policy_path, dart_sigma=dart, dagger=dagger,
                          expert_options=expert_options)
    except BaseException:
        if warm is not None:
            warm.stop()
        raise
    if twin:
        env.render_mode = "human"
    max_frames = env.max_episode_steps if cfg.episode_time_s is None else round(cfg.episode_time_s / env.dt)
    options = f"task options {json.dumps(cfg.task_kwargs)}, " if cfg.task_kwargs else ""
    console.print(f"recording [bold]{env.task_name}[/] from [bold]{dev.name}[/] into {root}: {episodes} episode(s), "
                  f"cameras {', '.join(cfg.cameras) or 'none (state only)'}, {options}"
                  f"{env.cfg.control.rate_hz:.0f} Hz control, {env.cfg.control.fps} fps"
                  + ("" if not person else "\nkeys: Right arrow = next episode, Left arrow = re-record, "
                                    "Esc = end the attempt (again between attempts: end the session)"))
    with progress_bars(console, bold=True) as progress:
        ep_bar = progress.add_task("episodes", total=episodes)
        fr_bar = progress.add_task(f"frames (episode 1 of {episodes})", total=max_frames)
        saved = [0]

        def on_frame(k, n, f):
            if n % 5 == 0:
                progress.update(fr_bar, completed=n, description=f"frames (episode {saved[0] + 1} of {episodes})")
            if twin:
                env.render()

        def on_episode(info):
            saved[0] += 1
            progress.advance(ep_bar)
            # the frame bar starts over for the next episode, and goes away after the last
            progress.update(fr_bar, completed=0, visible=saved[0] < episodes,
                            description=f"frames (episode {saved[0] + 1} of {episodes})")
            progress.console.print(episode_line(saved[0], episodes, info))

        try:
            summary = record_session(cfg, dev, env=env, window=view, on_frame=on_frame, on_episode=on_episode,
                                     warmup=warm)
            if view is not None and cfg.questionnaires and not view.quit_requested:
                # in the window, before it closes (after the last attempt); a closed window: the terminal asks
                asked = window_questionnaires(cfg, summary, view, env.task_name, progress.console)
        except KeyboardInterrupt:
            console.print(f"[yellow]interrupted: {saved_episodes(Path(root))} saved episode(s) in {root} load as they "
                          "are; an episode still being recorded was discarded (add more with --resume)")
            raise SystemExit(130) from None
        finally:
            if warm is not None:
                warm.stop()
            env.close()  # MuJoCo's EGL renderer before SDL's display: SDL tears down EGL state
            if view is not None:
                view.close()
    if cfg.questionnaires and asked is None:
        asked = terminal_questionnaires(cfg, summary, env.task_name, console, questionnaire_input)
    if asked is not None:
        summary["questionnaires"] = asked
    n = len(summary["episodes"])
    if summary.get("discarded_one_frame"):
        console.print(f"[yellow]{len(summary['discarded_one_frame'])} episode(s) ended in their first step "
                      f"({', '.join(summary['discarded_one_frame'])}) and were not kept: LeRobot's statistics need two "
                      "frames")
    console.print(f"saved {n} episode(s) to {root}; load with LeRobotDataset({cfg.dataset_repo_id!r}, "
                  f"root={str(root)!r}, "
                  f"video_backend={video_backend()!r})")
    return summary


def _session_facts(cfg, summary: dict) -> dict:
    return {"trainee": cfg.trainee, "episodes": [int(e["episode_index"]) for e in summary["episodes"]],
            "mode": cfg.mode}


def window_questionnaires(cfg, summary: dict, view, task: str, console: Console) -> list[dict]:
    """The session's questionnaires in the on-site window; each stored as it is answered or skipped
    (a window closed on the way skips the rest)."""
    from roboscope_gym.recording.questionnaire import ask_and_store

    def ask(ins):
        return None if view.quit_requested else view.ask_questionnaire(ins.form())

    return ask_and_store(cfg.questionnaires, ask, Path(cfg.root), task=task,
                         print_fn=lambda text: console.print(escape(text)), **_session_facts(cfg, summary))


def terminal_questionnaires(cfg, summary: dict, task: str, console: Console, input_fn=None) -> list[dict]:
    """The session's questionnaires on the terminal (rich's prompt; `input_fn` in tests)."""
    from roboscope_gym.recording.questionnaire import ask_and_store, ask_in_terminal

    read = input_fn or console.input

    def ask(ins):
        return ask_in_terminal(ins, read, lambda text: console.print(escape(text)))

    return ask_and_store(cfg.questionnaires, ask, Path(cfg.root), task=task,
                         print_fn=lambda text: console.print(escape(text)), **_session_facts(cfg, summary))


def _record_on_ray(cfg, device: str, policy_path: Path | None, options, console: Console) -> dict:
    """`record` with the episodes on Ray workers: a progress bar over the episodes as they come
    back (in any order), each one's line, then the merge and the retry line."""
    where = options.address or "a local Ray instance"
    options_text = f", task options {json.dumps(cfg.task_kwargs)}" if cfg.task_kwargs else ""
    console.print(f"recording [bold]{cfg.task}[/] from [bold]{device}[/] into {cfg.root} on {where}: {cfg.episodes} "
                  f"episode(s) (seeds {cfg.seed}..{cfg.seed + cfg.episodes - 1}), cameras "
                  f"{', '.join(cfg.cameras) or 'none (state only)'}{options_text}")
    with progress_bars(console, bold=True) as progress:
        bar = progress.add_task("episodes", total=cfg.episodes)
        done = [0]

        def on_episode(k, info):
            done[0] += 1
            progress.advance(bar)
            progress.console.print(episode_line(done[0], cfg.episodes, info))

        summary = distributed.record(cfg, device, policy_path, options, on_episode=on_episode)
    ray = summary["ray"]
    console.print(f"saved {len(summary['episodes'])} episode(s) to {cfg.root}, merged from one shard per episode "
                  f"recorded on {ray['workers']} Ray worker(s); {ray['retry_text']}; load with "
                  f"LeRobotDataset({cfg.dataset_repo_id!r}, root={str(cfg.root)!r}, video_backend={video_backend()!r})")
    return summary


def replay(root: Path, episode: int, repo_id: str | None, out: Path | None) -> dict:
    from roboscope_gym.recording.replay import replay_episode

    console = Console()
    with console.status(f"replaying episode {episode} of {root}"):
        r = replay_episode(Path(root), episode, repo_id)
    t = Table(title=f"replay of episode {episode} ({r['task']}, seed {r['seed']}, {r['frames']} frames)")
    t.add_column("joint error (rad)")
    t.add_column("value", justify="right")
    t.add_row("max over frames", f"{r['max_joint_error_rad']:.3g}")
    t.add_row("mean", f"{r['mean_joint_error_rad']:.3g}")
    t.add_row("task state: max over frames", f"{r['max_state_error']:.3g}")
    t.add_row("recorded / replayed success", f"{r['recorded_success']} / {r['replayed_success']}")
    console.print(t)
    ok = r["max_joint_error_rad"] <= 1e-6 and r["max_state_error"] <= 1e-6
    console.print(("[green]reproduced[/]" if ok else "[red]NOT reproduced[/]")
                  + " to 1e-6 (rad; the task state in its units)")
    if out is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        out.mkdir(parents=True, exist_ok=True)
        fig, ax = plt.subplots(figsize=(7, 3))
        ax.semilogy(r["per_frame_error_rad"] + 1e-12)
        ax.axhline(1e-6, color="r", ls="--", label="1e-6 rad")
        ax.set_xlabel("frame")
        ax.set_ylabel("max joint error (rad)")
        ax.legend()
        fig.tight_layout()
        path = out / f"replay_episode_{episode}.png"
        fig.savefig(path, dpi=100)
        console.print(f"wrote {path}")
    return r


def recover(root: Path) -> dict:
    """`roboscope recover`: what was inconsistent, then file by file what was kept, rebuilt,
    moved aside (and why) or rewritten, then what loads. Every name from the dataset is printed
    as text, control characters escaped (`terminal_text`)."""
    r = recover_dataset(Path(root))
    console = Console(highlight=False)
    for line in r["repaired"]:
        console.print(f"[yellow]{escape(terminal_text(line))}", soft_wrap=True)
    width = max((len(f["action"]) for f in r["files"]), default=0)
    for f in r["files"]:
        where = f" -> {f['to']}" if f["action"] == "moved aside" else (
            f" (the previous version: {f['to']})" if f["action"] == "rewritten" else "")
        console.print(f"{f['action']:<{width}}  {escape(terminal_text(f['path']))}{escape(terminal_text(where))}: "
                      f"{escape(terminal_text(f['why']))}", soft_wrap=True)
    if r["quarantine"]:
        q = escape(terminal_text(str(Path(root) / r["quarantine"])))
        console.print((f"nothing was deleted: {len(r['moved'])} file(s) moved aside into {q}" if r["moved"] else
                       f"nothing was deleted or moved aside; the previous version of each file rewritten is in {q}")
                      + " (its manifest.json lists each file, its SHA-256 and why; delete that folder once you are "
                      "sure)", soft_wrap=True)
    elif r["files"]:
        console.print("nothing was deleted or moved aside", soft_wrap=True)
    console.print(f"{escape(terminal_text(str(root)))}: {r['episodes']} saved episode(s), {r['frames']} frames; "
                  "each loads with LeRobot's loader and the first and last frame of each of its videos decode "
                  f"({r['decoded_frames']} frames decoded)", soft_wrap=True)
    if r["episodes_without_metadata"]:
        console.print("[yellow]episodes without roboscope metadata (seed unknown, cannot replay): "
                      f"{r['episodes_without_metadata']}")
    return r
