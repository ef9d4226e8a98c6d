"""What `roboscope record / replay / recover` do for a person at a terminal: build the device and
the window, show progress, print what was saved. The work itself is in `session`, `replay` and
`dataset`."""

from __future__ import annotations

import json
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from roboscope_gym.hardware.errors import HardwareError
from roboscope_gym.recording.dataset import RecordingError, recover as recover_dataset
from roboscope_gym.recording.session import open_device
from roboscope_gym.serialize import jsonable
from roboscope_gym.teleop.device import DeviceUnavailable

#: errors a user can act on: `roboscope` prints them as one "error:" line (cli.py). OSError last: the
#: recorder turns the ones it expects (a full disk, a read-only folder) into RecordingErrors that
#: say what was kept; any other (a file it cannot read) is still the disk's, not a bug
USER_ERRORS = (RecordingError, DeviceUnavailable, ValueError, FileExistsError, OSError, HardwareError)
POLICY_DEVICES = ("expert", "policy")


def episode_columns() -> tuple:
    """The progress bar's columns over a recording's episodes (new ones for each bar)."""
    return (TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
            TimeRemainingColumn())


def episode_line(n: int, episodes: int, info) -> str:
    """The terminal's line for a saved episode (an `EpisodeInfo`): outcome, time, score and pass
    or fail (`info.assessment`, the scorecard's figures), and the task's metrics."""
    a = info.assessment or {}
    if a.get("normalised") is not None:
        score = (f"; score {a['normalised']:.1f} (raw {a['raw']:.1f} s), "
                 + ("[green]passed[/]" if a.get("passed") else "[red]not passed[/]"))
    elif a:
        score = "; no expert reference for this task yet"
    else:
        score = ""
    return (f"episode {n} of {episodes} (dataset episode {info.episode_index}): "
            f"{'success' if info.success else 'no success'} in {info.duration_s:.1f} s ({info.end_reason}){score}; "
            f"metrics {json.dumps(jsonable(info.metrics))}")


def _terminal_recovery(console: Console, input_fn):
    """The recorder's guided recovery on the terminal: the fault, then each step of
    `UrBackend.recover`; True to go on recording, False (q, or no terminal) to stop."""
    from rich.markup import escape

    from roboscope_gym.hardware.recovery import RecoveryAborted, TerminalGuide

    def recover(env, stop: dict, episode: int | None) -> bool:
        saved = (f"episode {episode} was saved (truncated)" if episode is not None
                 else "the next episode could not start")
        console.print(f"[red]hardware stop[/] ({stop.get('reason')}, {stop.get('arm') or 'both'} arm): "
                      f"{escape(str(stop.get('message')))}\n{saved}; the recovery guides you through getting the arms ready")
        guide = TerminalGuide(input_fn=input_fn, print_fn=lambda text: console.print(escape(text)))
        try:
            guide.step("Recover the arms and go on recording?")
            env.runtime.recover(guide)
        except (RecoveryAborted, HardwareError) as e:
            console.print(f"[yellow]recording stopped: {escape(str(e))}; every saved episode stays (add more with --resume)")
            return False
        return True

    return recover


def record(*, task: str, root: Path, device: str, episodes: int, repo_id: str | None, cameras: tuple[str, ...],
           trainee: str, seed: int, reset_time: float | None, episode_time: float | None, speed: float | None,
           rate: float, vcodec: str, realtime: bool | None, window: bool, twin: bool, resume: bool,
           policy_path: Path | None = None, assist: str | None = None, assist_policy: str | None = None,
           authority: float = 0.5, task_kwargs: dict | None = None, ray=None, backend: str = "sim",
           rig: Path | None = None, recovery_input=input) -> dict:
    """`ray` (a `distributed.RayOptions`, with --device expert or policy): the episodes are recorded
    on Ray workers and merged into one dataset (`distributed.record`). `backend` "ur" drives the
    real arms of the `rig` file (or their stand-in); after a hardware stop the episode is saved and
    the guided recovery asks on the terminal (`recovery_input`) whether to go on."""
    from roboscope_gym.recording.session import SessionConfig, make_env, record_session

    console = Console()
    person = device not in POLICY_DEVICES
    assistance = None
    if assist is not None:  # checked before anything is built or written
        from roboscope_gym.policies.assist import Assistance

        assistance = Assistance(mode=assist, authority=authority)
        if assist_policy is None:
            raise ValueError("--assist needs --assist-policy: a baseline's folder (a policies/ script's output) or "
                             "'expert' (the scripted oracle)")
    if backend == "ur":
        if rig is None:
            raise ValueError("--backend ur needs --rig: the trainer's rig file (a template: roboscope rig init rig.toml)")
        if ray is not None:
            raise ValueError("--ray records on simulated workers: leave it out with --backend ur (one trainer, one session)")
        if realtime is False:
            raise ValueError("--fast is for the simulation: the real arms run in real time (leave out --fast with --backend ur)")
        realtime = True
    elif rig is not None:
        raise ValueError("--rig is for --backend ur (the real arms); the simulation needs no rig file")
    cfg = SessionConfig(
        task=task, root=Path(root), episodes=episodes, device=device, repo_id=repo_id, cameras=cameras, trainee=trainee,
        seed=seed, realtime=person if realtime is None else realtime, backend=backend, rig=rig,
        recovery=_terminal_recovery(console, recovery_input) if backend == "ur" else None,
        reset_time_s=(5.0 if person else 0.0) if reset_time is None else reset_time, episode_time_s=episode_time,
        speed=speed, control_rate_hz=rate, vcodec=vcodec,
        resume=resume, assistance=assistance, assist_policy=None if assist_policy is None else str(assist_policy),
        task_kwargs=task_kwargs or None,
    )
    # before the env is built: a quick, clear refusal (DemoWriter checks again, with the env's features)
    from roboscope_gym.recording.dataset import check_destination, require_dataset

    if ray is not None:
        if person:
            raise ValueError(f"--ray records the scripted expert or a policy (--device expert or policy), "
                             f"not a person at --device {device}")
        if resume or twin:
            raise ValueError("--ray records into a new dataset, headless: leave out " + ("--resume" if resume else "--twin"))
        if device == "policy" and policy_path is None:
            raise ValueError("--device policy needs --policy-path (a lerobot-train pretrained_model folder)")
    if resume:
        require_dataset(Path(root), "; --resume adds episodes to an existing dataset")
    else:
        check_destination(Path(root))
    if ray is not None:
        return _record_on_ray(cfg, device, policy_path, ray, console)
    if twin:
        from roboscope_gym.display import display_available

        if not display_available():
            raise DeviceUnavailable("--twin opens MuJoCo's viewer, which needs a display (DISPLAY and WAYLAND_DISPLAY "
                                    "are unset); record without --twin, or where there is a display")
    env = make_env(cfg)
    if cfg.speed is None and person:
        cfg.speed = env.cfg.command.speed_default
    view = None
    if window and person and device != "terminal":
        from roboscope_gym.teleop.window import ConsoleWindow, DisplayUnavailable

        view = ConsoleWindow(title=f"RoboScope: {env.task_name}")
        try:
            view.open()
        except DisplayUnavailable as e:
            if device == "keyboard":
                raise DeviceUnavailable(f"{e}. Without a display use --device terminal, or --device expert") from None
            console.print(f"[yellow]no on-site window ({e}); recording without it")
            view = None
    dev = open_device(device, env, view, policy_path)
    if twin:
        env.render_mode = "human"
    max_frames = env.max_episode_steps if episode_time is None else int(round(episode_time / env.dt))
    columns = episode_columns()
    options = f"task options {json.dumps(task_kwargs)}, " if task_kwargs else ""
    console.print(f"recording [bold]{env.task_name}[/] from [bold]{dev.name}[/] into {root}: {episodes} episode(s), "
                  f"cameras {', '.join(cameras) or 'none (state only)'}, {options}"
                  f"{env.cfg.control.rate_hz:.0f} Hz control, {env.cfg.control.fps} fps"
                  + ("" if not person else "\nkeys: Right arrow = next episode, Left arrow = re-record, Esc = stop"))
    with Progress(*columns, console=console) as progress:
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
            summary = record_session(cfg, dev, env=env, window=view, on_frame=on_frame, on_episode=on_episode)
        except KeyboardInterrupt:
            from roboscope_gym.recording.durability import saved_episodes

            console.print(f"[yellow]interrupted: {saved_episodes(Path(root))} saved episode(s) in {root} load as they are; "
                          "an episode still being recorded was discarded (add more with --resume)")
            raise SystemExit(130) from None
        finally:
            env.close()  # MuJoCo's EGL renderer before SDL's display: SDL tears down EGL state
            if view is not None:
                view.close()
    n = len(summary["episodes"])
    if summary.get("discarded_one_frame"):
        console.print(f"[yellow]{len(summary['discarded_one_frame'])} episode(s) ended in their first step "
                      f"({', '.join(summary['discarded_one_frame'])}) and were not kept: LeRobot's statistics need two frames")
    from roboscope_gym.recording.video import video_backend

    console.print(f"saved {n} episode(s) to {root}; load with LeRobotDataset({cfg.dataset_repo_id!r}, root={str(root)!r}, "
                  f"video_backend={video_backend()!r})")
    return summary


def _record_on_ray(cfg, device: str, policy_path: Path | None, options, console: Console) -> dict:
    """`record` with the episodes on Ray workers: a progress bar over the episodes as they come
    back (in any order), each one's line, then the merge and the retry line."""
    from roboscope_gym.distributed import record as distributed

    where = options.address or "a local Ray instance"
    options_text = f", task options {json.dumps(cfg.task_kwargs)}" if cfg.task_kwargs else ""
    console.print(f"recording [bold]{cfg.task}[/] from [bold]{device}[/] into {cfg.root} on {where}: {cfg.episodes} "
                  f"episode(s) (seeds {cfg.seed}..{cfg.seed + cfg.episodes - 1}), cameras "
                  f"{', '.join(cfg.cameras) or 'none (state only)'}{options_text}")
    with Progress(*episode_columns(), console=console) as progress:
        bar = progress.add_task("episodes", total=cfg.episodes)
        done = [0]

        def on_episode(k, info):
            done[0] += 1
            progress.advance(bar)
            progress.console.print(episode_line(done[0], cfg.episodes, info))

        summary = distributed.record(cfg, device, policy_path, options, on_episode=on_episode)
    ray = summary["ray"]
    from roboscope_gym.recording.video import video_backend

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
    t.add_row("recorded / replayed success", f"{r['recorded_success']} / {r['replayed_success']}")
    console.print(t)
    ok = r["max_joint_error_rad"] <= 1e-6
    console.print(("[green]reproduced[/]" if ok else "[red]NOT reproduced[/]") + " to 1e-6 rad")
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
    r = recover_dataset(Path(root))
    console = Console()
    for line in r["repaired"]:
        console.print(f"[yellow]{line}")
    if r["removed"]:
        console.print(f"removed what no saved episode uses: {', '.join(r['removed'])}")
    console.print(f"{root}: {r['episodes']} saved episode(s), {r['frames']} frames; each loads with LeRobot's loader and "
                  f"the first and last frame of each of its videos decode ({r['decoded_frames']} frames decoded)")
    if r["episodes_without_metadata"]:
        console.print(f"[yellow]episodes without roboscope metadata (seed unknown, cannot replay): {r['episodes_without_metadata']}")
    return r
