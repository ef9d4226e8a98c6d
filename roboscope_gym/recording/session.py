"""A recording session: episodes of one task from one device into one LeRobot dataset.

Episode control follows LeRobot's recorder: NEXT ends the episode early and saves it, RERECORD
throws it away and records it again (same seed), STOP saves it and ends the session. Between
episodes a reset phase (`reset_time_s`, real-time sessions) shows the new scene while the tools
are held. Ctrl-C, a crash, a full disk or an unplugged device loses at most the episode in
progress: every save is atomic per episode (`DemoWriter.save`; what is guaranteed is in
`durability`), and `finally:` discards the episode in progress and finalizes the rest.

The trainee's scorecard: each saved episode is scored as it is recorded (a `LiveEpisode` filled
from the frames' infos; `assessment.scorecard`), the score goes into its metadata line
(``assessment``), and the window (one with ``show_scorecard``) shows the card for
`scorecard_s`; during the episode its overlay counts down to the episode's limit (the task's
cut-off by default) beside the proficiency target.

The supervisor's **interventions** (a device with ``interventions``: the remote console's
emergency stop and takeover) pause the attempt: while one holds, the attempt's clock (the overlay's
time, the countdown, the episode's limit) stands still and the frames, still recorded (replay needs
every tick), are left out of the trainee's scorecard. The episode's metadata lists each
intervention (`EpisodeInfo.interventions`), its scorecard's time leaves them out, and it is not
scored as a pass or a fail (its scorecard says so: `Scorecard.interventions`). The device is read
once per frame: a pause is counted in whole frames (40 ms at 25 Hz).
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from roboscope_gym.assessment.episode import AssessmentError, LiveEpisode
from roboscope_gym.assessment.scorecard import Scorecard, attempt_history, countdown, scorecard
from roboscope_gym.assessment.scores import load_reference
from roboscope_gym.checkpoint import CheckpointError
from roboscope_gym.dataset.writer import (
    DemoWriter,
    EpisodeInfo,
    RecordingError,
    assessment_arrays,
    check_destination,
    read_episode_info,
    safety_arrays,
    safety_summary,
    tool_arrays,
)
from roboscope_gym.envs.base import OBS_KEYS, RoboScopeEnv
from roboscope_gym.hardware.errors import HardwareError
from roboscope_gym.model.markers import SceneState
from roboscope_gym.model.scene import home_qpos
from roboscope_gym.policies.assist import MODE_CODE, AssistedDevice, blend_text, draw_ghost
from roboscope_gym.policies.evaluate import resolve_action_mode
from roboscope_gym.recording.render_thread import RenderThread
from roboscope_gym.recording.settings import SessionConfig
from roboscope_gym.recording.warmup import Warmup
from roboscope_gym.safety import WATCHDOG_RULE, SafetyEvent
from roboscope_gym.teleop.device import END, ESTOP_REASON, NEXT, RERECORD, STOP, InputDevice
from roboscope_gym.teleop.devices import make_device
from roboscope_gym.teleop.devices.keyboard import KEY_HELP
from roboscope_gym.teleop.devices.policy import (
    DART_ELEMENTS,
    DaggerDevice,
    DartDevice,
    dagger_device,
    expert_device,
    lerobot_policy_device,
)
from roboscope_gym.teleop.loop import Frame, TeleopLoop, apply_speed_input, finish_jobs
from roboscope_gym.teleop.protocol import TeleopEnv
from roboscope_gym.teleop.window import SafetyPanel

#: how long the window shows the task's instruction line at the start of an episode (s)
INSTRUCTION_S = 8.0
#: the shortest episode kept (frames): see `record_session`
MIN_EPISODE_FRAMES = 2


def make_env(cfg: SessionConfig) -> RoboScopeEnv:
    # no camera: kinematics only (the state observation, nothing rendered)
    return RoboScopeEnv(cfg.task, obs_type="pixels_agent_pos" if cfg.cameras else "state", cameras=cfg.cameras,
                        image_size=cfg.image_size, control_rate_hz=cfg.control_rate_hz, task_kwargs=cfg.task_kwargs,
                        backend=cfg.backend, rig=cfg.rig)


def _frame_dict(env: TeleopEnv, obs: dict, env_state: np.ndarray, f: Frame, done: bool, before: dict) -> dict:
    """The dataset frame for step t: the observation the action was taken at, the action, and
    what followed (reward, success, done, the step's safety events); `before` is the env's info
    at the observation (the reset's, or the step before's: its tool targets and poses)."""
    out = {
        "observation.state": obs["agent_pos"],
        "observation.environment_state": env_state,
        "action": f.action,
        "tick_commands": f.tick_commands,
        "next.reward": np.array([f.reward], np.float32),
        "next.success": np.array([bool(f.info["is_success"])]),
        "next.done": np.array([done]),
        "task": env.task_description,
        **safety_arrays(f.info["safety_events"], env.runtime.safety_rules, f.first_tick, env.ticks_per_step),
        **assessment_arrays(f.info["assess"], f.info["task_events"], env.task.event_kinds),
        **tool_arrays(before, f.info),
    }
    for cam, img in obs.get("pixels", {}).items():
        out[f"observation.images.{cam}"] = img
    return out


def record_session(cfg: SessionConfig, device: InputDevice, env: TeleopEnv | None = None, window=None,
                   on_frame: Callable[[int, int, Frame], None] | None = None,
                   on_episode: Callable[[EpisodeInfo], None] | None = None, warmup: Warmup | None = None) -> dict:
    """Record `cfg.episodes` episodes; returns a summary. `window` (optional) has
    ``show(images, overlay)``, and ``show_scorecard(images, card)`` to show the scorecard;
    `on_frame(episode, frame_index, frame)` and `on_episode(info)` are progress hooks."""
    env = env or make_env(cfg)
    assist: AssistedDevice | None = None  # the assisted device, with assistance
    if cfg.assistance is not None:
        if cfg.assist_policy is None:
            raise RecordingError("assistance needs its policy: give assist_policy (--assist-policy), a baseline's "
                                 "folder or 'expert'")
        device = assist = AssistedDevice(device, env, cfg.assist_policy, cfg.assistance)
    device.open()  # an unavailable device fails here, before anything is written
    writer: DemoWriter | None = None
    opening: Future[DemoWriter] | None = None
    try:
        if window is not None and not cfg.resume:
            # LeRobot's import (~9 s, more on a cold start) in a thread: the window shows the scene
            # meanwhile; the writer is awaited before the attempt's first frame (`_reset_phase`). The
            # destination's checks run here first, so a refused folder is refused at once as before.
            check_destination(Path(cfg.root))
            _preview(cfg, env, window)  # before the writer's thread and the reset: neither slows it
            pool = ThreadPoolExecutor(1, thread_name_prefix="roboscope-writer")
            opening = pool.submit(DemoWriter, Path(cfg.root), cfg.dataset_repo_id, env, vcodec=cfg.vcodec,
                                  assisted=assist is not None)
            pool.shutdown(wait=False)  # the job runs on; its thread ends with it
        else:
            writer = DemoWriter(Path(cfg.root), cfg.dataset_repo_id, env, vcodec=cfg.vcodec, resume=cfg.resume,
                                assisted=assist is not None)
            if window is not None:
                _preview(cfg, env, window)
    except BaseException:
        device.close()
        raise
    waits = _Waits(opening, warmup)
    if cfg.speed is not None:
        env.runtime.set_speed(cfg.speed)
    max_frames = env.max_episode_steps if cfg.episode_time_s is None else round(cfg.episode_time_s / env.dt)
    loop = TeleopLoop(env, device, realtime=cfg.realtime)
    saved: list[EpisodeInfo] = []
    short: list[str] = []  # the end reasons of episodes too short to keep (one frame)
    stopped = False
    t_start = time.perf_counter()
    renders = None
    # the package's references are of the tasks' default options: none for other options (the card says so)
    reference = None if cfg.task_kwargs else _reference(env.task_name)
    limit_s = max_frames * env.dt
    target_s = reference.proficiency_time_s if reference is not None else None
    if cfg.realtime:
        renders = RenderThread(env.model, env.cameras, env.image_size)
    try:
        while len(saved) < cfg.episodes and not stopped:
            k = writer.num_episodes if writer is not None else 0  # a writer still opening: a new dataset
            seed = cfg.seed + k
            if seed < 0:
                raise RecordingError(f"episode {k} of the dataset would use seed {cfg.seed} + {k} = {seed}: Gymnasium "
                                     f"takes no negative seed; give a seed >= {-k} (--seed)")
            try:
                obs, before = env.reset(seed=seed)
            except HardwareError as e:
                # the arms cannot start the episode (a stop not cleared, a fault while moving to the start)
                if cfg.recovery is None:
                    raise
                if _recovered(cfg, env, e.to_dict(), None):
                    continue
                stopped = True  # given up: the session ends, every saved episode stays
                break
            device.reset()
            if isinstance(device, DartDevice):  # the episode's noise: the same for the same seed, resumed or not
                device.reseed(seed)
            device.observe(obs)
            env_state = env.environment_state()
            if window is not None and (waits.pending() or
                                       (cfg.realtime and (cfg.reset_time_s > 0 or cfg.wait_for_start))):
                start = _reset_phase(cfg, env, device, window, len(saved), waits)
                if start == STOP:
                    stopped = True
                    break
            if writer is None:
                assert opening is not None
                writer = opening.result()  # done (the reset phase waited for it); its error, if any, is raised here
            loop.reset_stats()
            # a panel per attempt: its clock (the runtime's elapsed time) starts again at 0, and the
            # lines of the attempt before would be shown, and counted, in this one
            panel = SafetyPanel()
            started = datetime.now(UTC).isoformat(timespec="seconds")
            episode_events = []
            live = LiveEpisode(env, trainee=cfg.trainee, seed=seed, task_kwargs=cfg.task_kwargs)
            pauses = Pauses(env.dt)
            modes: dict[str, int] = {}
            authority: list[float] = []
            loop.start()
            reason = ""
            pending: list[Callable[..., object]] = []
            frames = 0
            while not reason:
                f = loop.run_step(pending, render=not cfg.realtime)
                frames += 1
                paused = pauses.step(frames - 1, getattr(device, "interventions", ()))
                if RERECORD in f.events:
                    reason = RERECORD
                elif STOP in f.events or getattr(window, "quit_requested", False):
                    reason, stopped = "stop", True  # Esc, or the window was closed
                elif NEXT in f.events or END in f.events:
                    reason = "next"
                elif f.truncated:
                    # a hardware stop (ur backend), a measured safety stop (safety.measured) or an
                    # unstable simulation
                    reason = ("hardware_stop" if "hardware_stop" in f.info else
                              "safety_stop" if "safety_stop" in f.info else "truncated")
                elif f.terminated:
                    reason = "done"
                elif frames - pauses.frames >= max_frames:
                    reason = "time"  # the attempt's clock: paused frames do not count
                if reason == RERECORD:
                    break
                episode_events.extend(f.info["safety_events"])
                if not paused:  # the trainee's frames: the scorecard's
                    live.add(f.action, pauses.shifted(f.info, env.ticks_per_step))
                row = _frame_dict(env, obs, env_state, f, bool(reason), before)
                if isinstance(device, DartDevice | DaggerDevice):  # the expert's command, not the one executed
                    row["action"] = device.recorded_action.astype(np.float32)
                before = f.info
                if assist is not None:
                    row |= _assist_arrays(assist)
                    modes[assist.settings.mode] = modes.get(assist.settings.mode, 0) + 1
                    if assist.settings.mode == "shared":
                        authority.append(assist.settings.authority)
                draw: list[Callable[..., object]] = []
                if window is not None:
                    panel.add(labelled(f.info["safety_events"]), env.runtime.elapsed)
                    attempt_s = (frames - pauses.frames) * env.dt
                    shown = countdown(attempt_s, limit_s, target_s)
                    extra = {"time": attempt_s, "countdown": shown}
                    if paused:
                        extra |= {"countdown": f"{shown}   PAUSED", "paused": pauses.text(paused)}
                    n_saved = len(saved)
                    draw = [lambda f=f, n=n_saved, x=extra, p=panel: _draw(
                        window, env, _with_ghost(device, env, f.obs.get("pixels", {})),
                        {**_overlay(env, f, n, cfg, p, device), **x, "captured_s": f.time})]
                if renders is not None:
                    # this step's images (the next frame's observation) render in their own thread;
                    # in the next step's tick slack, one job per slot: pick them up, draw the window
                    # (as soon as they are there: what the trainee sees is not delayed by the saving),
                    # save the frame before this one
                    assert f.scene is not None  # run_step(render=False) keeps the scene
                    renders.submit(frames, f.scene)
                    pending = [lambda f=f, key=frames: _pick_up(renders, key, f), *draw,
                               lambda row=row, w=writer: w.add(row)]
                else:
                    writer.add(row)
                    pending = draw
                assert f.env_state is not None  # run_step sets it
                obs, env_state = f.obs, f.env_state
                if on_frame is not None:
                    on_frame(k, frames, f)
            if reason == RERECORD:
                writer.discard()
                continue
            finish_jobs(pending)  # the last frame's saving (and drawing) that no next step will run
            if frames < MIN_EPISODE_FRAMES:
                # LeRobot 0.6's statistics of a multi-dimensional feature have another shape for a
                # one-frame episode than for longer ones, and the dataset's aggregate then fails:
                # such an episode (ended in its first step) is not kept, and said so
                writer.discard()
                short.append(reason)
                if reason == "hardware_stop" and not _recovered(cfg, env, f.info["hardware_stop"], None):
                    stopped = True
                if stopped:
                    break
                continue
            interventions = pauses.close(frames)
            assistance = None if assist is None else {
                "policy": assist.policy_name, "frames_by_mode": modes,
                "shared_authority_mean": float(np.mean(authority)) if authority else None}
            card = _scorecard(live, reason, reference, cfg.root, k, device=device.name, mode=cfg.mode,
                              assistance=assistance, hardware_stop=f.info.get("hardware_stop"),
                              interventions=interventions)
            info = EpisodeInfo(
                episode_index=k, seed=seed, trainee=cfg.trainee, device=device.name, task=env.task_name,
                success=bool(f.info["is_success"]), duration_s=frames * env.dt, frames=frames,
                control_rate_hz=env.cfg.control.rate_hz, end_reason=reason, metrics=dict(f.info["metrics"]),
                loop=loop.stats.summary() if cfg.realtime else None, env_rate_hz=env.cfg.control.env_rate_hz,
                safety=safety_summary(episode_events), recorded_at=started,
                assessment=card.assessment() if card is not None else None,
                labels=_labels(cfg, k, seed, device), task_kwargs=cfg.task_kwargs or None,
                assistance=assistance,
                backend=env.runtime.backend.name, hardware_stop=f.info.get("hardware_stop"), mode=cfg.mode,
                interventions=interventions or None,
            )
            writer.save(info)
            saved.append(info)
            if on_episode is not None:
                on_episode(info)
            show_card = (card is not None and cfg.scorecard_hold_s > 0 and hasattr(window, "show_scorecard")
                         and not getattr(window, "quit_requested", False))
            if show_card and _scorecard_phase(cfg.scorecard_hold_s, env, device, window, f.obs.get("pixels", {}),
                                              card) == STOP:
                stopped = True
            if reason == "hardware_stop" and not stopped:
                # the arms stopped; the episode is saved: recover and go on, or stop here
                stopped = not _recovered(cfg, env, f.info["hardware_stop"], k)
    finally:
        # whatever happened: the episode in progress is discarded, everything saved stays loadable
        try:
            if writer is None and opening is not None and opening.exception() is None:
                writer = opening.result()  # the session ended while it opened: closed like any other
            if writer is not None:
                writer.close()
        finally:
            device.close()
            if renders is not None:
                renders.close()
    return {"root": str(cfg.root), "repo_id": cfg.dataset_repo_id, "episodes": [i.__dict__ for i in saved],
            "stopped": stopped, "wall_s": time.perf_counter() - t_start, "discarded_one_frame": short}


def _recovered(cfg: SessionConfig, env: TeleopEnv, stop: dict, episode: int | None) -> bool:
    """After a hardware stop: the session's guided recovery (`SessionConfig.recovery`); True to go
    on recording, False to stop (no recovery given, or the user gave it up)."""
    return cfg.recovery is not None and bool(cfg.recovery(env, stop, episode))


def _assist_arrays(device) -> dict:
    """An assisted frame's `ASSIST_FEATURES`: the mode and authority on at the step's end, and the
    trainee's own command at its last tick."""
    s = device.settings
    return {"assist.mode": np.array([MODE_CODE[s.mode]], np.uint8),
            "assist.authority": np.array([s.authority], np.float32),
            "assist.trainee_action": np.asarray(device.trainee_action, np.float32)}


def _reference(task: str):
    """The task's expert reference, or None when none ships yet (the card says so)."""
    try:
        return load_reference(task)
    except AssessmentError:
        return None


#: what the panel calls the loop's stop for an emergency stop (the data keep it as the watchdog's:
#: the recording's features are those of every session)
ESTOP_LABEL = "e-stop"


def labelled(events: list[SafetyEvent]) -> list[SafetyEvent]:
    """`events` as the safety panel shows them: the loop's stop for an emergency stop (a hold whose
    reason is `ESTOP_REASON`'s) is the e-stop's, not the input watchdog's."""
    return [dataclasses.replace(e, rule=ESTOP_LABEL) if e.rule == WATCHDOG_RULE and e.message.startswith(ESTOP_REASON)
            else e for e in events]


class Pauses:
    """The interventions of one attempt, frame by frame: each kind's intervals (frames) with who
    did it, and how many frames any of them held (the attempt's clock stands still in those)."""

    def __init__(self, dt: float) -> None:
        self.dt = dt
        self.frames = 0  # frames any intervention held
        self._open: dict[str, tuple[int, str]] = {}  # kind -> (first frame, by)
        self.done: list[dict] = []

    def step(self, frame: int, active) -> tuple[tuple[str, str], ...]:
        """The interventions holding at the end of `frame` (the device's ``interventions``: (kind,
        by) pairs); returns them (empty: the attempt's clock ran in this frame)."""
        now = tuple(active or ())
        kinds = dict(now)
        for kind in [k for k in self._open if k not in kinds or kinds[k] != self._open[k][1]]:
            self._end(kind, frame)
        for kind, by in kinds.items():
            self._open.setdefault(kind, (frame, by))
        if now:
            self.frames += 1
        return now

    def _end(self, kind: str, end: int) -> None:
        first, by = self._open.pop(kind)
        self.done.append({"kind": kind, "by": by, "t_s": round(first * self.dt, 6),
                          "duration_s": round((end - first) * self.dt, 6), "frames": [first, end]})

    def close(self, frames: int) -> list[dict]:
        """Every intervention of the attempt (`frames` long), in the order they began."""
        for kind in list(self._open):
            self._end(kind, frames)
        return sorted(self.done, key=lambda d: (d["frames"][0], d["kind"]))

    def shifted(self, info: dict, ticks_per_step: int) -> dict:
        """A step's info for the trainee's scorecard, its safety events' ticks counted without the
        paused frames (the scorecard's episode leaves them out)."""
        if not self.frames:
            return info
        shift = self.frames * ticks_per_step
        return {**info, "safety_events": [dataclasses.replace(e, tick=e.tick - shift) if e.tick >= 0 else e
                                          for e in info.get("safety_events", ())]}

    @property
    def paused_s(self) -> float:
        return self.frames * self.dt

    @staticmethod
    def text(active) -> str:
        """The overlay's words for what pauses the attempt now."""
        words = {"estop": "the {by}'s emergency stop is on", "takeover": "the {by} holds the lock"}
        return "PAUSED: " + " and ".join(words.get(kind, kind + " ({by})").format(by=by) for kind, by in active)


def _scorecard(live: LiveEpisode, reason: str, reference, root: Path, index: int, device: str = "", mode: str = "",
               assistance: dict | None = None, hardware_stop: dict | None = None,
               interventions: list[dict] | None = None) -> Scorecard | None:
    """The episode's scorecard against the trainee's earlier attempts in the dataset (before episode
    `index`, this session's included), with who drove it (the device, learned assistance, a stop of
    the real arms, the supervisor's interventions: the card does not count what is not the
    trainee's own); None for an episode too short to score."""
    if len(live.rows) < 2:  # the metrics need two frames
        return None
    try:
        ep = live.episode(reason)
        ep.device, ep.mode, ep.assistance, ep.hardware_stop = device, mode, assistance, hardware_stop
        ep.interventions = list(interventions or ())
        history = attempt_history(read_episode_info(root), ep.trainee, ep.task, before=index)
        return scorecard(ep, reference, history)
    except Exception as e:  # noqa: BLE001 - scoring never costs the trainee the episode being saved
        warnings.warn(f"episode {index} was not scored ({type(e).__name__}: {e}); it is saved without its scorecard",
                      RuntimeWarning, stacklevel=2)
        return None


def _scorecard_phase(hold_s: float, env: TeleopEnv, device: InputDevice, window, pixels: dict, card) -> str:
    """Show `card` over the episode's last image for `hold_s`, keeping the device's events flowing:
    the Right arrow (NEXT) dismisses it, Esc (`_ends_session`) or closing the window stops the
    session. Returns STOP, NEXT or "" (time ran out)."""
    t_end = time.perf_counter() + hold_s
    while time.perf_counter() < t_end:
        inp = device.poll(None)
        apply_speed_input(env.runtime, inp)
        if _ends_session(device, inp.events) or getattr(window, "quit_requested", False):
            return STOP
        if NEXT in inp.events:
            return NEXT
        window.show_scorecard(pixels, card)
        time.sleep(0.04)
    return ""


def _ends_session(device: InputDevice, events) -> bool:
    """Between attempts: STOP ends the session, and so does END (Esc) from a device whose person
    runs the session (on site; `InputDevice.owns_session`), not the remote console's trainee."""
    return STOP in events or (END in events and getattr(device, "owns_session", True))


def _pick_up(renders, key: int, f: Frame) -> bool:
    """The loop's job for a frame's images: False (try after the next tick) until they are rendered."""
    if not renders.ready(key):
        return False
    f.obs["pixels"] = renders.result(key)
    return True


def _help(device_name: str) -> tuple[str, ...]:
    return KEY_HELP if device_name == "keyboard" else KEY_HELP[-1:]  # the episode keys for everyone


def _with_ghost(device, env: TeleopEnv, pixels: dict) -> dict:
    """The frame's images with the assistant's ghost drawn in the endoscope view (mode ghost)."""
    a = getattr(device, "assistant", None)
    if a is None or a.settings.mode != "ghost" or a.path is None or "endoscope" not in pixels:
        return pixels

    return {**pixels, "endoscope": draw_ghost(pixels["endoscope"], env, "endoscope", a.path)}


def _overlay(env: TeleopEnv, f: Frame, episode: int, cfg: SessionConfig, panel: SafetyPanel, device=None) -> dict:
    """The window's text; `episode` counts this session's episodes from 0 (not the dataset's index)."""
    help_lines = _help(cfg.device)
    s = getattr(device, "settings", None)
    blend_line = {}
    if s is not None:  # an assisted session: what is on, and the keys that switch it
        on = {"off": "off", "shared": f"shared control, authority {s.authority:.1f}", "haptic": "haptic guidance",
              "ghost": "ghost tool"}[s.mode]
        help_lines = (*help_lines, f"assistance: {on}   F5: mode   F6/F7: authority -/+")
        suggestion = device.assistant.suggestion
        if s.mode == "shared" and suggestion is not None:  # the blend: who moves each tool now
            blend_line = {"assist": blend_text(device.trainee_action, suggestion, s.authority)}
    return {
        "episode": f"{episode + 1}/{cfg.episodes}",
        "time": env.runtime.elapsed,
        "status": "success" if f.info["is_success"] else env.task_name,
        "speeds": env.runtime.speeds,
        "rcm_error_mm": 1e3 * np.asarray(f.info["rcm_error"]),
        "metrics": f.info["metrics"],
        # the task's own instruction, for the episode's first seconds (the countdown shows it too)
        **({"instruction": env.task_description} if env.runtime.elapsed < INSTRUCTION_S else {}),
        # what is next, with which tool, and what was just done (`Task.guidance`)
        **({"guidance": guide()} if (guide := getattr(env, "task_guidance", None)) is not None else {}),
        **blend_line,
        "safety": panel.lines(env.runtime.elapsed),
        "help": help_lines,
    }


def _draw(window, env: TeleopEnv, pixels: dict, overlay: dict) -> None:
    """The window's job for one frame: apply speeds chosen on its sliders (with devices other
    than the keyboard, which reads them itself), then draw."""
    take = getattr(window, "take_speed_requests", None)
    if take is not None:
        for tool, value in take():  # the slider's values lie in its range
            env.runtime.set_speed(value, tool)
        overlay["speeds"] = env.runtime.speeds
    show(window, pixels, overlay)


def show(window, pixels: dict, overlay: dict) -> None:
    """Draw a frame: side-by-side stereo (a VR headset) when both stereo cameras are there."""
    if "stereo_left" in pixels and "stereo_right" in pixels and hasattr(window, "show_stereo"):
        window.show_stereo(pixels["stereo_left"], pixels["stereo_right"], overlay)
    else:
        window.show(pixels, overlay)


class _Waits:
    """What the session's first attempt waits for besides the trainee: the dataset writer opening
    in its thread (LeRobot's import) and the control kernels compiling in a child process
    (`recording.warmup`, a fresh install only)."""

    def __init__(self, opening: Future | None, warmup: Warmup | None) -> None:
        self.opening, self.warmup = opening, warmup
        self.t0 = time.perf_counter()

    def pending(self) -> str:
        """What is still being prepared, in words ("" when nothing)."""
        if self.warmup is not None and not self.warmup.done():
            return (f"compiling the controls, {self.warmup.elapsed():.0f} s (the first run after an install: "
                    "about half a minute)")
        if self.opening is not None and not self.opening.done():
            return f"opening the dataset, {time.perf_counter() - self.t0:.0f} s"
        return ""


def _preview(cfg: SessionConfig, env: TeleopEnv, window) -> None:
    """The scene before the first reset, in the window: the box, its task's objects where the model
    puts them and the tools at the configuration's home seeds (`home_qpos(exact=False)`). The reset
    places the tools by the arms' kinematics, whose compiled kernels (numba) take seconds to build
    on the first run after an install, and LeRobot's import in the writer's thread slows it further
    (they share the interpreter's lock): this frame needs neither, so the trainee sees the scene
    within seconds of launch. The simulation only: on the real arms a picture of the tools at home
    would show a pose they are not in. A window that draws the images it is given only (the
    on-site window, `draws_given_images`)."""
    if (not isinstance(env, RoboScopeEnv) or cfg.backend != "sim" or "pixels" not in OBS_KEYS[env.obs_type]
            or not getattr(window, "draws_given_images", False)):
        return
    d = env.data
    state = SceneState(home_qpos(env.model, env.cfg, exact=False), d.mocap_pos.copy(), d.mocap_quat.copy())
    _draw(window, env, env.render_scene(state), {
        "episode": f"1/{cfg.episodes}", "status": "getting ready: placing the tools",
        "speeds": env.runtime.speeds, "help": (env.task_description, *_help(cfg.device))})


def _reset_phase(cfg: SessionConfig, env: TeleopEnv, device: InputDevice, window, episode: int,
                 waits: _Waits | None = None) -> str:
    """Show the new scene for `reset_time_s` with the tools held, so the trainee gets ready, and
    for as long as `waits` has something pending. The device's input counts: its speed keys and
    slider set the speeds, Esc (`_ends_session`) ends the session and the Right arrow (NEXT) starts the episode
    now (once nothing is pending). Returns STOP, NEXT or "" (time ran out)."""
    obs = env.observation()
    timed = cfg.realtime and (cfg.reset_time_s > 0 or cfg.wait_for_start)
    t_end = time.perf_counter() + (0.0 if not timed else float("inf") if cfg.wait_for_start else cfg.reset_time_s)
    next_asked = False
    while (left := t_end - time.perf_counter()) > 0 or (waits is not None and waits.pending()):
        inp = device.poll(None)  # keep the device's events flowing (the window stays responsive)
        apply_speed_input(env.runtime, inp)
        if _ends_session(device, inp.events) or getattr(window, "quit_requested", False):
            return STOP
        next_asked = next_asked or NEXT in inp.events
        waiting = waits.pending() if waits else ""
        if next_asked and not waiting:
            return NEXT
        status = (f"getting ready: {waiting}" if waiting and (left <= 0 or next_asked) else
                  "ready: press Start (or the Right arrow) to begin" if cfg.wait_for_start
                  else f"starting in {left:.0f} s (Right arrow: start now)")
        _draw(window, env, obs.get("pixels", {}), {
            "episode": f"{episode + 1}/{cfg.episodes}", "status": status,
            "speeds": env.runtime.speeds, "help": (env.task_description, *_help(cfg.device)),
            **({"guidance": guide()} if (guide := getattr(env, "task_guidance", None)) is not None else {})})
        time.sleep(0.04)
    return NEXT if next_asked else ""


def _labels(cfg: SessionConfig, k: int, seed: int, device) -> dict | None:
    """Episode k's `EpisodeInfo.labels`: the session's, and DART's noise where the device adds it."""
    labels = cfg.labels(k, seed) if callable(cfg.labels) else cfg.labels
    if isinstance(device, DartDevice):
        labels = {**(labels or {}), "dart_sigma": device.sigma, "dart_elements": list(DART_ELEMENTS)}
    if getattr(device, "expert_options", None):
        labels = {**(labels or {}), "expert_options": dict(device.expert_options)}
    if isinstance(device, DaggerDevice):
        labels = {**(labels or {}), "dagger": {"driver": str(device.driver_path), "labels": "scripted expert"}}
    return labels


def require_rate_checkpoint(path) -> None:
    """A `CheckpointError` unless the checkpoint at `path` was trained on rate actions (its card's or
    its training dataset's action mode, `policies.evaluate.resolve_action_mode`): a recording's env
    takes rates, and a policy trained on absolute targets read as rates moves the tools anywhere."""
    mode = resolve_action_mode(str(path))
    if mode["action_mode"] != "rate":
        raise CheckpointError(f"{path} was trained on {mode['action_mode']} actions ({mode['action_mode_from']}): "
                              "a recording drives the tools with rate commands; run it with `roboscope eval`, which "
                              "sets the env's action mode, or record with a checkpoint trained on rate actions")


def open_device(name: str, env, window=None, policy_path: Path | None = None, dart_sigma: float = 0.0,
                dagger: bool = False, expert_options: dict | None = None):
    """The input device called `name` for `env` (unwrapped); the keyboard reads `window`'s keys.
    `dart_sigma` > 0 (the expert only): its action executed with that noise, recorded without it
    (`DartDevice`; each episode's noise seeded with the episode's seed). `dagger` (a policy only):
    the policy drives and the scripted expert's command at each state is recorded (`DaggerDevice`).
    `expert_options` (the expert only): its constructor's options (`tasks.make_expert`)."""
    if dart_sigma and name != "expert":
        raise ValueError(f"DART's noise (--dart) is for --device expert: a recording of {name} stores what was "
                         "executed")
    if dagger and name != "policy":
        raise ValueError(f"--dagger labels a trained policy's states with the scripted expert: it is for --device "
                         f"policy, not {name}")
    if expert_options and name != "expert":
        raise ValueError(f"--expert-options are the scripted expert's: they are for --device expert, not {name}")
    if name == "expert":
        return expert_device(env, dart_sigma, options=expert_options)
    if name == "policy":
        if policy_path is None:
            raise ValueError("--device policy needs --policy-path (a lerobot-train pretrained_model folder)")
        require_rate_checkpoint(policy_path)
        if dagger:
            return dagger_device(env, policy_path)
        return lerobot_policy_device(env, policy_path)

    return make_device(name, window=window) if name == "keyboard" else make_device(name)
