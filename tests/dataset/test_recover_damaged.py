"""`recover` on a dataset whose metadata is damaged (not what a kill leaves): it deletes nothing.
Each case counts, by hashing every data and video file before and after (not by what `recover`
says), that no byte of frame data is gone: each file is in place or in ``quarantine/``, the same
bytes. Where no episode table is left they are rebuilt from the data files, and the episodes load
with LeRobot's own loader; metadata that points outside the dataset, or that names one file for
every episode, is refused with nothing changed. (Issue 27, section 2: `recover` deleted all three
episodes of a dataset without ``meta/episodes/``, and the videos of episodes 1-2 when
``video_path`` was a constant.)"""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from roboscope_gym.cli import app
from roboscope_gym.dataset import durability
from roboscope_gym.dataset.durability import QUARANTINE, RecordingError, append_note, read_episode_info, recover
from roboscope_gym.dataset.video import video_backend
from roboscope_gym.recording.session import SessionConfig, make_env, record_session
from roboscope_gym.teleop.devices.policy import expert_device

TASK = "trajectory_tracking"
SMALL = (96, 128)
FRAMES = 5  # 0.2 s an episode at 25 fps


pytestmark = pytest.mark.usefixtures("own_datasets_cache")  # LeRobot caches into the tests' folder


@pytest.fixture(scope="module")
def env():
    e = make_env(SessionConfig(task=TASK, root=Path("unused"), image_size=SMALL))
    yield e
    e.close()


def _record(root: Path, env, episodes: int, resume: bool = False) -> dict:
    cfg = SessionConfig(task=TASK, root=root, episodes=episodes, device="expert", realtime=False, episode_time_s=0.2,
                        image_size=SMALL, vcodec="h264", resume=resume, seed=0, cameras=tuple(env.cameras))
    return record_session(cfg, expert_device(env), env=env)


@pytest.fixture(scope="module")
def three(tmp_path_factory, env) -> Path:
    """Three saved episodes (one data, video and episode-table file each), never touched."""
    root = tmp_path_factory.mktemp("three") / "demo"
    _record(root, env, 3)
    return root


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _frame_files(root: Path) -> dict[str, str]:
    """Every data and video file: dataset-relative path -> SHA-256."""
    return {str(p.relative_to(root)): _sha(p)
            for p in sorted([*root.glob("data/*/*.parquet"), *root.glob("videos/*/*/*.mp4")])}


def _tree(top: Path) -> dict[str, str]:
    return {str(p.relative_to(top)): _sha(p) for p in sorted(top.rglob("*")) if p.is_file()}


def assert_no_frame_lost(before: dict[str, str], root: Path) -> dict[str, str]:
    """Each file of `before` is in place or in the quarantine with the same bytes; returns those
    moved: path -> where it is now."""
    moved = {}
    for rel, h in before.items():
        if (root / rel).is_file() and _sha(root / rel) == h:
            continue
        there = [p for p in (root / QUARANTINE).glob(f"*/{rel}") if _sha(p) == h]
        assert there, f"{rel} is gone: neither in place nor in {QUARANTINE}/ with its bytes"
        moved[rel] = str(there[0].relative_to(root))
    return moved


def _load(root: Path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    with durability.offline(root):
        return LeRobotDataset(f"local/{root.name}", root=root, video_backend=video_backend())


def check_loads(root: Path, n: int) -> None:
    """LeRobot's loader reads episodes 0..n-1, their first and last frames decode, and nothing is
    left for `recover` to do."""
    ds = _load(root)
    assert ds.meta.total_episodes == n and len(ds) == n * FRAMES
    for k in range(n):
        ep = ds.meta.episodes[k]
        for idx in (ep["dataset_from_index"], ep["dataset_to_index"] - 1):
            img = ds[idx]["observation.images.endoscope"]
            assert tuple(img.shape) == (3, *SMALL) and float(img.std()) > 0.02
    assert durability._survey(root).repairs == []


def _edit_info(root: Path, **kw) -> None:
    p = root / "meta" / "info.json"
    p.write_text(json.dumps({**json.loads(p.read_text()), **kw}, indent=4))


def _cli_recover(root: Path):
    return CliRunner().invoke(app, ["recover", "--root", str(root)])


def test_missing_episode_tables_are_rebuilt_from_the_data_files(three, tmp_path, env):
    """meta/episodes/ deleted: recover deleted every data and video file and said "0 saved
    episode(s)". Now it rebuilds the three episode tables from the data files, keeps every file
    in place, says so file by file, and the episodes load with LeRobot's loader; --resume adds a
    fourth and all four load (the rebuilt tables have the columns LeRobot writes)."""
    root = shutil.copytree(three, tmp_path / "demo")
    shutil.rmtree(root / "meta" / "episodes")
    before = _frame_files(root)
    with pytest.raises(RecordingError, match="roboscope recover"):
        durability.require_consistent(root)  # what report and replay say
    r = _cli_recover(root)
    assert r.exit_code == 0, r.output
    assert assert_no_frame_lost(before, root) == {}  # all in place
    lines = [" ".join(x.split()) for x in r.output.splitlines()]
    for k in range(3):
        table, data = f"meta/episodes/chunk-000/file-{k:03d}.parquet", f"data/chunk-000/file-{k:03d}.parquet"
        assert f"rebuilt {table}: episode {k} from {data}" in lines, r.output
        assert f"kept data/chunk-000/file-{k:03d}.parquet: episode {k}" in lines, r.output
        assert f"kept videos/observation.images.endoscope/chunk-000/file-{k:03d}.mp4: episode {k}" in lines, r.output
    assert "3 saved episode(s), 15 frames" in r.output and not any(x.startswith("moved aside") for x in lines)
    check_loads(root, 3)
    assert [i["episode_index"] for i in read_episode_info(root)] == [0, 1, 2]
    _record(root, env, 1, resume=True)
    check_loads(root, 4)


def test_a_constant_video_path_is_refused_and_nothing_changes(three, tmp_path):
    """video_path edited to one file for every episode: recover deleted episodes 1-2's videos
    and said all loaded (episode 1 then showed episode 0's video). Now it is an error line naming
    the field, and not one file of the dataset changes."""
    root = shutil.copytree(three, tmp_path / "demo")
    _edit_info(root, video_path="videos/{video_key}/chunk-000/file-000.mp4")
    before = _tree(root)
    r = _cli_recover(root)
    assert r.exit_code == 2 and r.output.startswith("error: ") and "video_path" in r.output \
        and "has no {chunk_index}" in r.output, r.output
    assert _tree(root) == before


@pytest.mark.parametrize("template", ["../outside/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
                                      "/elsewhere/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"])
def test_a_data_path_outside_the_dataset_is_refused_and_nothing_changes(template, three, tmp_path):
    """data_path pointing outside the folder (here to a copy of the data there): recover took
    every data file of the dataset for a leftover and deleted it. Now: refused, nothing changes,
    inside or out."""
    root = shutil.copytree(three, tmp_path / "demo")
    shutil.copytree(root / "data", tmp_path / "outside")
    _edit_info(root, data_path=template)
    before = _tree(tmp_path)
    r = _cli_recover(root)
    assert r.exit_code == 2 and "leads outside the dataset's data/ folder" in r.output, r.output
    assert _tree(tmp_path) == before
    with pytest.raises(RecordingError, match="leads outside"):  # report and replay refuse it too
        durability.require_consistent(root)


def test_a_cut_off_last_episode_table_moves_its_episode_aside(three, tmp_path):
    """The last episode table cut off (what a kill leaves): its episode's data and video were
    deleted. Now they (and the cut-off table) are moved into quarantine/, byte for byte, with a
    manifest giving each one's SHA-256 and why; episodes 0-1 load."""
    root = shutil.copytree(three, tmp_path / "demo")
    table = root / "meta/episodes/chunk-000/file-002.parquet"
    table.write_bytes(table.read_bytes()[: table.stat().st_size // 2])
    before = {**_frame_files(root), str(table.relative_to(root)): _sha(table)}
    r = recover(root)
    moved = assert_no_frame_lost(before, root)
    want = {"data/chunk-000/file-002.parquet", "videos/observation.images.endoscope/chunk-000/file-002.mp4",
            "meta/episodes/chunk-000/file-002.parquet"}
    assert set(moved) == want and set(r["moved"]) == want
    manifest = json.loads((root / r["quarantine"] / "manifest.json").read_text())
    by_path = {f["path"]: f for f in manifest["files"]}
    for rel in want:
        assert by_path[rel]["action"] == "moved aside" and by_path[rel]["sha256"] == before[rel] and by_path[rel]["why"]
        assert by_path[rel]["to"] == moved[rel]
    assert "cut off" in by_path["meta/episodes/chunk-000/file-002.parquet"]["why"]
    # the metadata it rewrote: the previous versions are kept beside them
    for rel in ("meta/info.json", "meta/roboscope_episodes.jsonl"):
        assert by_path[rel]["action"] == "rewritten" and _sha(root / by_path[rel]["to"]) == _sha(three / rel)
    check_loads(root, 2)
    assert r["episodes"] == 2 and r["decoded_frames"] == 4


def test_a_cut_off_data_file_of_a_saved_episode_is_refused_and_nothing_changes(three, tmp_path):
    root = shutil.copytree(three, tmp_path / "demo")
    f = root / "data/chunk-000/file-001.parquet"
    f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    before = _tree(root)
    r = _cli_recover(root)
    assert r.exit_code == 2 and "the data of episode(s) [1], is missing or damaged" in r.output, r.output
    assert _tree(root) == before


def test_a_file_of_a_saved_episode_no_table_lists_is_refused(three, tmp_path):
    """A data file that no episode table lists but that holds a saved episode's frames is not
    what an interrupted save leaves (the tables are damaged): refused, not moved."""
    root = shutil.copytree(three, tmp_path / "demo")
    shutil.copy(root / "data/chunk-000/file-000.parquet", root / "data/chunk-000/file-007.parquet")
    before = _tree(root)
    r = _cli_recover(root)
    assert r.exit_code == 2 and "holds frames of episode(s) [0]" in r.output, r.output
    assert _tree(root) == before


def test_json_lines_that_are_not_objects_are_skipped_and_kept_aside(three, tmp_path):
    """Lines of meta/roboscope_episodes.jsonl that are JSON but not objects ([1, 2], 3, null)
    made every reader of the file fail (AttributeError, TypeError). They are skipped; recover
    drops them and keeps the previous file in quarantine/."""
    root = shutil.copytree(three, tmp_path / "demo")
    meta = root / "meta/roboscope_episodes.jsonl"
    meta.write_text(meta.read_text() + '[1, 2]\n3\nnull\n"x"\n{"episode_index": "1"}\nnot json{\n')
    old = _sha(meta)
    assert [i["episode_index"] for i in read_episode_info(root)] == [0, 1, 2]
    append_note(root, {"episode_index": 1, "text": "fine"})  # used to raise AttributeError
    r = recover(root)
    assert r["metadata_lines_dropped"] == 6
    assert [i["episode_index"] for i in read_episode_info(root)] == [0, 1, 2]
    [entry] = [f for f in r["files"] if f["path"] == "meta/roboscope_episodes.jsonl"]
    assert entry["action"] == "rewritten" and _sha(root / entry["to"]) == old
