"""A recording interrupted while it saves an episode, at each write of the save (the order is in
roboscope_gym/dataset/durability.py's docstring): by a simulated SIGKILL, by Ctrl-C and by a
full disk; then every episode saved before loads with LeRobot's loader, its video decodes, it
replays, and --resume goes on. Also: a real `kill -9` mid-save, what `recover` vouches for, the
caches, OSErrors as error lines and --resume's checks."""

from __future__ import annotations

import builtins
import errno
import io
import json
import os
import shutil
import signal
import socket
import sys
import tempfile
import textwrap
import time
from pathlib import Path

from conftest import kill_9_at_marker

import pytest

from roboscope_gym.teleop.devices.policy import expert_device
from roboscope_gym.dataset.writer import EPISODE_META, DemoWriter, RecordingError, read_episode_info, recover
from roboscope_gym.recording.replay import replay_episode
from roboscope_gym.recording.session import SessionConfig, make_env, record_session
from roboscope_gym.dataset.video import video_backend

TASK = "trajectory_tracking"
SMALL = (96, 128)
SECONDS = 0.2  # 5 frames an episode
FRAMES = 5


class Killed(BaseException):
    """A kill, where a test needs one outside a recording (a BaseException, as SIGKILL is no
    exception the code could catch)."""


pytestmark = pytest.mark.usefixtures("own_datasets_cache")  # LeRobot caches into the tests' folder


@pytest.fixture(scope="module")
def env():
    e = make_env(SessionConfig(task=TASK, root=Path("unused"), image_size=SMALL))
    yield e
    e.close()


@pytest.fixture(scope="module")
def replay_env():
    from roboscope_gym.envs.base import RoboScopeEnv

    e = RoboScopeEnv(TASK)
    yield e
    e.close()


def _record(root: Path, env, episodes: int = 1, resume: bool = False, seed: int = 0, cameras=None) -> dict:
    cfg = SessionConfig(task=TASK, root=root, episodes=episodes, device="expert", realtime=False, episode_time_s=SECONDS,
                        image_size=SMALL, vcodec="h264", resume=resume, seed=seed,
                        cameras=tuple(cameras or env.cameras))
    return record_session(cfg, expert_device(env), env=env)


def _load(root: Path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(f"local/{root.name}", root=root, video_backend=video_backend())


@pytest.fixture(scope="module")
def one_episode(tmp_path_factory, env) -> Path:
    """A dataset with one saved episode (seed 0), never touched: tests work on copies."""
    root = tmp_path_factory.mktemp("base") / "demo"
    _record(root, env, episodes=1)
    return root


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def _leftovers(root: Path) -> list[str]:
    """What no saved episode uses and loading does not need: temporary folders and files (those
    `recover` moved into quarantine/ are not left over: nothing loads from there)."""
    return sorted(str(p.relative_to(root)) for p in [*root.glob("tmp*"), *root.rglob("*.roboscope-tmp")]
                  if not p.relative_to(root).parts[0] == "quarantine")


def check_loads(root: Path, n: int, loader=None) -> None:
    """`root` holds exactly episodes 0..n-1, as it is: the loader (LeRobot's own by default) reads
    them, the first and last frame of each decode to a real image, each has its line with its seed
    (0..n-1), and nothing is left over (no temporary file, nothing for `recover` to do)."""
    from roboscope_gym.dataset import durability

    ds = (loader or _load)(root)
    assert ds.meta.total_episodes == n and ds.meta.total_frames == n * FRAMES
    assert len(ds.hf_dataset) == n * FRAMES
    for k in range(n):
        ep = ds.meta.episodes[k]
        for idx in (ep["dataset_from_index"], ep["dataset_to_index"] - 1):
            img = ds[idx]["observation.images.endoscope"]
            assert tuple(img.shape) == (3, *SMALL) and float(img.std()) > 0.02
    lines = read_episode_info(root)
    assert [i["episode_index"] for i in lines] == list(range(n)) and [i["seed"] for i in lines] == list(range(n))
    assert not _leftovers(root)
    assert durability._survey(root).repairs == []


def assert_same_stats(root: Path, reference: Path) -> None:
    """meta/stats.json of `root` is that of `reference` (to float rounding: `recover` recomputes
    it from the per-episode statistics where LeRobot aggregated them one episode at a time)."""
    import numpy as np

    got, want = (json.loads((r / "meta" / "stats.json").read_text()) for r in (root, reference))
    assert set(got) == set(want)
    for feature, stats in want.items():
        for key, value in stats.items():
            np.testing.assert_allclose(got[feature][key], value, rtol=1e-6, atol=1e-9, err_msg=f"{feature} {key}")


def _quick_load(root: Path):
    """LeRobot's loader with the episode table read by pyarrow (`open_dataset`: the same
    columns, a second faster; it also refuses a folder that needs `recover`)."""
    from roboscope_gym.dataset.writer import open_dataset

    return open_dataset(root)


def check_resume_goes_on(root: Path, n: int, env, replay_env) -> None:
    """--resume adds episode n (seed n); then all n + 1 load (`check_loads`) and replay to 1e-6 rad."""
    out = _record(root, env, episodes=1, resume=True)
    assert [e["episode_index"] for e in out["episodes"]] == [n] and out["episodes"][0]["seed"] == n
    check_loads(root, n + 1)
    for k in range(n + 1):
        assert replay_episode(root, k, env=replay_env)["max_joint_error_rad"] <= 1e-6


# --- the injection ------------------------------------------------------------------------------


class Injector:
    """Fires once, at the chosen point, while `DemoWriter.save` runs (armed there only)."""

    def __init__(self, monkeypatch, root: Path, mode: str, snapshot: Path):
        self.mp, self.root, self.mode, self.snapshot_dir = monkeypatch, root, mode, snapshot
        self.armed = self.fired = False
        orig = DemoWriter.save

        def save(writer, info):
            self.armed = True
            try:
                return orig(writer, info)
            finally:
                self.armed = False

        monkeypatch.setattr(DemoWriter, "save", save)

    def ready(self) -> bool:
        return self.armed and not self.fired

    def fire(self) -> None:
        if not self.ready():
            return
        self.fired = True
        if self.mode == "kill":
            # SIGKILL, simulated: the folder copied as it is on disk at this moment (what a SIGKILL
            # leaves: no `finally:`, no finalizer runs after it); then, in this process, a Ctrl-C
            # at the same point: what the recorder does as it unwinds reaches the folder, not the copy
            shutil.copytree(self.root, self.snapshot_dir)
            raise KeyboardInterrupt
        if self.mode == "disk-full":
            raise OSError(errno.ENOSPC, "No space left on device", str(self.root / "data"))
        if self.mode == "signal":  # a real Ctrl-C: the signal, delivered to this process now
            os.kill(os.getpid(), signal.SIGINT)
            return
        raise AssertionError(self.mode)


def after(obj, name, when=lambda *a, **k: True):
    """Fire right after `obj.name(...)` returns (where `when` holds for its arguments)."""

    def install(inj: Injector):
        orig = getattr(obj, name)

        def wrapper(*a, **k):
            out = orig(*a, **k)
            if inj.ready() and when(*a, **k):
                inj.fire()
            return out

        inj.mp.setattr(obj, name, wrapper)

    return install


def before(obj, name):
    """Fire instead of calling `obj.name(...)` (a kill just before it)."""

    def install(inj: Injector):
        orig = getattr(obj, name)

        def wrapper(*a, **k):
            inj.fire()
            return orig(*a, **k)

        inj.mp.setattr(obj, name, wrapper)

    return install


def parquet(kind: str, event: str):
    """Fire after a parquet writer of LeRobot's data ("data") or episode table ("episodes")
    was opened (the file exists, footerless), wrote its rows (footerless), or closed (footer).

    Only a writer of the folder being recorded, and never a close that the garbage collector
    runs (`ParquetWriter.__del__` closes a writer still open): a writer of another dataset
    collected while the save runs is not the save's write, and an exception raised inside
    `__del__` is printed and dropped, so the kill would never reach the recorder."""
    import pyarrow.parquet as pq

    part = f"{os.sep}data{os.sep}" if kind == "data" else f"{os.sep}meta{os.sep}episodes{os.sep}"

    def ours(inj: Injector, where) -> bool:
        return inj.ready() and part in str(where) and Path(str(where)).is_relative_to(inj.root)

    def install(inj: Injector):
        W = pq.ParquetWriter
        if event == "open":
            orig = W.__init__

            def init(self, where, *a, **k):
                orig(self, where, *a, **k)
                if ours(inj, where):
                    inj.fire()

            inj.mp.setattr(W, "__init__", init)
        elif event == "rows":
            orig = W.write_table

            def write_table(self, *a, **k):
                orig(self, *a, **k)
                if ours(inj, self.where):
                    inj.fire()

            inj.mp.setattr(W, "write_table", write_table)
        else:
            orig = W.close

            def close(self):
                was_open = self.is_open
                orig(self)
                by_gc = sys._getframe(1).f_code is W.__del__.__code__
                if was_open and not by_gc and ours(inj, self.where):
                    inj.fire()

            inj.mp.setattr(W, "close", close)

    return install


def torn_json(filename: str):
    """A kill while `filename` is being written: half its JSON is on disk, then the kill."""

    def install(inj: Injector):
        orig = json.dump

        def dump(obj, fp, *a, **k):
            if inj.ready() and filename in Path(getattr(fp, "name", "")).name:
                text = json.dumps(obj, *a, **k)
                fp.write(text[: len(text) // 2])
                fp.flush()
                inj.fire()
                fp.write(text[len(text) // 2:])
                return None
            return orig(obj, fp, *a, **k)

        inj.mp.setattr(json, "dump", dump)

    return install


class _TornFile:
    """A file whose writes stop halfway for the kill."""

    def __init__(self, f, inj):
        self._f, self._inj = f, inj

    def write(self, text):
        half = len(text) // 2
        self._f.write(text[:half])
        self._f.flush()
        self._inj.fire()
        return self._f.write(text[half:]) + half

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return self._f.__exit__(*exc)

    def __getattr__(self, name):
        return getattr(self._f, name)


def torn_lines(inj: Injector):
    """A kill while meta/roboscope_episodes.jsonl (or its temporary file) is being written."""
    orig = builtins.open

    def opener(file, mode="r", *a, **k):
        f = orig(file, mode, *a, **k)
        if inj.ready() and "roboscope_episodes" in str(file) and any(c in mode for c in "wa"):
            return _TornFile(f, inj)
        return f

    inj.mp.setattr(builtins, "open", opener)


def _lerobot():
    import pandas as pd
    from lerobot.datasets import dataset_metadata, dataset_writer
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.datasets.video_utils import StreamingVideoEncoder

    return pd, dataset_metadata, dataset_writer, LeRobotDataset, StreamingVideoEncoder


pd, dataset_metadata, dataset_writer, LeRobotDataset, StreamingVideoEncoder = _lerobot()

#: the save of episode k >= 1, write by write, in the order it does them: (name, injection, whether
#: the episode is saved after a kill there, and after a Ctrl-C there). They differ at one point: a
#: Ctrl-C once the episode table's rows are written lets the recorder close that table (the
#: episode is complete on disk), a kill leaves it without its footer.
SAVE_POINTS = [
    ("our metadata line, cut off", torn_lines, (False, False)),
    ("data file created", parquet("data", "open"), (False, False)),
    ("data rows written, no footer", parquet("data", "rows"), (False, False)),
    ("video encoded in LeRobot's tmp folder", after(StreamingVideoEncoder, "finish_episode"), (False, False)),
    ("video moved into videos/", after(shutil, "move", lambda src, dst, *a, **k: f"{os.sep}videos{os.sep}" in str(dst)),
     (False, False)),
    ("encoder's tmp folder removed", after(shutil, "rmtree", lambda p, *a, **k: Path(p).name.startswith("tmp")),
     (False, False)),
    ("info.json cut off", torn_json("info.json"), (False, False)),
    ("info.json counting the episode", after(dataset_metadata, "write_info"), (False, False)),
    ("stats.json cut off", torn_json("stats.json"), (False, False)),
    ("stats.json with the episode", after(dataset_metadata, "write_stats"), (False, False)),
    ("data file closed (footer)", parquet("data", "close"), (False, False)),
    ("episode table created", parquet("episodes", "open"), (False, False)),
    ("episode table rows written, no footer", parquet("episodes", "rows"), (False, True)),
    ("episode table closed: the commit", parquet("episodes", "close"), (True, True)),
    ("writer reopened for the next episode", before(LeRobotDataset, "resume"), (True, True)),
]
#: the save of the first episode (k = 0) writes a few things more
FIRST_POINTS = [
    ("tasks.parquet written", after(pd.DataFrame, "to_parquet", lambda self, path, *a, **k: "tasks.parquet" in str(path)), False),
    ("data rows written, no footer", parquet("data", "rows"), False),
    ("info.json with the video's encoding", after(dataset_writer, "write_info"), False),
    ("episode table closed: the commit", parquet("episodes", "close"), True),
]


def _interrupt(root: Path, mode: str, install, env, monkeypatch, snapshot: Path, resume: bool = True):
    """Record one episode into `root` with the interruption installed; returns the Injector and
    the exception the recording ended with. The injection is removed afterwards."""
    inj = Injector(monkeypatch, root, mode, snapshot)
    install(inj)
    try:
        _record(root, env, episodes=1, resume=resume, seed=0)
        raised = None
    except BaseException as e:  # noqa: BLE001 - the test looks at what came out
        raised = e
    monkeypatch.undo()
    assert inj.fired, "the kill point was never reached: the test would test nothing"
    return inj, raised


@pytest.mark.parametrize("name, install, committed", SAVE_POINTS, ids=[p[0] for p in SAVE_POINTS])
def test_kill_or_ctrl_c_during_the_save(name, install, committed, one_episode, tmp_path, env, replay_env, monkeypatch):
    """At each point of the save of episode 1. Ctrl-C: it comes out as KeyboardInterrupt (it was a
    KeyError), and the folder loads as it is. SIGKILL (the folder as the kill left it): after
    `recover`, episode 0 loads, decodes and replays, episode 1 is there only if its episode table
    was complete, and --resume goes on."""
    root, killed = _copy(one_episode, tmp_path / "demo"), tmp_path / "killed"
    _, raised = _interrupt(root, "kill", install, env, monkeypatch, killed)
    assert isinstance(raised, KeyboardInterrupt), repr(raised)
    check_loads(root, 1 + committed[1], _quick_load)  # Ctrl-C
    if not committed[1]:
        assert_same_stats(root, one_episode)
    n = 1 + committed[0]
    report = recover(killed)  # SIGKILL
    assert report["episodes"] == n and report["frames"] == n * FRAMES
    assert report["decoded_frames"] == 2 * n  # the first and last frame of each episode's one video
    assert report["episodes_without_metadata"] == []
    if not committed[0]:
        assert_same_stats(killed, one_episode)
    check_resume_goes_on(killed, n, env, replay_env)


@pytest.mark.parametrize("name, install, committed", FIRST_POINTS, ids=[p[0] for p in FIRST_POINTS])
def test_kill_during_the_first_save(name, install, committed, tmp_path, env, replay_env, monkeypatch):
    """The first episode's save writes the task table and the video's encoding too: a kill there
    leaves a dataset of no episode (or the one), which `recover` makes loadable and --resume fills."""
    root, killed = tmp_path / "first", tmp_path / "killed"
    _, raised = _interrupt(root, "kill", install, env, monkeypatch, killed, resume=False)
    assert isinstance(raised, KeyboardInterrupt), repr(raised)
    n = int(committed)
    report = recover(killed)
    assert report["episodes"] == n
    if not n:  # nothing of the lost episode is left: no statistics, no task, no data, no temporary file
        assert not (killed / "meta" / "stats.json").exists() and not (killed / "meta" / "tasks.parquet").exists()
        assert not _leftovers(killed) and not list((killed / "data").rglob("*.parquet"))
    check_resume_goes_on(killed, n, env, replay_env)


@pytest.mark.parametrize("point", ["data rows written, no footer", "info.json counting the episode", "episode table created"])
def test_full_disk_during_the_save_is_an_error_that_keeps_the_saved(point, one_episode, tmp_path, env, monkeypatch):
    """A full disk inside the save: a RecordingError that says what was kept and what to do, and
    the folder loads as it is."""
    install = dict((p[0], p[1]) for p in SAVE_POINTS)[point]
    root = _copy(one_episode, tmp_path / "demo")
    _, raised = _interrupt(root, "disk-full", install, env, monkeypatch, tmp_path / "unused")
    assert isinstance(raised, RecordingError), repr(raised)
    text = str(raised)
    assert "could not save episode 1" in text and "No space left on device" in text
    assert "the 1 episode(s) saved before are intact" in text and "Free some space" in text and "--resume" in text
    check_loads(root, 1, _quick_load)


def test_a_ctrl_c_during_the_save_waits_for_it(one_episode, tmp_path, env, replay_env, monkeypatch):
    """A real SIGINT while the data file is half written: the save finishes (the trainee's episode
    is kept, with its seed), then the recording stops with KeyboardInterrupt."""
    root = _copy(one_episode, tmp_path / "demo")
    # Python's own Ctrl-C handler, as `roboscope record` at a terminal runs with: a test run started
    # in the background by a non-interactive shell (a CI runner) inherits SIGINT ignored, and then
    # the hold rightly steps aside and the signal never arrives
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        _, raised = _interrupt(root, "signal", parquet("data", "rows"), env, monkeypatch, tmp_path / "unused")
    finally:
        signal.signal(signal.SIGINT, previous)
    assert isinstance(raised, KeyboardInterrupt), repr(raised)
    check_loads(root, 2, _quick_load)
    assert replay_episode(root, 1, env=replay_env)["max_joint_error_rad"] <= 1e-6


# --- a real kill -9 -----------------------------------------------------------------------------

_KILL_SCRIPT = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    import pyarrow.parquet as pq
    from roboscope_gym.recording.session import SessionConfig, make_env, record_session
    from roboscope_gym.teleop.devices.policy import expert_device

    root, marker = Path(sys.argv[1]), Path(sys.argv[2])
    write_table = pq.ParquetWriter.write_table

    def stall(self, *a, **k):  # the second episode's data file has appeared: wait to be killed
        write_table(self, *a, **k)
        if str(self.where).endswith("data/chunk-000/file-001.parquet"):
            marker.write_text("saving episode 1")
            time.sleep(120)

    pq.ParquetWriter.write_table = stall
    cfg = SessionConfig(task="trajectory_tracking", root=root, episodes=3, device="expert", realtime=False,
                        episode_time_s=0.2, image_size=(96, 128), vcodec="h264")
    env = make_env(cfg)
    record_session(cfg, expert_device(env), env=env)
""")


def _no_network(monkeypatch) -> list:
    """Any connection attempt is recorded and refused."""
    tried = []

    def connect(self, address, *a, **k):
        tried.append(address)
        raise OSError(errno.ENETUNREACH, "network use in a test that must stay offline")

    monkeypatch.setattr(socket.socket, "connect", connect)
    return tried


@pytest.mark.slow
def test_kill_9_while_saving_the_second_episode(tmp_path, env, replay_env, monkeypatch):
    """The case that found it: a recorder killed from outside the moment the second episode's data file
    appeared. `roboscope recover` (offline) keeps the first episode, and --resume goes on."""
    from typer.testing import CliRunner

    from roboscope_gym.cli import app

    root, marker, script = tmp_path / "k9", tmp_path / "marker", tmp_path / "rec.py"
    script.write_text(_KILL_SCRIPT)
    # the recorder runs this checkout's code (the one under test), offline
    src = str(Path(__file__).resolve().parents[2])
    path = os.pathsep.join(x for x in (src, os.environ.get("PYTHONPATH")) if x)
    kill_9_at_marker(script, [str(root), str(marker)], marker, "the second save", timeout=300,
                     env={"HF_HUB_OFFLINE": "1", "PYTHONPATH": path})
    # what the kill left: a data file without a footer (LeRobot's loader fails on it)
    assert (root / "data" / "chunk-000" / "file-001.parquet").exists()
    with pytest.raises(RecordingError, match="roboscope recover"):
        replay_episode(root, 0, env=replay_env)  # an error that says what to run, not a parquet traceback
    tried = _no_network(monkeypatch)
    r = CliRunner().invoke(app, ["recover", "--root", str(root)])
    assert r.exit_code == 0, r.output
    out = " ".join(r.output.split())
    assert "1 saved episode(s)" in out and "moved aside data/chunk-000/file-001.parquet -> quarantine/" in out, out
    assert list(root.glob("quarantine/*/data/chunk-000/file-001.parquet"))  # moved, not deleted
    assert tried == []
    monkeypatch.undo()
    check_resume_goes_on(root, 1, env, replay_env)


# --- what recover vouches for -------------------------------------------------------------------


def _video(root: Path, episode: int = 0) -> Path:
    return root / "videos" / "observation.images.endoscope" / "chunk-000" / f"file-{episode:03d}.mp4"


def test_recover_decodes_what_it_vouches_for(one_episode, tmp_path):
    """A video cut short is caught (recover used to say "all load" without decoding anything)."""
    root = _copy(one_episode, tmp_path / "demo")
    video = _video(root)
    video.write_bytes(video.read_bytes()[: video.stat().st_size // 2])
    with pytest.raises(RecordingError, match=r"episode 0 of .* does not load: its frame 0 failed to decode.*file-000.mp4"):
        recover(root)


def test_recover_never_goes_online(one_episode, tmp_path, monkeypatch):
    """A saved episode's video deleted: a RecordingError that names the file, and no hub lookup
    (LeRobot left alone looks the folder up on the hub: a traceback offline, a request online);
    `roboscope recover` prints it as one error line."""
    from typer.testing import CliRunner

    from roboscope_gym.cli import app

    root = _copy(one_episode, tmp_path / "demo")
    _video(root).unlink()
    tried = _no_network(monkeypatch)
    with pytest.raises(RecordingError, match=r"file-000.mp4, the observation.images.endoscope video of episode\(s\) \[0\], "
                                             r"is missing.*Put the file back"):
        recover(root)
    r = CliRunner().invoke(app, ["recover", "--root", str(root)])
    assert r.exit_code == 2 and r.output.startswith("error: ") and "is missing" in r.output, r.output
    assert "Traceback" not in r.output
    with pytest.raises(RecordingError, match="is missing"):
        replay_episode(root, 0)
    from roboscope_gym.dataset.writer import open_dataset

    with pytest.raises(RecordingError, match="is missing"):
        open_dataset(root)
    assert tried == []


def test_a_kill_during_recover_loses_no_seed(one_episode, tmp_path, monkeypatch):
    """recover rewrote meta/roboscope_episodes.jsonl in place: a kill there lost every seed. Now
    it writes a new file and renames it; a second recover finishes the job."""
    root = _copy(one_episode, tmp_path / "demo")
    meta = root / EPISODE_META
    stale = json.dumps({**read_episode_info(root)[0], "episode_index": 1, "seed": 1})
    meta.write_text(meta.read_text() + stale + "\n")  # a line of an episode that was never saved

    def torn_open(file, mode="r", *a, **k):
        f = builtins_open(file, mode, *a, **k)
        # the rewrite of the dataset's file (not recover's copy of the old one into quarantine/)
        if "roboscope_episodes" in str(file) and "w" in mode and "quarantine" not in str(file):
            f.write("{\"episode_ind")
            f.flush()
            raise Killed
        return f

    builtins_open = builtins.open
    monkeypatch.setattr(builtins, "open", torn_open)
    monkeypatch.setattr(io, "open", torn_open)  # pathlib's writes
    with pytest.raises(Killed):
        recover(root)
    monkeypatch.undo()
    assert [i["seed"] for i in read_episode_info(root)] == [0, 1]  # untouched
    r = recover(root)
    assert r["metadata_lines_dropped"] == 1
    assert [i["seed"] for i in read_episode_info(root)] == [0] and not _leftovers(root)


# --- caches -------------------------------------------------------------------------------------


def _size(path: Path) -> int:
    return sum(f.stat().st_size for f in Path(path).rglob("*") if f.is_file()) if Path(path).exists() else 0


def test_no_cache_grows_with_the_episode_count(tmp_path, env, replay_env, monkeypatch):
    """Every save re-opened the dataset and LeRobot's loader re-cached its tables under the
    Hugging Face cache (348 KB of cache for 72 KB of data after 4 episodes, growing as the square
    of the episode count). Measured: the datasets cache and the temporary folder after 1 and
    after 6 episodes, each followed by a replay and a recover."""
    import datasets

    cache, tmp = tmp_path / "hf-cache", tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(datasets.config, "HF_DATASETS_CACHE", cache)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))  # this test's own temporary folder
    root = tmp_path / "c"
    sizes = {}
    for n, resume in ((1, False), (6, True)):
        _record(root, env, episodes=1 if n == 1 else 5, resume=resume)
        replay_episode(root, n - 1, env=replay_env)
        recover(root)
        sizes[n] = (_size(cache), _size(tmp), _size(root))
    print(f"(datasets cache, temporary folder, dataset) bytes after 1 and after 6 episodes: {sizes}")
    assert sizes[6][2] > 4 * sizes[1][2]  # the data grew
    assert sizes[6][:2] == sizes[1][:2] == (0, 0), sizes  # the caches did not


# --- OSErrors and --resume's checks -------------------------------------------------------------


def test_a_root_under_a_file_is_an_error_line(tmp_path):
    from typer.testing import CliRunner

    from roboscope_gym.cli import app

    (tmp_path / "notes.txt").write_text("x")
    root = tmp_path / "notes.txt" / "demo"
    r = CliRunner().invoke(app, ["record", "--task", TASK, "--device", "expert", "--root", str(root)])
    assert r.exit_code == 2 and r.output.startswith("error: ") and "is a file, not a folder" in r.output, r.output
    assert "Traceback" not in r.output


def test_a_full_disk_mid_episode_is_an_error_line_that_keeps_the_saved(tmp_path, replay_env, monkeypatch):
    """The video encoder's file cannot be written in the second episode (a full disk): `roboscope
    record` ends with one error line saying what was kept, and the first episode loads."""
    import av
    from typer.testing import CliRunner

    from roboscope_gym.cli import app

    opened = []
    av_open = av.open

    def full_disk(file, mode="r", *a, **k):
        if mode == "w":
            opened.append(file)
            if len(opened) > 1:
                raise OSError(errno.ENOSPC, "No space left on device", str(file))
        return av_open(file, mode, *a, **k)

    monkeypatch.setattr(av, "open", full_disk)
    root = tmp_path / "full"
    r = CliRunner().invoke(app, ["record", "--task", TASK, "--device", "expert", "--episodes", "3", "--episode-time", "0.2",
                                 "--fast", "--no-window", "--root", str(root)])
    monkeypatch.undo()
    assert r.exit_code == 2, r.output
    err = r.output[r.output.index("error: "):]
    assert "No space left on device" in err and "1 episode(s) saved before are intact" in err and "Free some space" in err, err
    assert "Traceback" not in r.output
    ds = _load(root)
    assert ds.meta.total_episodes == 1
    ds[ds.meta.total_frames - 1]
    assert replay_episode(root, 0, env=replay_env)["max_joint_error_rad"] <= 1e-6
    assert not _leftovers(root)


def test_recover_that_cannot_write_is_an_error_line(one_episode, tmp_path, monkeypatch):
    from typer.testing import CliRunner

    from roboscope_gym.cli import app

    root = _copy(one_episode, tmp_path / "demo")
    meta = root / EPISODE_META
    meta.write_text(meta.read_text() + json.dumps({"episode_index": 3, "seed": 3}) + "\n")  # recover drops it

    real_open = builtins.open

    def read_only(file, mode="r", *a, **k):  # the folder's disk turned read-only
        if str(root) in str(file) and any(c in mode for c in "wax+"):
            raise OSError(errno.EROFS, "Read-only file system", str(file))
        return real_open(file, mode, *a, **k)

    monkeypatch.setattr(builtins, "open", read_only)
    monkeypatch.setattr(io, "open", read_only)
    r = CliRunner().invoke(app, ["recover", "--root", str(root)])
    monkeypatch.undo()
    assert r.exit_code == 2 and r.output.startswith("error: recover could not tidy"), r.output
    assert "Read-only file system" in r.output and "Nothing was deleted" in r.output
    assert [i["seed"] for i in read_episode_info(root)] == [0, 3]


@pytest.fixture(scope="module")
def two_cameras(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("cams") / "demo"
    e = make_env(SessionConfig(task=TASK, root=root, image_size=SMALL, cameras=("endoscope", "overview")))
    _record(root, e, episodes=1)
    e.close()
    return root


def test_resume_with_other_cameras_or_size_is_refused_before_anything(two_cameras, tmp_path, env):
    """--resume with fewer cameras than recorded passed the check and failed at the first frame;
    another image size was refused only after `recover` had rewritten files."""
    root = _copy(two_cameras, tmp_path / "demo")
    before = {p: p.stat().st_mtime_ns for p in root.rglob("*")}
    with pytest.raises(RecordingError, match=r"recorded with the camera\(s\) endoscope, overview, this session has "
                                             r"endoscope.*--camera endoscope --camera overview"):
        _record(root, env, resume=True)
    other = make_env(SessionConfig(task=TASK, root=root, image_size=(48, 64), cameras=("endoscope", "overview")))
    with pytest.raises(RecordingError, match=r"its images are 96 x 128 px, this session's 48 x 64"):
        _record(root, other, resume=True)
    other.close()
    assert {p: p.stat().st_mtime_ns for p in root.rglob("*")} == before
    assert _load(root).meta.total_episodes == 1
