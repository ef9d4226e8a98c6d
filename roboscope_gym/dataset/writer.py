"""Demonstrations as LeRobot v3 datasets, through LeRobot's own API.

`DemoWriter` wraps `LeRobotDataset.create / add_frame / save_episode / finalize`. What it adds:

- checks before anything is written: the folder must not exist, the cameras must be the twin's,
  the disk must have room; each fails with a message that says what to do;
- durability: every save is atomic per episode. After it the dataset is finalized (parquet
  footers written, videos closed, LeRobot's episode table written: the commit) and reopened with
  `LeRobotDataset.resume`; LeRobot's metadata files are written by write-temp-then-rename. A
  Ctrl-C, an exception or a `kill -9` loses at most the episode in progress, and a saved episode
  keeps its seed; after a kill `recover` removes what the interrupted save left. What exactly is
  guaranteed, and how, is in `durability`;
- per-episode metadata LeRobot's episode table has no column for (trainee, device, seed, outcome,
  task metrics): one JSON line per saved episode in ``meta/roboscope_episodes.jsonl``.

Features (one frame per environment step, at the env's rate: 25 fps by default):
``observation.state`` (14 float32: both arms' joints, rad, and both jaws), ``observation.environment_state``
(the task's objects, named as the task names them), ``action`` (the 10-D shared action of the
step), ``tick_commands`` (every control tick's action, both tools' speeds and the watchdog flag:
what replay feeds back), ``next.reward``, ``next.success``, ``next.done``, one
``observation.images.<camera>`` video per recorded camera, and the safety events: for every rule
of the env's runtime (`env.runtime.safety_rules`), ``safety.<rule>.level`` (uint8, ticks x 2 tools: 0 none, 1 warn,
2 clip, 3 stop, the most severe of the tick) and ``safety.<rule>.value`` (float32, the same shape:
that event's value, SI units, NaN where none). So every event is stored with its tick and tool,
and LeRobot's own loader reads them like any other column. For the skill metrics
(`roboscope_gym.assessment`), measured after each step: ``assess.tip`` and ``assess.axis`` (2 x 3:
both tools' tips, m, and shaft directions, world frame), ``assess.jaw`` (2, rad),
``assess.rcm_error`` (2, m), ``assess.force_port`` and ``assess.force_tissue`` (2, N: the step's
peak force on each tool from its port, and from everything else), and for each of the task's
event kinds (`Task.event_kinds`) ``task_event.<kind>`` (2, uint8: that step's count per tool).
For every action mode (`RoboScopeEnv(action_mode=...)`; `dataset.convert` turns the recorded rates
into the others): ``tool.target`` and ``tool.pose`` (10 each: both tools' commanded targets and
measured poses in port coordinates, `rcm.action.TARGET_NAMES`, at the frame's observation) and
``tool.next_target`` (the commanded targets after the step: the step's absolute action). Their
names start with neither ``observation.`` nor ``action``, so LeRobot's policies do not take them
as inputs or outputs.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from roboscope_gym import library_patches
from roboscope_gym.dataset import durability
from roboscope_gym.dataset.durability import (  # noqa: F401 - re-exported: the recording's public names
    EPISODE_META,
    RecordingError,
    default_repo_id,
    read_episode_info,
    recover,
    require_dataset,
)
from roboscope_gym.dataset.video import video_backend
from roboscope_gym.rcm.action import ACTION_DIM, ACTION_NAMES, TARGET_NAMES
from roboscope_gym.safety import LEVEL_CODE, SafetyEvent
from roboscope_gym.serialize import jsonable
from roboscope_gym.teleop.loop import TICK_COMMAND_DIM

#: free space a recording needs before it starts (bytes); an hour of 240 x 320 AV1 video and its
#: PNG-free streaming buffers fit well inside
MIN_FREE_BYTES = 500 * 2**20


def open_dataset(root: Path, repo_id: str | None = None, hint: str = ""):
    """A recorded dataset for reading (`LeRobotDataset`, videos decoded by `video_backend()`'s choice).

    Never goes to the Hugging Face hub: a dataset that a killed recording left unfinished, or with
    a file missing, is a RecordingError that says what to run (LeRobot would look it up online).
    The episode table is read with pyarrow (`durability.episodes_in_memory`: the same columns as
    LeRobot's `load_episodes`, ten times faster, nothing cached); the frames with LeRobot's loader."""
    # deferred: LeRobot's import takes ~9 s; importing this module (the features, `read_episode_info`) needs none
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = require_dataset(root, hint)
    durability.require_consistent(root)
    if not durability.read_info(root).get("total_episodes"):
        raise RecordingError(f"{root} holds no saved episode (LeRobot cannot load an empty dataset)")
    with durability.offline(root), durability.episodes_in_memory():
        return LeRobotDataset(repo_id or default_repo_id(root), root=root, video_backend=video_backend())


#: the two tools' columns of the safety features
TOOLS = ("left", "right")


def safety_feature(rule: str, part: str) -> str:
    """The feature name of a rule's per-tick levels ("level") or values ("value")."""
    return f"safety.{rule}.{part}"


#: the tool targets and poses every recording stores (see the module docstring), each (10,) float32
TOOL_FEATURES = ("tool.target", "tool.pose", "tool.next_target")


def tool_arrays(before: dict, after: dict) -> dict[str, np.ndarray]:
    """A frame's `TOOL_FEATURES` from the env's info at its observation (`before`: the reset's or
    the step before's) and after its step (`after`)."""
    return {"tool.target": np.asarray(before["tool_target"], np.float32),
            "tool.pose": np.asarray(before["tool_pose"], np.float32),
            "tool.next_target": np.asarray(after["tool_target"], np.float32)}


#: the per-frame measurements of `RoboScopeEnv.assessment_sample` a recording stores (as
#: ``assess.<name>``), with their shapes
ASSESS_FEATURES = {"tip": (2, 3), "axis": (2, 3), "jaw": (2,), "rcm_error": (2,), "force_port": (2,),
                   "force_tissue": (2,)}


def task_event_feature(kind: str) -> str:
    """The feature name of a task event kind's per-tool counts."""
    return f"task_event.{kind}"


def assessment_arrays(assess: dict, task_events: list[tuple[str, int]],
                      kinds: tuple[str, ...]) -> dict[str, np.ndarray]:
    """One step's ``info["assess"]`` and ``info["task_events"]`` as the recording's features."""
    out: dict[str, np.ndarray] = {f"assess.{k}": np.asarray(assess[k], np.float32).reshape(shape)
                                  for k, shape in ASSESS_FEATURES.items()}
    counts = {k: np.zeros(len(TOOLS), np.uint8) for k in kinds}
    for kind, arm in task_events:
        counts[kind][arm] += 1
    out.update({task_event_feature(k): v for k, v in counts.items()})
    return out


#: an assisted session's per-frame features: the mode (`policies.assist.MODE_CODE`: 0 off, 1
#: shared, 2 haptic, 3 ghost), shared control's authority, and the trainee's own command (the
#: ``action`` is what was sent: the blend in shared control)
ASSIST_FEATURES = {"assist.mode": ("uint8", (1,)), "assist.authority": ("float32", (1,)),
                   "assist.trainee_action": ("float32", (ACTION_DIM,))}


def dataset_features(env, cameras: tuple[str, ...], assisted: bool = False) -> dict:
    """LeRobot feature spec for recordings of `env` (a `TeleopEnv`) with `cameras` (and, for an
    assisted session, `ASSIST_FEATURES`)."""
    h, w = env.image_size
    names = env.observation_names
    feats: dict[str, dict] = {
        "observation.state": {"dtype": "float32", "shape": (len(names["agent_pos"]),),
                              "names": list(names["agent_pos"])},
        "observation.environment_state": {"dtype": "float32", "shape": (len(names["environment_state"]),),
                                          "names": list(names["environment_state"])},
        "action": {"dtype": "float32", "shape": (ACTION_DIM,), "names": list(ACTION_NAMES)},
        "tick_commands": {"dtype": "float32", "shape": (env.ticks_per_step, TICK_COMMAND_DIM),
                          "names": None},
        "next.reward": {"dtype": "float32", "shape": (1,), "names": None},
        "next.success": {"dtype": "bool", "shape": (1,), "names": None},
        "next.done": {"dtype": "bool", "shape": (1,), "names": None},
    }
    for name in TOOL_FEATURES:
        feats[name] = {"dtype": "float32", "shape": (ACTION_DIM,), "names": list(TARGET_NAMES)}
    for name, shape in ASSESS_FEATURES.items():
        feats[f"assess.{name}"] = {"dtype": "float32", "shape": shape, "names": None}
    for kind in env.task.event_kinds:
        feats[task_event_feature(kind)] = {"dtype": "uint8", "shape": (len(TOOLS),), "names": list(TOOLS)}
    for rule in env.runtime.safety_rules:
        feats[safety_feature(rule, "level")] = {"dtype": "uint8", "shape": (env.ticks_per_step, len(TOOLS)),
                                                "names": None}
        feats[safety_feature(rule, "value")] = {"dtype": "float32", "shape": (env.ticks_per_step, len(TOOLS)),
                                                "names": None}
    if assisted:
        for name, (dtype, shape) in ASSIST_FEATURES.items():
            feats[name] = {"dtype": dtype, "shape": shape,
                           "names": list(ACTION_NAMES) if name.endswith("action") else None}
    for cam in cameras:
        feats[f"observation.images.{cam}"] = {"dtype": "video", "shape": (h, w, 3),
                                              "names": ["height", "width", "channels"]}
    return feats


def safety_arrays(events: list[SafetyEvent], rules: tuple[str, ...], first_tick: int,
                  ticks: int) -> dict[str, np.ndarray]:
    """One step's events as the recording's safety features: per rule, the most severe level of
    each (tick, tool) and that event's value. An event on "both" tools fills both columns;
    events of a rule the env does not name raise (the features were fixed when the dataset was
    created)."""
    level = {r: np.zeros((ticks, len(TOOLS)), np.uint8) for r in rules}
    value = {r: np.full((ticks, len(TOOLS)), np.nan, np.float32) for r in rules}
    for e in events:
        if e.rule not in level:
            raise ValueError(f"safety event of rule {e.rule!r}, which the recording's features do not have "
                             f"({list(rules)})")
        t = e.tick - first_tick
        if not 0 <= t < ticks:
            continue  # not of this step's ticks (e.g. from a reset): nowhere to put it
        code = LEVEL_CODE[e.level]
        for k in ((0, 1) if e.arm == "both" else (TOOLS.index(e.arm),)):
            if code >= level[e.rule][t, k]:
                level[e.rule][t, k] = code
                value[e.rule][t, k] = e.value
    out: dict[str, np.ndarray] = {}
    for r in rules:
        out[safety_feature(r, "level")] = level[r]
        out[safety_feature(r, "value")] = value[r]
    return out


def safety_summary(events: list[SafetyEvent]) -> dict[str, dict[str, int]]:
    """rule -> {level: count} over `events`: the episode's line in meta/roboscope_episodes.jsonl."""
    out: dict[str, dict[str, int]] = {}
    for e in events:
        out.setdefault(e.rule, {}).setdefault(e.level, 0)
        out[e.rule][e.level] += 1
    return out


def check_destination(root: Path, min_free: int = MIN_FREE_BYTES) -> None:
    """Refuse a folder that exists (LeRobot would write into it), one that cannot be made (under a
    file, on a read-only disk) or a disk without room."""
    root = Path(root)
    if root.exists():
        raise RecordingError(
            f"{root} already exists; nothing was written. Record into a new folder (--root), or move "
            f"or delete that one if you mean to replace it. To add episodes to it, use --resume."
        )
    parent = root.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise RecordingError(f"{root} cannot be created: {parent} is a file, not a folder; nothing was written. "
                             "Choose another --root")
    if not os.access(parent, os.W_OK):
        raise RecordingError(f"{root} cannot be created: {parent} is not writable (read-only, or not yours); "
                             "nothing was written. Choose another --root")
    free = shutil.disk_usage(parent).free
    if free < min_free:
        raise RecordingError(
            f"only {free / 2**20:.0f} MiB free on the disk of {root} (a recording needs {min_free / 2**20:.0f} MiB); "
            "free some space or record elsewhere (--root)"
        )


#: the columns LeRobot adds to every dataset (not the recorder's features)
LEROBOT_COLUMNS = ("timestamp", "frame_index", "episode_index", "index", "task_index")


def check_resumable(root: Path, features: dict, fps: int, task: str | None = None) -> None:
    """Refuse to add episodes with `features` (see `dataset_features`) at `fps` (of `task`) to the
    dataset at `root` unless they are what it was recorded with: the same cameras at the same image
    size, the same task and frame rate. Reads only ``meta/info.json`` and our episode lines; raises
    a RecordingError that names each difference, before anything is written."""
    root = Path(root)
    if not os.access(root / "meta", os.W_OK):
        raise RecordingError(f"--resume: {root} is not writable (read-only, or not yours); nothing was written")
    info = durability.read_info(root)
    recorded = {k: v for k, v in info["features"].items() if k not in LEROBOT_COLUMNS}
    prefix = "observation.images."
    cams = {name: [k[len(prefix):] for k, v in feats.items() if v.get("dtype") == "video"]
            for name, feats in (("recorded", recorded), ("now", features))}
    problems, hints = [], []
    if sorted(cams["recorded"]) != sorted(cams["now"]):
        problems.append(f"it was recorded with the camera(s) {', '.join(cams['recorded']) or 'none'}, this session "
                        f"has {', '.join(cams['now']) or 'none'}")
        hints.append("--camera " + " --camera ".join(cams["recorded"]) if cams["recorded"] else "--no-camera")
    sizes = {(tuple(recorded[k]["shape"][:2]), tuple(features[k]["shape"][:2]))
             for k in recorded if k in features and recorded[k].get("dtype") == "video"}
    for was, now in sorted(sizes):
        if was != now:
            problems.append(f"its images are {was[0]} x {was[1]} px, this session's {now[0]} x {now[1]}")
    if int(info["fps"]) != int(fps):
        problems.append(f"it was recorded at {info['fps']} frames per second, this session runs at {fps}")
    tasks = {t for i in read_episode_info(root) if (t := i.get("task")) is not None}
    if task is not None and tasks and tasks != {task}:
        problems.append(f"it holds {', '.join(sorted(tasks))} episodes, this session records {task}")
    others = {k for k in set(recorded) | set(features) if not k.startswith(prefix)}
    differ = sorted(k for k in others if k not in recorded or k not in features
                    or tuple(recorded[k]["shape"]) != tuple(features[k]["shape"])
                    or recorded[k].get("dtype") != features[k].get("dtype"))
    if differ and not tasks - {task}:
        problems.append(f"its features differ from this session's: {', '.join(differ)} (another task or control rate?)")
    if problems:
        raise RecordingError(f"--resume: {root} does not match this session: {'; '.join(problems)}. Nothing was "
                             "written; resume with the settings it was recorded with"
                             + (f" ({'; '.join(hints)})" if hints else "") + ", or record into a new folder")


@dataclass
class EpisodeInfo:
    """What LeRobot's episode table does not hold: written to meta/roboscope_episodes.jsonl."""

    episode_index: int
    seed: int
    trainee: str
    device: str
    task: str
    success: bool
    duration_s: float
    frames: int
    control_rate_hz: float
    #: "done" (task finished), "time" (cut-off), "next" (trainee ended it), "stop", "safety_stop"
    #: (a measured violation stopped the tools), "hardware_stop" (the real arms stopped: a fault,
    #: a stale link, a divergence from the twin), "truncated" (the simulation became unstable)
    end_reason: str
    metrics: dict
    loop: dict | None = None  # the loop's jitter / latency summary (real-time sessions)
    env_rate_hz: float = 25.0  # environment steps (frames) per second
    #: rule -> {level: count} of the episode's safety events (every event is in the frames)
    safety: dict | None = None
    #: when the episode started (ISO 8601, UTC): the report's sessions and days
    recorded_at: str | None = None
    #: the episode's score and counts (`assessment.scorecard.Scorecard.assessment`): raw, normalised,
    #: passed, time_s, drops, warnings; the next attempt's scorecard compares against it
    assessment: dict | None = None
    #: ground truth for assessment, where one exists (synthetic trainees: `assessment.synthetic`)
    labels: dict | None = None
    #: the task's options it was recorded with (`SessionConfig.task_kwargs`; None: the defaults):
    #: scores compare only episodes of one set of options
    task_kwargs: dict | None = None
    #: the learned assistance of an assisted session (`policies.assist`; None: none): its policy,
    #: the frames spent in each mode and the mean authority while in shared control
    assistance: dict | None = None
    #: "sim" or "ur" (the real arms, or their stand-in)
    backend: str = "sim"
    #: the hardware stop that ended the episode (`HardwareError.to_dict`: reason, arm, message)
    hardware_stop: dict | None = None
    #: "onsite" (the window beside the trainer) or "remote" (the browser console of `roboscope serve`)
    mode: str = "onsite"
    #: the supervisor's interventions during the attempt (the remote console; None: none, or a
    #: recording from before they were kept): one dict each, {"kind": "estop" or "takeover",
    #: "by": the role, "t_s": the recording's time it began (s from the episode's start),
    #: "duration_s", "frames": [first, end) frame indices}. Overlapping ones (an emergency stop
    #: during a takeover) are each listed. The attempt's clock was paused meanwhile: its time
    #: (``assessment["time_s"]``) is `duration_s` less the frames any of them held, and it is not
    #: scored as a pass or a fail (``assessment["counted"]`` False)
    interventions: list[dict] | None = None


class DemoWriter:
    """A LeRobot dataset being recorded; every saved episode is on disk for good.

    A save (`save`) is atomic per episode: after it returns, the episode is in the dataset with
    its seed; if it is interrupted (an exception, Ctrl-C, `kill -9`, power loss), the dataset
    holds exactly the episodes saved before, once `recover` has run (an exception or Ctrl-C runs
    it at once; after a kill, `roboscope recover` or `--resume` does). See `durability`."""

    def __init__(self, root: Path, repo_id: str, env, *, vcodec: str, resume: bool = False,
                 assisted: bool = False):
        """Record `env`'s cameras (the env has checked them against the twin's) in `vcodec`; the codec
        has no default here: the one default is the session's (`recording.settings.SessionConfig`)."""
        # deferred: LeRobot (~9 s), as in open_dataset
        from lerobot.configs.video import RGBEncoderConfig
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        _quiet_libraries()
        os.environ.setdefault("SVT_LOG", "1")  # SVT-AV1: errors only

        self.root, self.repo_id, self.cameras = Path(root), repo_id, tuple(env.cameras)
        self._broken = False  # a save failed: the LeRobot object is spent (see `_roll_back`)
        try:
            self._encoder = RGBEncoderConfig(vcodec=vcodec)
        except (ValueError, RuntimeError) as e:
            raise RecordingError(f"video codec {vcodec!r} cannot be used here: {e}; try --vcodec libsvtav1 or "
                                 "h264") from None
        # the decoder for reading back: torchcodec where it loads, else PyAV (dataset/video.py)
        self._kw = dict(rgb_encoder=self._encoder, streaming_encoding=True, video_backend=video_backend())
        self.features = dataset_features(env, self.cameras, assisted)
        if resume:
            require_dataset(self.root, "; --resume adds episodes to an existing dataset")
            # before anything is touched: a session that does not match the recording is refused
            check_resumable(self.root, self.features, env.cfg.control.fps, env.task_name)
            durability.recover(self.root)
            _quiet_libraries()  # reading the dataset back turned the datasets library's bars on again
            self.ds = self._reopen()
        else:
            check_destination(self.root)
            try:
                with durability.atomic_lerobot_metadata():
                    self.ds = LeRobotDataset.create(repo_id, fps=env.cfg.control.fps, features=self.features,
                                                    root=self.root, robot_type="roboscope_dual_ur3", use_videos=True,
                                                    **self._kw)
            except OSError as e:
                shutil.rmtree(self.root, ignore_errors=True)  # it did not exist (check_destination): nothing lost
                raise RecordingError(f"cannot create the dataset {self.root}: {durability.os_error_text(e)}; "
                                     "record into a folder you can write to (--root)") from e

    def _reopen(self):
        """A fresh LeRobot writer on the dataset as it is on disk (`LeRobotDataset.resume`), with
        its episode table read into memory (no cache files) and no way to the hub."""
        from lerobot.datasets.lerobot_dataset import LeRobotDataset  # deferred: LeRobot (~9 s), as in open_dataset

        try:
            with durability.episodes_in_memory(), durability.offline(self.root):
                return LeRobotDataset.resume(self.repo_id, root=self.root, **self._kw)
        except OSError as e:
            raise RecordingError(f"cannot open {self.root} for writing: {durability.os_error_text(e)}; "
                                 f"the {self._saved_on_disk()} episode(s) saved are intact") from e

    @property
    def num_episodes(self) -> int:
        return self.ds.meta.total_episodes

    def _saved_on_disk(self) -> int:
        return durability.saved_episodes(self.root)

    def add(self, frame: dict) -> None:
        """One frame: the feature values (see `dataset_features`) plus "task"."""
        try:
            self.ds.add_frame(frame)
        except Exception as e:
            if not durability.is_write_failure(e):
                raise
            with contextlib.suppress(Exception):
                self.discard()
            raise RecordingError(
                f"could not write the episode in progress to {self.root} ({durability.failure_text(e)}); it is lost, "
                f"the {self.num_episodes} episode(s) saved before are intact. {durability.failure_hint(e)}, then add "
                "more with --resume") from e

    def dropped_frames(self) -> int:
        """Frames the streaming video encoder had to drop (its queue was full)."""
        return library_patches.lerobot_dropped_video_frames(self.ds)

    def discard(self) -> None:
        """Throw away the episode in progress (re-record)."""
        if self.ds.has_pending_frames():
            self.ds.clear_episode_buffer()

    def save(self, info: EpisodeInfo) -> None:
        """Save the episode in progress, atomically (see `durability` for the order of the writes):
        its metadata line, then LeRobot's files, then LeRobot's episode table, which commits it;
        then reopen for the next episode. A Ctrl-C meanwhile is held until the save is done."""
        k = self.num_episodes
        if info.episode_index != k:
            raise ValueError(f"episode_index {info.episode_index} given for the dataset's episode {k}")
        dropped = self.dropped_frames()
        line = json.dumps(jsonable({**info.__dict__, "dropped_video_frames": dropped}), allow_nan=False)
        with durability.sigint_held():
            try:
                durability.write_episode_line(self.root, k, line)
                with durability.atomic_lerobot_metadata(), library_patches.lerobot_embeds_images_only_when_needed():
                    self.ds.save_episode()
                    self.ds.writer.close_writer()  # the data file's footer
                    durability.fsync_episode_files(self.root, self.ds.meta, data=True, videos=True)
                    self.ds.finalize()  # LeRobot's episode table: the commit
                    durability.fsync_episode_files(self.root, self.ds.meta, episodes=True)
            except BaseException as e:
                recovered = self._roll_back()
                if durability.is_write_failure(e):
                    n = self._saved_on_disk()
                    raise RecordingError(
                        f"could not save episode {k} to {self.root} ({durability.failure_text(e)}); "
                        + (f"the {n} episode(s) saved before are intact. " if recovered else
                           "the episodes saved before are intact once "
                           f"`roboscope recover --root {self.root}` has run. ")
                        + f"{durability.failure_hint(e)}, then add more with --resume") from e
                raise
            self.ds = self._reopen()
        _quiet_libraries()

    def _roll_back(self) -> bool:
        """After a failed save: stop the spent LeRobot object writing anything more (its encoder,
        its parquet writers, its finalizer) and put the folder back to the episodes committed
        (`recover`). False if that could not be done (the folder then needs `roboscope recover`)."""
        self._broken = True
        library_patches.lerobot_disarm(self.ds)
        try:
            durability.recover(self.root, verify=False)
        except BaseException:  # noqa: BLE001 - the first failure is the one to report
            return False
        return True

    def close(self) -> None:
        """Finalize (idempotent); an episode in progress is discarded, never half-saved."""
        if self._broken:
            _remove_temp(self.root)
            return
        try:
            if self.ds.has_pending_frames():
                self.ds.clear_episode_buffer()
        finally:
            self.ds.finalize()
        _remove_temp(self.root)


def _quiet_libraries() -> None:
    """Our progress bars show the recording; the libraries' own output is not news there:
    - FFmpeg at ERROR and above (no per-file encoder statistics). LeRobot's video code switches
      between PyAV's logger and FFmpeg's own printer (`av.logging.restore_default_callback()`),
      so both levels are set.
    - the `datasets` library's "Map" bars of save_episode. LeRobot's `SuppressProgressBars`
      turns them back on when it is done, so this runs again after every saved episode."""
    # deferred: datasets (~2 s) and PyAV (~50 ms), quieted once a writer runs; the features need neither
    import av

    import datasets

    av.logging.set_level(av.logging.ERROR)
    av.logging.set_libav_level(av.logging.ERROR)
    datasets.disable_progress_bars()


def _remove_temp(root: Path) -> list[Path]:
    """Remove the temporary folders LeRobot's encoders (``tmp*``) and image writer (``images/``)
    keep for an episode in progress; saved episodes never live there."""
    candidates = list(root.glob("tmp*"))
    if (root / "images").is_dir():
        candidates.append(root / "images")
    gone = []
    for p in candidates:
        if p.is_dir():
            shutil.rmtree(p, ignore_errors=True)
            gone.append(p)
    return gone
