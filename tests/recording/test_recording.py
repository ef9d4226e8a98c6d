"""Recording to LeRobot datasets, replay, episode control, bad input and crash safety."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

from conftest import kill_9_at_marker

import numpy as np
import pytest

from roboscope_gym.dataset.writer import RecordingError, read_episode_info, recover
from roboscope_gym.recording.replay import replay_episode
from roboscope_gym.recording.session import SessionConfig, make_env, record_session
from roboscope_gym.dataset.video import video_backend
from roboscope_gym.teleop.device import END, NEXT, RERECORD, STOP, DeviceInput, InputDevice
from roboscope_gym.teleop.devices.policy import expert_device
from testing_helpers import PostingKeys, assert_paced

TASK = "trajectory_tracking"
SMALL = (96, 128)


def _load(root: Path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(f"local/{root.name}", root=root, video_backend=video_backend())


def _record(root: Path, episodes=2, seconds=1.0, device=None, **kw) -> dict:
    cfg = SessionConfig(task=TASK, root=root, episodes=episodes, device="expert", realtime=False,
                        episode_time_s=seconds, image_size=kw.pop("image_size", SMALL), **kw)
    env = make_env(cfg)
    return record_session(cfg, device or expert_device(env), env=env)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("rec") / "demo"
    _record(root, episodes=2, seconds=1.0, trainee="t01")
    return root


def test_dataset_loads_with_features_video_and_metadata(recorded):
    ds = _load(recorded)
    assert ds.meta.total_episodes == 2 and ds.meta.total_frames == 50 and ds.fps == 25
    for key in ("observation.state", "observation.environment_state", "action", "tick_commands",
                "next.reward", "next.success", "next.done", "observation.images.endoscope"):
        assert key in ds.features, key
    assert ds.features["observation.images.endoscope"]["dtype"] == "video"
    item = ds[30]  # decodes a video frame of the second episode
    assert tuple(item["observation.images.endoscope"].shape) == (3, *SMALL)
    assert tuple(item["observation.state"].shape) == (14,) and tuple(item["action"].shape) == (10,)
    assert tuple(item["tick_commands"].shape) == (5, 13)
    # the task's state is named in the features, as the env names it
    assert ds.features["observation.environment_state"]["names"][:3] == ["target.x", "target.y", "target.z"]
    assert "highlighted" in item["task"] or len(item["task"]) > 20  # the task description, not its id
    # the decoded frame is the twin's image, not a blank: it has structure
    img = item["observation.images.endoscope"].numpy()
    assert img.std() > 0.02
    done = np.array(ds.hf_dataset["next.done"]).ravel()
    ends = np.flatnonzero(done)
    assert list(ends) == [24, 49]  # only the last frame of each episode is done
    info = read_episode_info(recorded)
    assert [i["episode_index"] for i in info] == [0, 1] and [i["seed"] for i in info] == [0, 1]
    assert all(i["trainee"] == "t01" and i["device"] == "expert" and i["task"] == TASK for i in info)
    assert all(i["end_reason"] == "time" and i["frames"] == 25 and "tracking_rmse_m" in i["metrics"] for i in info)


@pytest.mark.slow
def test_a_recorded_video_decodes_with_one_line_on_stderr(recorded):
    """Reading a recording in a fresh process, as a user does: the decoder's choice is one line on
    stderr (where torchcodec cannot load, LeRobot left alone prints a traceback per FFmpeg version)."""
    code = ("import sys; from pathlib import Path; from roboscope_gym.dataset.writer import open_dataset; "
            "print(tuple(open_dataset(Path(sys.argv[1]))[30]['observation.images.endoscope'].shape))")
    r = subprocess.run([sys.executable, "-c", code, str(recorded)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.strip() == str((3, *SMALL))
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"video decoding: {video_backend()}"), r.stderr[-3000:]


def test_recorded_action_is_each_frames_last_tick_command(recorded):
    ds = _load(recorded)
    acts = np.array(ds.hf_dataset["action"])
    ticks = np.array(ds.hf_dataset["tick_commands"])
    np.testing.assert_array_equal(acts, ticks[:, -1, :10])
    assert np.all(ticks[:, :, 10:12] == 1.0) and np.all(ticks[:, :, 12] == 0.0)  # both speeds 1, no watchdog stop
    assert np.abs(acts).max() > 0.1  # the expert moved the tools


def test_replay_reproduces_the_recorded_joints(recorded):
    for ep in (0, 1):
        r = replay_episode(recorded, ep)
        assert r["frames"] == 25
        assert r["max_joint_error_rad"] <= 1e-6 and r["max_state_error"] <= 1e-6, r


def test_replay_builds_the_scene_with_the_episodes_task_options(tmp_path):
    """An episode recorded with task options replays with them (its metadata keeps them): both
    TrajectoryTracking paths on both tools, each the other of what the defaults draw for seed 0."""
    for kwargs in ({"shape": "cone", "arm": 0}, {"shape": "pyramid", "arm": 1}):
        root = tmp_path / f"{kwargs['shape']}"
        cfg = SessionConfig(task="trajectory_tracking", root=root, episodes=1, device="expert", realtime=False,
                            cameras=(), episode_time_s=1.0, task_kwargs=kwargs)
        env = make_env(cfg)
        record_session(cfg, expert_device(env), env=env)
        assert read_episode_info(root)[0]["task_kwargs"] == kwargs
        r = replay_episode(root, 0)
        assert r["frames"] == 25 and r["max_joint_error_rad"] <= 1e-6, (kwargs, r["max_joint_error_rad"])
        assert r["max_state_error"] <= 1e-6, (kwargs, r["max_state_error"])  # the same targets and path


def test_replay_detects_commands_that_differ(recorded, tmp_path):
    # the same dataset with one tick's command of episode 1 changed: the replay must notice
    import shutil

    import pyarrow as pa
    import pyarrow.parquet as pq

    copy = tmp_path / "demo"
    shutil.copytree(recorded, copy)
    files = sorted((copy / "data").rglob("*.parquet"))
    changed = 0
    for f in files:
        t = pq.read_table(f)
        ep = np.array(t["episode_index"].to_pylist())
        rows = np.flatnonzero(ep == 1)
        if not rows.size:
            continue
        ticks = t["tick_commands"].to_pylist()
        ticks[rows[3]][2][0] += 0.5  # frame 3, tick 2: push the left tool in a little more
        col = pa.array(ticks, type=t.schema.field("tick_commands").type)
        pq.write_table(t.set_column(t.schema.get_field_index("tick_commands"), "tick_commands", col), f)
        changed += 1
    assert changed == 1
    assert replay_episode(copy, 0)["max_joint_error_rad"] <= 1e-6
    assert replay_episode(copy, 1)["max_joint_error_rad"] > 1e-5


def test_replay_errors_name_the_problem(recorded, tmp_path):
    with pytest.raises(RecordingError, match="holds episodes 0..1"):
        replay_episode(recorded, 7)
    with pytest.raises(RecordingError, match="not a LeRobot dataset"):
        replay_episode(tmp_path, 0)


def test_existing_folder_is_refused_untouched(recorded):
    before = {p: p.stat().st_mtime_ns for p in recorded.rglob("*")}
    with pytest.raises(RecordingError, match="already exists"):
        _record(recorded, episodes=1)
    assert {p: p.stat().st_mtime_ns for p in recorded.rglob("*")} == before


def test_unknown_camera_and_full_disk_fail_before_writing(tmp_path, monkeypatch):
    root = tmp_path / "x"
    with pytest.raises(ValueError, match="unknown camera"):
        _record(root, cameras=("endoscope", "webcam"))
    assert not root.exists()
    import shutil
    from collections import namedtuple

    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(10**9, 10**9 - 10**6, 10**6))
    with pytest.raises(RecordingError, match="MiB free"):
        _record(root)
    assert not root.exists()


class ScriptedEvents(InputDevice):
    """The expert's motion with episode-control events at given (episode attempt, frame) points."""

    name = "scripted"

    def __init__(self, inner: InputDevice, events: dict[tuple[int, int], str], ticks_per_step: int = 5):
        self.inner, self.events, self.tps = inner, events, ticks_per_step
        self.attempt, self.polls = -1, 0

    def observe(self, obs):
        self.inner.observe(obs)

    def reset(self):
        self.inner.reset()
        self.attempt += 1
        self.polls = 0

    def poll(self, view=None) -> DeviceInput:
        inp = self.inner.poll(view)
        frame = self.polls // self.tps
        self.polls += 1
        ev = self.events.get((self.attempt, frame))
        if ev and self.polls % self.tps == 1:
            inp.events = (ev,)
        return inp


def test_rerecord_next_and_stop(tmp_path, capfd):
    root = tmp_path / "ctl"
    cfg = SessionConfig(task=TASK, root=root, episodes=5, device="expert", realtime=False, episode_time_s=1.0,
                        image_size=SMALL, vcodec="h264")
    env = make_env(cfg)
    # attempt 0: thrown away at frame 5 and recorded again (attempt 1, same seed) up to a NEXT at
    # frame 10; attempt 2 (episode 1) runs to the time limit; attempt 3 (episode 2) stops at frame 3
    dev = ScriptedEvents(expert_device(env), {(0, 5): RERECORD, (1, 10): NEXT, (3, 3): STOP})
    out = record_session(cfg, dev, env=env)
    assert out["stopped"]
    eps = out["episodes"]
    assert [e["end_reason"] for e in eps] == ["next", "time", "stop"]
    assert [e["frames"] for e in eps] == [11, 25, 4]
    assert [e["seed"] for e in eps] == [0, 1, 2]
    ds = _load(root)
    assert ds.meta.total_episodes == 3 and ds.meta.total_frames == 40
    assert replay_episode(root, 0)["max_joint_error_rad"] <= 1e-6  # the re-recorded one
    # three videos later, neither libx264's per-file statistics nor the datasets library's "Map"
    # bars reached the terminal (LeRobot turns both back on after each episode)
    err = capfd.readouterr().err
    assert "libx264" not in err and "Map:" not in err, err[-1000:]


def test_an_episode_ended_in_its_first_step_is_not_kept_and_the_dataset_stays_loadable(tmp_path):
    """LeRobot 0.6's statistics of a (5, 2) feature are (5, 2) for a one-frame episode and (2,) for
    longer ones, and then the dataset's aggregate fails: such an episode is discarded, and said so."""
    root = tmp_path / "short"
    cfg = SessionConfig(task=TASK, root=root, episodes=2, device="expert", realtime=False, episode_time_s=1.0,
                        image_size=SMALL, vcodec="h264", cameras=())
    env = make_env(cfg)
    dev = ScriptedEvents(expert_device(env), {(0, 10): NEXT, (1, 0): NEXT, (2, 3): NEXT})
    out = record_session(cfg, dev, env=env)
    assert [e["frames"] for e in out["episodes"]] == [11, 4]
    assert [e["seed"] for e in out["episodes"]] == [0, 1]  # the one-frame attempt's seed is recorded again
    assert out["discarded_one_frame"] == ["next"]
    assert _load(root).meta.total_frames == 15


class Unplugged(InputDevice):
    """A device that fails mid-episode, as an unplugged stylus does."""

    name = "flaky"

    def __init__(self, inner, fail_after_polls: int, exc: BaseException):
        self.inner, self.left, self.exc = inner, fail_after_polls, exc
        self.closed = False

    def observe(self, obs):
        self.inner.observe(obs)

    def reset(self):
        self.inner.reset()

    def poll(self, view=None):
        self.left -= 1
        if self.left < 0:
            raise self.exc
        return self.inner.poll(view)

    def close(self):
        self.closed = True


@pytest.mark.parametrize("exc", [KeyboardInterrupt(), OSError("device unplugged")])
def test_interrupt_or_device_failure_loses_only_the_episode_in_progress(tmp_path, exc):
    root = tmp_path / "intr"
    cfg = SessionConfig(task=TASK, root=root, episodes=3, device="expert", realtime=False, episode_time_s=1.0, image_size=SMALL)
    env = make_env(cfg)
    dev = Unplugged(expert_device(env), fail_after_polls=25 * 5 + 40, exc=exc)  # episode 1, frame 8
    with pytest.raises(type(exc)):
        record_session(cfg, dev, env=env)
    assert dev.closed
    ds = _load(root)
    assert ds.meta.total_episodes == 1 and ds.meta.total_frames == 25
    assert not list(root.glob("tmp*"))  # the lost episode's temporary video is gone
    # and recording can go on where it stopped
    out = _record(root, episodes=1, resume=True)
    assert out["episodes"][0]["episode_index"] == 1 and out["episodes"][0]["seed"] == 1
    assert _load(root).meta.total_episodes == 2
    assert replay_episode(root, 1)["max_joint_error_rad"] <= 1e-6


_CRASH_SCRIPT = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    from roboscope_gym.recording.session import SessionConfig, make_env, record_session
    from roboscope_gym.teleop.devices.policy import expert_device

    root, marker = Path(sys.argv[1]), Path(sys.argv[2])
    cfg = SessionConfig(task="trajectory_tracking", root=root, episodes=10, device="expert", realtime=False,
                        episode_time_s=1.0, image_size=(96, 128))
    env = make_env(cfg)

    def on_frame(episode, n, frame):
        if episode == 2 and n == 12:
            marker.write_text("mid-episode")
            time.sleep(60)  # the test kills us here

    record_session(cfg, expert_device(env), env=env, on_frame=on_frame)
""")


@pytest.mark.slow
def test_kill_9_mid_episode_keeps_every_saved_episode(tmp_path):
    root, marker = tmp_path / "crash", tmp_path / "marker"
    script = tmp_path / "rec.py"
    script.write_text(_CRASH_SCRIPT)
    kill_9_at_marker(script, [str(root), str(marker)], marker, "episode 2")
    assert list(root.glob("tmp*")), "expected the killed episode's temporary video (the test would not test recovery)"
    report = recover(root)
    assert report["episodes"] == 2 and report["frames"] == 50 and report["moved"]
    assert not list(root.glob("tmp*")) and list((root / report["quarantine"]).glob("tmp*"))  # moved, not deleted
    ds = _load(root)
    assert ds.meta.total_episodes == 2
    ds[49]  # the last saved frame decodes
    assert replay_episode(root, 1)["max_joint_error_rad"] <= 1e-6


#: What lerobot-train needs to run offline on the CPU: ACT's ResNet backbone without downloaded
#: weights, no Weights & Biases, no Hub upload. The README's recipe uses exactly these (tested below).
OFFLINE_TRAIN_FLAGS = ["--dataset.video_backend=pyav", "--policy.type=act", "--policy.device=cpu",
                       "--policy.pretrained_backbone_weights=null", "--policy.push_to_hub=false", "--wandb.enable=false"]
#: The dataset, its id and the output folder: the flags a user's recipe sets to their own paths.
PATH_FLAGS = {"--dataset.repo_id", "--dataset.root", "--output_dir"}
#: Only the test's: a small ACT, three steps.
SMALL_TRAIN_FLAGS = ["--policy.dim_model=64", "--policy.n_heads=2", "--policy.dim_feedforward=128",
                     "--policy.n_encoder_layers=1", "--policy.n_decoder_layers=1", "--policy.chunk_size=10",
                     "--policy.n_action_steps=10", "--steps=3", "--batch_size=2", "--num_workers=0", "--log_freq=1",
                     "--save_freq=3"]


def _readme_command(prefix: str) -> list[str]:
    """The README's shell command that starts with `prefix`, its continuation lines joined, as words."""
    lines = (Path(__file__).parents[2] / "README.md").read_text().splitlines()
    start = next((i for i, line in enumerate(lines) if line.startswith(prefix)), None)
    assert start is not None, f"no README line starts with {prefix!r}"
    words = []
    for line in lines[start:]:
        words += line.rstrip("\\ ").split()
        if not line.rstrip().endswith("\\"):
            return words
    raise AssertionError(f"the README's {prefix!r} command does not end")


def test_readme_train_recipe_uses_the_tested_flags():
    """The README's lerobot-train recipe must not drift from what the next test runs: the same
    offline flags with the same values, nothing else but the user's paths."""
    words = _readme_command("uv run lerobot-train")
    assert words[:3] == ["uv", "run", "lerobot-train"]
    flags = words[3:]
    assert all(f.startswith("--") and "=" in f for f in flags), flags
    readme = dict(f.split("=", 1) for f in flags)
    assert len(readme) == len(flags), "a flag given twice"
    assert {k: v for k, v in readme.items() if k not in PATH_FLAGS} == dict(f.split("=", 1) for f in OFFLINE_TRAIN_FLAGS)
    assert set(readme) >= PATH_FLAGS
    assert readme["--dataset.repo_id"] == f"local/{Path(readme['--dataset.root']).name}"  # as recorded by default
    # the next command runs the checkpoint that recipe writes, as the test below does
    policy = _readme_command("uv run roboscope record --task peg_transfer --device policy")
    assert policy[policy.index("--policy-path") + 1] == f"{readme['--output_dir']}/checkpoints/last/pretrained_model"


@pytest.mark.slow
@pytest.mark.train
def test_lerobot_train_runs_on_a_recorded_dataset(recorded, tmp_path):
    """The round trip: a recorded dataset trains a LeRobot policy (ACT, CPU, a few steps)."""
    exe = Path(sys.executable).with_name("lerobot-train")
    out = tmp_path / "train"
    cmd = [str(exe), "--dataset.repo_id=local/demo", f"--dataset.root={recorded}", *OFFLINE_TRAIN_FLAGS,
           *SMALL_TRAIN_FLAGS, f"--output_dir={out}"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env={**os.environ, "WANDB_MODE": "disabled"})
    assert r.returncode == 0, r.stderr[-3000:]
    losses = [float(tok.split(":")[1]) for line in (r.stdout + r.stderr).splitlines() for tok in line.split()
              if tok.startswith("loss:")]
    assert len(losses) == 3 and all(np.isfinite(losses))
    ckpt = out / "checkpoints" / "last" / "pretrained_model"  # the README's path; the last checkpoint is step 3
    assert ckpt.resolve() == (out / "checkpoints" / "000003" / "pretrained_model").resolve()
    cfg = json.loads((ckpt / "config.json").read_text())
    assert "observation.images.endoscope" in cfg["input_features"] and "observation.state" in cfg["input_features"]
    assert cfg["output_features"]["action"]["shape"] == [10]
    assert (ckpt / "model.safetensors").stat().st_size > 10_000
    # and the trained policy drives the same loop as a trainee's device (record -> train -> run)
    from roboscope_gym.envs.base import RoboScopeEnv
    from roboscope_gym.teleop.devices.policy import lerobot_policy_device
    from roboscope_gym.teleop.loop import TeleopLoop

    env = RoboScopeEnv(TASK, obs_type="pixels_agent_pos", image_size=SMALL)
    dev = lerobot_policy_device(env, ckpt)
    obs, _ = env.reset(seed=5)
    dev.reset()
    dev.observe(obs)
    loop = TeleopLoop(env, dev, realtime=False)
    actions = np.array([loop.run_step().action for _ in range(4)])
    env.close()
    assert actions.shape == (4, 10) and np.isfinite(actions).all()
    assert np.abs(actions).max() > 0  # the policy's output reached the command path
    # `roboscope eval --policy <checkpoint>` builds its env from the checkpoint's inputs
    from roboscope_gym.policies.evaluate import _checkpoint_agent, evaluate

    env, act, reset = _checkpoint_agent("RoboScope/TrajectoryTracking-v1", ckpt)
    obs, _ = env.reset(seed=0)
    reset()
    assert obs["pixels"]["endoscope"].shape == (*SMALL, 3)
    assert np.isfinite(act(obs)).all()
    env.close()
    with pytest.raises(ValueError, match="give 'expert'"):
        evaluate(TASK, str(tmp_path / "nowhere"), episodes=1)


def test_keyboard_in_the_window_records_in_real_time(tmp_path, monkeypatch):
    """The on-site path end to end: the window, the pygame keyboard (Table I keys as events), the
    125 Hz real-time loop with rendering in the slack, and Right arrow ending the episode."""
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    import pygame

    from roboscope_gym.teleop import window as win
    from roboscope_gym.teleop.devices.keyboard import PygameKeyboard

    view = win.OnsiteWindow(size=(320, 240))
    view.open()
    try:
        dev = PostingKeys(PygameKeyboard(window=view),
                          {3: (pygame.K_w, True), 40: (pygame.K_w, False), 41: (pygame.K_i, True), 80: (pygame.K_RIGHT, True)})
        root = tmp_path / "kb"
        cfg = SessionConfig(task=TASK, root=root, episodes=1, device="keyboard", realtime=True, episode_time_s=5.0,
                            image_size=SMALL, trainee="t02", scorecard_s=0.0)  # the scorecard: test_scorecard
        env = make_env(cfg)
        env.runtime.set_speed(0.5)
        out = record_session(cfg, dev, env=env, window=view)
        shown = pygame.surfarray.array3d(view.surface)
    finally:
        view.close()
        win._open_windows = win._event_claims = 0
    eps = out["episodes"]
    assert eps[0]["end_reason"] == "next" and eps[0]["frames"] == 16  # Right arrow at poll 80 = frame 16
    ticks = np.array(_load(root).hf_dataset["tick_commands"])[:16].reshape(-1, 13)
    # W held from poll 3 to 39 (left in), then I (right in) from poll 41: exactly what was pressed
    np.testing.assert_array_equal(ticks[2:39, 0], 1.0)
    assert np.all(ticks[:2, 0] == 0) and np.all(ticks[39:, 0] == 0)
    np.testing.assert_array_equal(ticks[40:, 5], 1.0)
    assert np.all(ticks[:40, 5] == 0)
    assert_paced(eps[0]["loop"], dev.times)
    assert shown.std() > 5  # the window shows the endoscope image, not a blank
    assert replay_episode(root, 0)["max_joint_error_rad"] <= 1e-6


def test_twin_viewer_without_a_display_is_refused_before_writing(tmp_path, monkeypatch):
    from typer.testing import CliRunner

    from roboscope_gym.cli import app

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    root = tmp_path / "twin"
    result = CliRunner().invoke(app, ["record", "--task", TASK, "--device", "expert", "--root", str(root), "--twin"])
    assert result.exit_code == 2 and "needs a display" in result.output
    assert not root.exists()


# --- safety events in the recording ------------------------------------------------------------


def test_safety_arrays_keep_every_event_with_its_tick_and_tool():
    from roboscope_gym.dataset.writer import safety_arrays
    from roboscope_gym.safety import SafetyEvent

    rules = ("action", "rcm", "watchdog")
    ev = [SafetyEvent("rcm", "left", "warn", 6e-4, 5e-4, "w", tick=11), SafetyEvent("rcm", "left", "stop", 1.3e-3, 1.2e-3, "s", tick=11),
          SafetyEvent("rcm", "right", "warn", 7e-4, 5e-4, "w", tick=13), SafetyEvent("watchdog", "both", "stop", 0.15, 0.1, "x", tick=14)]
    out = safety_arrays(ev, rules, first_tick=10, ticks=5)
    assert set(out) == {f"safety.{r}.{p}" for r in rules for p in ("level", "value")}
    lv, val = out["safety.rcm.level"], out["safety.rcm.value"]
    assert lv.dtype == np.uint8 and lv.shape == (5, 2)
    assert lv[1, 0] == 3 and val[1, 0] == np.float32(1.3e-3)  # the stop outranks the warning of its tick
    assert lv[3, 1] == 1 and val[3, 1] == np.float32(7e-4) and lv.sum() == 4
    assert np.isnan(val[0, 0]) and out["safety.action.level"].sum() == 0
    np.testing.assert_array_equal(out["safety.watchdog.level"][4], [3, 3])  # "both" tools
    with pytest.raises(ValueError, match="'collision', which the recording's features do not have"):
        safety_arrays([SafetyEvent("collision", "left", "stop", 0, 0, "", tick=10)], rules, 10, 5)


def test_recorded_safety_events_load_with_lerobots_loader(tmp_path):
    """A policy that asks for more than full rate: each tick's clips are in the dataset, per tool."""
    from roboscope_gym.teleop.devices.policy import PolicyDevice

    root = tmp_path / "safety"
    wild = np.zeros(10)
    wild[1], wild[8] = 1.6, -2.0  # left.left_right and right.roll out of range
    out = _record(root, episodes=1, seconds=0.4, device=PolicyDevice(lambda obs: wild))
    ds = _load(root)
    for key in ("safety.action.level", "safety.action.value", "safety.rcm.level", "safety.watchdog.level"):
        assert key in ds.features, key
    lv = np.array(ds.hf_dataset["safety.action.level"])  # (frames, ticks, tools)
    val = np.array(ds.hf_dataset["safety.action.value"])
    assert lv.shape == (10, 5, 2) and np.all(lv == 2)  # a clip on every tick, for both tools
    assert np.all(val[:, :, 0] == np.float32(1.6)) and np.all(val[:, :, 1] == np.float32(2.0))
    assert out["episodes"][0]["safety"]["action"]["clip"] == 2 * 10 * 5
    item = ds[3]
    assert tuple(item["safety.action.level"].shape) == (5, 2)


def test_the_safety_panel_shows_only_this_episodes_events(tmp_path):
    """The window's safety lines start empty each episode: episode 1 ends in a run of clips, episode 2
    is idle, and none of episode 1's lines is shown in it (the panel lived for the session and keyed
    its times on the episode clock: a clip at 0.4 s of episode 1 was still shown at 0.0-2.4 s of the
    next)."""
    from roboscope_gym.teleop.devices.policy import PolicyDevice

    wild = np.zeros(10)
    wild[1] = 1.6  # left.left_right out of range: a clip on every tick
    episode = [0]

    class Wild(PolicyDevice):
        def reset(self):
            episode[0] += 1
            super().reset()

    device = Wild(lambda obs: wild if episode[0] == 1 else np.zeros(10))
    cfg = SessionConfig(task=TASK, root=tmp_path / "panel", episodes=2, device="expert", realtime=False,
                        episode_time_s=0.4, image_size=SMALL, vcodec="h264")
    window = _Window()
    out = record_session(cfg, device, env=make_env(cfg), window=window)
    assert [e["safety"].get("action", {}).get("clip", 0) > 0 for e in out["episodes"]] == [True, False]
    # the attempts' frames (not the countdown's, shown while the dataset opens in its thread)
    frames = [o for o in window.shown if "countdown" in o]
    first, second = frames[:10], frames[10:]
    assert len(second) == 10
    assert any(o["safety"] for o in first)  # the clips are shown in their episode
    assert not any(o["safety"] for o in second), [o["safety"] for o in second if o["safety"]][:1]


def test_episode_metadata_is_strict_json_when_no_key_was_pressed(tmp_path):
    """No key pressed: no latency sample, whose figures are NaN; the metadata line is still JSON."""
    import json

    from roboscope_gym.dataset.writer import EPISODE_META

    root = tmp_path / "idle"
    cfg = SessionConfig(task=TASK, root=root, episodes=1, device="idle", realtime=True, episode_time_s=0.2,
                        image_size=SMALL, vcodec="h264")
    env = make_env(cfg)

    class Idle(InputDevice):  # fresh samples, no key event ever
        name = "idle"

        def poll(self, view=None):
            import time as _time

            return DeviceInput(np.zeros(10), _time.perf_counter(), 0.0)

    out = record_session(cfg, Idle(), env=env)
    assert out["episodes"][0]["loop"]["latency_ms"]["n"] == 0
    line = (root / EPISODE_META).read_text().splitlines()[0]
    info = json.loads(line, parse_constant=lambda c: pytest.fail(f"{c} in the metadata: not JSON"))
    assert info["loop"]["latency_ms"]["median"] is None


class _Countdown(InputDevice):
    """Speed keys and then one episode key during the start countdown."""

    name = "countdown"

    def __init__(self, last_event: str):
        self.last_event, self.polls = last_event, 0

    def poll(self, view=None):
        self.polls += 1
        inp = DeviceInput.idle()
        if self.polls == 1:
            inp.speed_steps = (1, -2)  # LCtrl once, RAlt twice
        elif self.polls == 3:
            inp.events = (self.last_event,)
        return inp


class _Window:
    def __init__(self):
        self.shown = []
        self.quit_requested = False

    def show(self, images, overlay):
        self.shown.append(overlay)


@pytest.mark.parametrize("key, outcome", [(STOP, "stop"), (NEXT, "next")])
def test_keys_during_the_start_countdown_count(tmp_path, key, outcome):
    """Esc in the countdown ends the session before the episode; Right arrow starts it at once;
    the speed keys pressed while waiting set the speeds (they used to be thrown away)."""
    import time as _time

    from roboscope_gym.recording import session as sess

    root = tmp_path / f"cd_{outcome}"
    cfg = SessionConfig(task=TASK, root=root, episodes=1, device="keyboard", realtime=True, reset_time_s=30.0,
                        episode_time_s=0.2, image_size=SMALL, vcodec="h264")
    env = make_env(cfg)
    env.runtime.set_speed(0.5)
    window = _Window()
    t0 = _time.perf_counter()
    result = sess._reset_phase(cfg, env, _Countdown(key), window, 0)
    assert _time.perf_counter() - t0 < 5.0  # not the 30 s countdown
    assert result == key
    assert env.runtime.speeds == (np.float32(0.6), np.float32(0.3))
    assert window.shown and "starting in" in window.shown[0]["status"]
    if key == STOP:
        out = record_session(cfg, _Countdown(STOP), env=env, window=window)
        assert out["stopped"] and out["episodes"] == []
    env.close()


# --- the supervisor's interventions pause the attempt (the remote console; part 5 of issue 26) ------


class Intervening(InputDevice):
    """The expert, with the remote console's interventions in given frames: `spans` are (attempt,
    first frame, end frame, kind, by); an emergency stop also holds the tools (`DeviceInput.hold`),
    as the console's keyboard does. `events` are episode-control events at (attempt, frame)."""

    name = "intervening"

    def __init__(self, inner: InputDevice, spans, events=None, ticks_per_step: int = 5):
        self.inner, self.spans, self.events, self.tps = inner, list(spans), dict(events or {}), ticks_per_step
        self.attempt, self.polls = -1, 0

    def observe(self, obs):
        self.inner.observe(obs)

    def reset(self):
        self.inner.reset()
        self.attempt += 1
        self.polls = 0

    def _active(self, frame: int):
        return tuple((kind, by) for a, first, end, kind, by in self.spans if a == self.attempt and first <= frame < end)

    @property
    def interventions(self):
        return self._active(max(0, self.polls - 1) // self.tps)  # the frame the last poll was in

    def poll(self, view=None) -> DeviceInput:
        inp = self.inner.poll(view)
        frame = self.polls // self.tps
        self.polls += 1
        for kind, by in self._active(frame):
            if kind == "estop":
                inp.hold = f"emergency stop pressed by the {by}"
        ev = self.events.get((self.attempt, frame))
        if ev and self.polls % self.tps == 1:
            inp.events = (ev,)
        return inp


def test_an_intervention_pauses_the_attempts_clock_is_listed_and_is_not_scored_as_a_fail(tmp_path):
    root = tmp_path / "paused"
    cfg = SessionConfig(task=TASK, root=root, episodes=1, device="expert", realtime=False, episode_time_s=1.0,
                        image_size=SMALL, vcodec="h264")
    env = make_env(cfg)
    # the supervisor takes the lock at frame 5 and presses the emergency stop at frame 8 (until 15),
    # then hands the lock back at frame 20: 15 frames (0.6 s) of the recording are not the trainee's
    dev = Intervening(expert_device(env), [(0, 5, 20, "takeover", "supervisor"), (0, 8, 15, "estop", "supervisor")])
    out = record_session(cfg, dev, env=env)
    env.close()
    (ep,) = out["episodes"]
    assert ep["end_reason"] == "time" and ep["frames"] == 25 + 15  # the 1 s limit is the attempt's clock
    assert ep["interventions"] == [
        {"kind": "takeover", "by": "supervisor", "t_s": 0.2, "duration_s": 0.6, "frames": [5, 20]},
        {"kind": "estop", "by": "supervisor", "t_s": 0.32, "duration_s": 0.28, "frames": [8, 15]}]
    a = ep["assessment"]
    assert a["time_s"] == pytest.approx(1.0) and a["paused_s"] == pytest.approx(0.6)  # the trainee's time
    assert a["counted"] is False and a["passed"] is None and a["passed_if_counted"] is False
    assert ep["duration_s"] == pytest.approx(1.6)  # the recording's length: every frame was saved (replay)
    line = read_episode_info(root)[0]
    assert line["interventions"] == ep["interventions"] and line["assessment"]["counted"] is False
    assert replay_episode(root, 0)["max_joint_error_rad"] <= 1e-6


def test_an_attempt_without_interventions_is_scored_as_before(tmp_path):
    root = tmp_path / "plain"
    cfg = SessionConfig(task=TASK, root=root, episodes=1, device="expert", realtime=False, episode_time_s=0.4,
                        image_size=SMALL, vcodec="h264", cameras=())
    env = make_env(cfg)
    out = record_session(cfg, Intervening(expert_device(env), []), env=env)
    env.close()
    (ep,) = out["episodes"]
    assert ep["interventions"] is None and "counted" not in ep["assessment"] and ep["frames"] == 10


def test_end_finishes_the_attempt_and_the_session_goes_on(tmp_path):
    from roboscope_gym.teleop.device import END

    root = tmp_path / "end"
    cfg = SessionConfig(task=TASK, root=root, episodes=2, device="expert", realtime=False, episode_time_s=0.4,
                        image_size=SMALL, vcodec="h264", cameras=())
    env = make_env(cfg)
    out = record_session(cfg, Intervening(expert_device(env), [], events={(0, 4): END}), env=env)
    env.close()
    assert not out["stopped"]
    assert [(e["end_reason"], e["frames"]) for e in out["episodes"]] == [("next", 5), ("time", 10)]


def test_the_panel_names_the_estop_and_starts_afresh_with_each_attempt(tmp_path):
    root = tmp_path / "panel"
    cfg = SessionConfig(task=TASK, root=root, episodes=2, device="expert", realtime=False, episode_time_s=0.4,
                        image_size=(48, 64), vcodec="h264")
    env = make_env(cfg)
    window = _Window()
    dev = Intervening(expert_device(env), [(0, 3, 5, "estop", "supervisor"), (1, 3, 5, "estop", "supervisor")])
    record_session(cfg, dev, env=env, window=window)
    env.close()
    second = [o for o in window.shown if o.get("episode") == "2/2"]
    lines = {text for o in second for _, text in o["safety"]}
    assert lines == {"stop e-stop (both): emergency stop pressed by the supervisor; both tools stopped"}, lines
    paused = [o for o in second if o.get("paused")]
    assert len(paused) == 2 and all(o["paused"] == "PAUSED: the supervisor's emergency stop is on" for o in paused)
    assert len({o["time"] for o in paused}) == 1  # the attempt's clock stood still
    assert all("PAUSED" in o["countdown"] for o in paused)


def test_an_interrupted_attempts_card_says_not_counted_instead_of_its_verdict():
    from roboscope_gym.assessment.scorecard import Scorecard

    kw = dict(task="peg_transfer", trainee="t", end_reason="next", success=False, time_s=2.6, cutoff_s=300.0,
              raw=0.0, penalties={}, force_warnings=0, rcm_warnings=0, safety_stops=0, normalised=0.0,
              passed=False, proficiency_time_s=134.0, reference="scripted experts")
    card = Scorecard(**kw)
    assert any("not passed" in t for t, _ in card.lines())
    flagged = Scorecard(**kw, interventions=[{"kind": "estop", "by": "supervisor", "t_s": 8.6, "duration_s": 17.0,
                                              "frames": [215, 640]}], paused_s=17.0)
    texts = [t for t, _ in flagged.lines()]
    assert not any("not passed" in t or "PASSED" in t for t in texts), texts
    assert texts[1] == ("interrupted: emergency stop by the supervisor (17.0 s). The clock was paused for 17.0 s; "
                        "not counted as a pass or a fail")
    assert any(t.startswith("score 0") and t.endswith("not counted") for t in texts)
    assert flagged.time_s == 2.6 and flagged.assessment()["passed"] is None


# --- Esc on site and on the remote console (issue 26): it ends the attempt; again, on site, the session ---


class _EscTwice(InputDevice):
    """The expert, with Esc (END) at frame 3 of the first attempt and again on its scorecard."""

    name = "esc-twice"

    def __init__(self, inner: InputDevice, owns_session: bool):
        self.inner, self.owns_session, self.polls, self.attempt = inner, owns_session, 0, -1
        self.ended = False  # Esc was pressed in the attempt: the next view-less poll is the card's

    def observe(self, obs):
        self.inner.observe(obs)

    def reset(self):
        self.inner.reset()
        self.attempt += 1
        self.polls = 0

    def poll(self, view=None):
        inp = self.inner.poll(view) if view is not None else DeviceInput.idle()
        self.polls += view is not None  # the attempt's polls (the countdown's and the card's have no view)
        if view is None and self.ended and self.attempt == 0:  # on the first attempt's card (its polls have no view)
            inp.events = (END,)
        elif view is not None and self.attempt == 0 and self.polls == 3 * 5 + 1:
            inp.events, self.ended = (END,), True
        return inp


class _CardWindow(_Window):
    def __init__(self):
        super().__init__()
        self.cards = 0

    def show_scorecard(self, images, card):
        self.cards += 1


@pytest.mark.parametrize("on_site", [True, False])
def test_esc_ends_the_attempt_and_again_on_the_card_the_session_on_site_only(tmp_path, on_site):
    root = tmp_path / f"esc_{on_site}"
    cfg = SessionConfig(task=TASK, root=root, episodes=2, device="expert", realtime=False, episode_time_s=0.4,
                        image_size=SMALL, vcodec="h264", cameras=(), scorecard_s=0.3)
    env = make_env(cfg)
    window = _CardWindow()
    out = record_session(cfg, _EscTwice(expert_device(env), owns_session=on_site), env=env, window=window)
    env.close()
    first = out["episodes"][0]
    assert first["end_reason"] == "next" and first["frames"] < 10  # Esc ended the attempt early; it is saved
    if on_site:  # Esc on the card: the trainee at the window ends their session
        assert out["stopped"] and len(out["episodes"]) == 1
    else:  # the remote console's trainee cannot: the session goes on to its second attempt
        assert not out["stopped"] and [e["end_reason"] for e in out["episodes"]] == ["next", "time"]
        assert window.cards > 1  # the card stayed up for its time (Esc on it did nothing)


def _expert_along(ticks: np.ndarray, info: dict) -> np.ndarray:
    """The target_touch expert's command at each state of a recorded episode: a fresh env reset
    to the episode's seed, its ticks replayed one step at a time, a probe expert asked before each."""
    from roboscope_gym.envs.base import RoboScopeEnv
    from roboscope_gym.tasks import make_expert
    from roboscope_gym.teleop.loop import replay_ticks

    env = RoboScopeEnv("target_touch", control_rate_hz=info["control_rate_hz"], env_rate_hz=info.get("env_rate_hz"))
    env.reset(seed=int(info["seed"]))
    probe = make_expert("target_touch")
    probe.reset(env.view, env.task)
    again = []
    for t in range(len(ticks)):
        again.append(probe(env.view, env.task))
        replay_ticks(env, ticks[t])
    return np.array(again)


def test_dart_records_the_experts_clean_action_and_executes_a_noisy_one(tmp_path):
    """DART (`roboscope record --device expert --dart SIGMA`): each frame's action is the expert's
    command without the noise, the executed one (tick_commands) has the noise on the tip rates only,
    and the same seed draws the same noise."""
    from roboscope_gym.recording.replay import episode_columns
    from roboscope_gym.teleop.devices.policy import DART_ELEMENTS, DartDevice

    def run(root, sigma):
        cfg = SessionConfig(task="target_touch", root=root, episodes=1, device="expert", realtime=False,
                            episode_time_s=2.0, cameras=())
        env = make_env(cfg)
        dev = expert_device(env, dart_sigma=sigma)
        assert isinstance(dev, DartDevice) == bool(sigma)
        record_session(cfg, dev, env=env)
        cols = episode_columns(root, 0, ("action", "tick_commands", "observation.state"))
        return cols["action"], cols["tick_commands"][:, 0, :10], cols["observation.state"], read_episode_info(root)[0]

    clean, executed, states, info = run(tmp_path / "plain", 0.0)
    np.testing.assert_array_equal(clean, executed)  # no noise: the action is what was executed
    assert "dart_sigma" not in (info.get("labels") or {})
    action, executed, dart_states, info = run(tmp_path / "dart", 0.2)
    noise = executed - action
    others = [i for i in range(10) if i not in DART_ELEMENTS]
    assert np.abs(noise[:, others]).max() == 0.0
    inside = np.abs(executed[:, list(DART_ELEMENTS)]) < 1.0  # where the sum was not clipped
    assert 0.15 < noise[:, list(DART_ELEMENTS)][inside].std() < 0.25
    assert not np.allclose(dart_states, states)  # the noise moved the tools
    assert info["labels"]["dart_sigma"] == 0.2
    # the recorded action is the clean expert's at each recorded state: replayed tick for tick, an
    # expert of its own put in each state commands it
    ticks = episode_columns(tmp_path / "dart", 0, ("tick_commands",))["tick_commands"]
    np.testing.assert_allclose(_expert_along(ticks, info), action, atol=1e-6)
    _, executed_again, _, _ = run(tmp_path / "dart2", 0.2)
    np.testing.assert_array_equal(executed_again, executed)


def test_dagger_records_the_experts_label_of_the_policys_states(tmp_path):
    """DAgger (`roboscope record --device policy --dagger`): the shipped checkpoint drives, and each
    frame's action is the scripted expert's command in the state the policy reached: replayed tick
    for tick, an expert of its own put in each state commands it. The executed command is the
    policy's (tick_commands), and the episode's labels say so."""
    from roboscope_gym.recording.replay import episode_columns
    from roboscope_gym.recording.session import open_device
    from roboscope_gym.teleop.devices.policy import DaggerDevice

    ckpt = Path(__file__).parents[2] / "policies" / "checkpoints" / "act_target_touch_dart50"
    root = tmp_path / "dagger"
    cfg = SessionConfig(task="target_touch", root=root, episodes=1, device="policy", realtime=False,
                        episode_time_s=1.5, cameras=(), seed=7)
    env = make_env(cfg)
    dev = open_device("policy", env, policy_path=ckpt, dagger=True)
    assert isinstance(dev, DaggerDevice)
    record_session(cfg, dev, env=env)
    cols = episode_columns(root, 0, ("action", "tick_commands"))
    action, ticks = cols["action"], cols["tick_commands"]
    info = read_episode_info(root)[0]
    assert info["labels"]["dagger"] == {"driver": str(ckpt), "labels": "scripted expert"}
    executed = ticks[:, 0, :10]
    assert np.abs(executed - action).max() > 1e-3  # the policy is not the expert
    assert info["seed"] == 7
    np.testing.assert_allclose(_expert_along(ticks, info), action, atol=1e-6)


def test_dagger_and_dart_are_refused_for_the_wrong_device(tmp_path):
    """--dagger is for a policy and --dart for the expert, each with a message that says which; a
    checkpoint trained on absolute targets is refused before it drives anything."""
    from roboscope_gym.checkpoint import CheckpointError
    from roboscope_gym.recording.session import open_device

    env = make_env(SessionConfig(task="target_touch", root=tmp_path / "x", device="expert", cameras=()))
    with pytest.raises(ValueError, match="--dagger .* for --device policy, not expert"):
        open_device("expert", env, dagger=True)
    with pytest.raises(ValueError, match="--dart.* for --device expert"):
        open_device("policy", env, policy_path=tmp_path, dart_sigma=0.1)
    ckpt = tmp_path / "abs"
    ckpt.mkdir()
    src = Path(__file__).parents[2] / "policies" / "checkpoints" / "act_target_touch_dart50"
    (ckpt / "config.json").write_text((src / "config.json").read_text())
    card = json.loads((src / "roboscope.json").read_text())
    (ckpt / "roboscope.json").write_text(json.dumps({**card, "action_mode": "absolute"}))
    with pytest.raises(CheckpointError, match="trained on absolute actions"):
        open_device("policy", env, policy_path=ckpt, dagger=True)
    assert not (tmp_path / "x").exists()
