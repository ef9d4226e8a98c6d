"""Each patch of roboscope_gym/library_patches.py against the library it patches: the symbol is
there, with the signature and the behaviour the patch relies on, and the patch has its effect.
A test named ``..._still_needed`` fails when the library itself now does what the patch does:
the patch can then go (docs/library_patches.md says what would replace each).

A failure here after a library upgrade names the patch to update; it is not a flaky test."""

from __future__ import annotations

import contextlib
import gc
import importlib
import inspect
import os
import sys
import textwrap
import time
import types
from pathlib import Path

import numpy as np
import pytest

from roboscope_gym import library_patches as lp
from roboscope_gym.dataset import durability

ROOT = Path(__file__).resolve().parents[1]
FEATURES = {
    "observation.state": {"dtype": "float32", "shape": (3,), "names": None},
    # a 2-D feature, as tick_commands and the safety features are: an Array2D column
    "tick_commands": {"dtype": "float32", "shape": (2, 3), "names": None},
}


def params(fn) -> list[str]:
    return list(inspect.signature(fn).parameters)


def looks_up(fn, name: str) -> bool:
    """Whether `fn`'s code looks `name` up by name (a global or an attribute) when it runs, so
    that a patched module attribute is what it gets."""
    return name in fn.__code__.co_names


def because(patch: str, what: str) -> str:
    return (f"library_patches.{patch} relies on {what}, which the installed library no longer does "
            f"(checked against {lp.CHECKED_AGAINST}): update the patch and docs/library_patches.md")


class Refused(Exception):
    """What the tests' hub refusal raises."""


pytestmark = pytest.mark.usefixtures("own_datasets_cache")  # LeRobot caches into the tests' folder


def make_dataset(root: Path, episodes: int = 1, frames: int = 3, offset: float = 0.0, finalize: bool = True):
    """A small LeRobot dataset with no video: `episodes` episodes of `frames` frames."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset.create("local/" + root.name, fps=10, features=FEATURES, root=root, use_videos=False)
    for e in range(episodes):
        for i in range(frames):
            v = offset + 10 * e + i
            ds.add_frame({"observation.state": np.full(3, v, np.float32),
                          "tick_commands": np.arange(6, dtype=np.float32).reshape(2, 3) + v, "task": "probe"})
        ds.save_episode()
    if finalize:
        ds.finalize()
    return ds


@pytest.fixture(scope="module")
def two_shards(tmp_path_factory):
    """Two one-episode datasets, as the Ray recorder's shards are."""
    base = tmp_path_factory.mktemp("shards")
    with lp.lerobot_embeds_images_only_when_needed():
        for k in range(2):
            make_dataset(base / f"episode_{k:06d}", offset=100 * k)
    return [base / f"episode_{k:06d}" for k in range(2)]


# --- the module itself --------------------------------------------------------------------------


def test_every_patch_is_in_the_docs_and_in_the_list():
    doc = (ROOT / "docs" / "library_patches.md").read_text()
    public = {n for n, v in vars(lp).items() if inspect.isfunction(v) and v.__module__ == lp.__name__
              and not n.startswith("_")} - {"arrow_table", "source_stamp"}
    assert public == set(lp.PATCHES)
    assert [n for n in lp.PATCHES if f"`{n}`" not in doc] == []
    assert [n for n in lp.PATCHES if "test_" + n not in "".join(globals())] == [], "a patch without its own test"


def test_a_missing_symbol_is_an_error_that_names_it_and_nothing_is_patched():
    target = types.SimpleNamespace(there=1)
    with pytest.raises(lp.LibraryPatchError, match=r"library_patches\.probe replaces .*\.gone.*docs/library_patches\.md"):
        with lp._swapped("probe", (target, "there", 2), (target, "gone", 3)):
            pass
    assert target.there == 1 and not hasattr(target, "gone")


def test_a_patch_is_undone_on_an_exception():
    target = types.SimpleNamespace(a=1, b=2)
    with pytest.raises(KeyError), lp._swapped("probe", (target, "a", 10), (target, "b", 20)):
        assert (target.a, target.b) == (10, 20)
        raise KeyError
    assert (target.a, target.b) == (1, 2)


# --- LeRobot's metadata writes ------------------------------------------------------------------


def test_lerobot_metadata_written_by(tmp_path):
    from lerobot.datasets import dataset_metadata, io_utils
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    from lerobot.utils import io_utils as utils_io

    assert params(utils_io.write_json) == ["data", "fpath"], because("lerobot_metadata_written_by", "write_json(data, fpath)")
    assert params(io_utils.write_tasks) == ["tasks", "local_dir"]
    assert io_utils.write_json is utils_io.write_json and dataset_metadata.write_tasks is io_utils.write_tasks
    for fn, name in ((io_utils.write_info, "write_json"), (io_utils.write_stats, "write_json"),
                     (LeRobotDatasetMetadata.save_episode_tasks, "write_tasks")):
        assert looks_up(fn, name), because("lerobot_metadata_written_by", f"{fn.__qualname__} calling {name} by name")

    # our atomic write of a JSON file writes what LeRobot's does
    data = {"a": [1.5, 2], "ü": {"b": None}}
    utils_io.write_json(data, tmp_path / "theirs.json")
    durability._write_json_atomic(data, tmp_path / "ours.json")
    assert (tmp_path / "ours.json").read_bytes() == (tmp_path / "theirs.json").read_bytes()

    # under the patch each file is replaced (a new inode: write-temp-then-rename), never rewritten
    meta = LeRobotDatasetMetadata.create("local/meta", fps=10, features=FEATURES, root=tmp_path / "ds", use_videos=False)
    info, tasks = tmp_path / "ds/meta/info.json", tmp_path / "ds/meta/tasks.parquet"
    with durability.atomic_lerobot_metadata():
        meta.save_episode_tasks(["first"])
        before = info.stat().st_ino, tasks.stat().st_ino
        meta.update_chunk_settings(chunks_size=500)
        meta.save_episode_tasks(["second"])
        io_utils.write_stats({"x": {"mean": np.zeros(2)}}, tmp_path / "ds")
    assert (info.stat().st_ino, tasks.stat().st_ino) != before
    assert info.stat().st_ino != before[0] and tasks.stat().st_ino != before[1]
    assert list(io_utils.load_tasks(tmp_path / "ds").index) == ["first", "second"]
    assert not list((tmp_path / "ds/meta").glob(f"*{durability.TMP_SUFFIX}"))
    assert io_utils.write_json is utils_io.write_json  # undone


def test_lerobot_metadata_written_by_is_still_needed(tmp_path):
    """LeRobot rewrites meta/info.json in place (the same inode, cut off by a kill mid-write)."""
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    meta = LeRobotDatasetMetadata.create("local/meta", fps=10, features=FEATURES, root=tmp_path / "ds", use_videos=False)
    ino = (tmp_path / "ds/meta/info.json").stat().st_ino
    meta.update_chunk_settings(chunks_size=500)
    assert (tmp_path / "ds/meta/info.json").stat().st_ino == ino, \
        "LeRobot now replaces meta/info.json instead of rewriting it: lerobot_metadata_written_by may go"


# --- LeRobot's episode save ---------------------------------------------------------------------


def test_lerobot_embeds_images_only_when_needed(tmp_path):
    import datasets
    import pyarrow.parquet as pq
    from datasets.features.features import require_storage_embed
    from lerobot.datasets import dataset_writer, io_utils
    from lerobot.datasets.dataset_writer import DatasetWriter

    assert dataset_writer.embed_images is io_utils.embed_images
    assert looks_up(DatasetWriter._save_episode_data, "embed_images"), \
        because("lerobot_embeds_images_only_when_needed", "DatasetWriter._save_episode_data calling embed_images by name")
    assert params(require_storage_embed) == ["feature"]
    assert not require_storage_embed(datasets.Array2D((2, 3), "float32")) and require_storage_embed(datasets.Image())

    plain = datasets.Dataset.from_dict({"x": [[1.0, 2.0]]})
    png = tmp_path / "a.png"
    __import__("PIL.Image").Image.new("RGB", (2, 2), (255, 0, 0)).save(png)
    images = datasets.Dataset.from_dict({"image": [str(png)]}, features=datasets.Features({"image": datasets.Image()}))
    with lp.lerobot_embeds_images_only_when_needed():
        assert dataset_writer.embed_images(plain) is plain  # no map at all
        embedded = dataset_writer.embed_images(images)
    assert embedded.with_format("arrow")[:]["image"][0]["bytes"].as_py() == png.read_bytes()
    assert dataset_writer.embed_images is io_utils.embed_images

    # an episode saved under the patch has the same rows and types as one saved without it
    make_dataset(tmp_path / "without")
    with lp.lerobot_embeds_images_only_when_needed():
        make_dataset(tmp_path / "with")
    a, b = (pq.read_table(next((tmp_path / d / "data").rglob("*.parquet"))) for d in ("without", "with"))
    assert a.replace_schema_metadata(None).equals(b.replace_schema_metadata(None))


def test_lerobot_disarm(tmp_path):
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    from lerobot.datasets.dataset_writer import DatasetWriter
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    for cls, names in ((DatasetWriter, ("_streaming_encoder", "_pq_writer", "_finalized")),
                       (LeRobotDatasetMetadata, ("_metadata_buffer", "_pq_writer", "_finalized"))):
        for name in names:
            assert looks_up(cls.__init__, name), because("lerobot_disarm", f"{cls.__name__}.{name}")
    for fn, name in ((DatasetWriter.finalize, "_finalized"), (LeRobotDatasetMetadata.finalize, "_finalized"),
                     (LeRobotDataset.finalize, "_is_finalized"),
                     (LeRobotDatasetMetadata._flush_metadata_buffer, "_metadata_buffer")):
        assert looks_up(fn, name), because("lerobot_disarm", f"{fn.__qualname__} reading {name}")

    # LeRobot buffers a saved episode's row of the episode table; finalizing (or the garbage
    # collector) writes it: the commit. Disarmed, the dataset writes nothing more.
    kept = make_dataset(tmp_path / "kept", finalize=False)
    assert kept.meta._metadata_buffer and not list((tmp_path / "kept" / durability.EPISODES_DIR).rglob("*.parquet"))
    kept.finalize()
    assert list((tmp_path / "kept" / durability.EPISODES_DIR).rglob("*.parquet"))

    spent = make_dataset(tmp_path / "spent", finalize=False)
    lp.lerobot_disarm(spent)
    assert spent.writer._pq_writer is None and spent.meta._pq_writer is None and not spent.meta._metadata_buffer
    spent.finalize()
    del spent
    gc.collect()
    assert not list((tmp_path / "spent" / durability.EPISODES_DIR).rglob("*.parquet"))


def test_lerobot_dropped_video_frames():
    from lerobot.datasets.video_utils import StreamingVideoEncoder

    for fn in (StreamingVideoEncoder.__init__, StreamingVideoEncoder.start_episode, StreamingVideoEncoder.feed_frame):
        assert looks_up(fn, "_dropped_frames"), because("lerobot_dropped_video_frames", f"{fn.__qualname__}")
    enc = StreamingVideoEncoder(fps=10)
    assert enc._dropped_frames == {}
    ds = types.SimpleNamespace(writer=types.SimpleNamespace(_streaming_encoder=enc))
    assert lp.lerobot_dropped_video_frames(ds) == 0
    enc._dropped_frames.update({"observation.images.endoscope": 2, "observation.images.overview": 1})
    assert lp.lerobot_dropped_video_frames(ds) == 3
    assert lp.lerobot_dropped_video_frames(types.SimpleNamespace(writer=None)) == 0


# --- LeRobot's reads ----------------------------------------------------------------------------


def test_lerobot_hub_refused(tmp_path):
    from lerobot.datasets import dataset_metadata, lerobot_dataset
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    # every name of huggingface_hub that these modules hold: a new one may be a new way to the hub
    hub = {m.__name__.rsplit(".", 1)[1]: sorted(n for n, v in vars(m).items()
                                                 if (getattr(v, "__module__", "") or "").startswith("huggingface_hub"))
           for m in (dataset_metadata, lerobot_dataset)}
    assert hub == {"dataset_metadata": ["WeakFileLock", "snapshot_download", "sync_bucket"],
                   "lerobot_dataset": ["HfApi", "RevisionNotFoundError", "snapshot_download"]}, \
        because("lerobot_hub_refused", "snapshot_download and get_safe_version being LeRobot's only ways to the hub")
    for fn, name in ((LeRobotDatasetMetadata.__init__, "get_safe_version"),
                     (LeRobotDatasetMetadata._pull_from_repo, "snapshot_download"),
                     (LeRobotDataset.__init__, "get_safe_version"), (LeRobotDataset._download, "snapshot_download")):
        assert looks_up(fn, name), because("lerobot_hub_refused", f"{fn.__qualname__} calling {name} by name")

    # no metadata on disk, and metadata but no data: both would be looked up on the hub
    (tmp_path / "empty").mkdir()
    LeRobotDatasetMetadata.create("local/x", fps=10, features=FEATURES, root=tmp_path / "meta_only", use_videos=False)
    with lp.lerobot_hub_refused(Refused):
        with pytest.raises(Refused):
            LeRobotDatasetMetadata("local/x", root=tmp_path / "empty")
        with pytest.raises(Refused):
            LeRobotDataset("local/x", root=tmp_path / "meta_only")
    assert lerobot_dataset.snapshot_download.__module__.startswith("huggingface_hub")

    # the recorder's own: a RecordingError that says what to run
    with durability.offline(tmp_path / "empty"), pytest.raises(durability.RecordingError, match="roboscope recover"):
        LeRobotDatasetMetadata("local/x", root=tmp_path / "empty")


def test_lerobot_episodes_loaded_by(tmp_path):
    from lerobot.datasets import dataset_metadata, io_utils
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    assert dataset_metadata.load_episodes is io_utils.load_episodes and params(io_utils.load_episodes) == ["local_dir"]
    for fn in (LeRobotDatasetMetadata._load_metadata, LeRobotDatasetMetadata.get_data_file_path):
        assert looks_up(fn, "load_episodes"), because("lerobot_episodes_loaded_by", f"{fn.__qualname__} calling load_episodes")

    root = tmp_path / "ds"
    make_dataset(root, episodes=2)
    theirs = io_utils.load_episodes(root)
    assert theirs.cache_files, "LeRobot's own loader caches the episode table (the reason for the patch)"
    with durability.episodes_in_memory():
        ours = LeRobotDatasetMetadata("local/x", root=root).episodes
    assert ours.cache_files == []  # in memory: nothing cached
    assert ours.column_names == theirs.column_names and ours.to_list() == theirs.to_list()
    assert dataset_metadata.load_episodes is io_utils.load_episodes


def test_datasets_cache_in(tmp_path):
    import datasets
    import pyarrow as pa
    import pyarrow.parquet as pq
    from lerobot.datasets.io_utils import load_nested_dataset

    (tmp_path / "data/chunk-000").mkdir(parents=True)
    pq.write_table(pa.table({"episode_index": [0, 0], "x": [1.0, 2.0]}), tmp_path / "data/chunk-000/file-000.parquet")
    before = datasets.config.HF_DATASETS_CACHE
    with lp.datasets_cache_in(tmp_path / "cache"):
        ds = load_nested_dataset(tmp_path / "data")
    assert datasets.config.HF_DATASETS_CACHE == before
    assert ds["x"] == [1.0, 2.0]
    assert ds.cache_files and all(Path(f["filename"]).is_relative_to(tmp_path / "cache") for f in ds.cache_files), \
        because("datasets_cache_in", "Dataset.from_parquet caching under datasets.config.HF_DATASETS_CACHE")


# --- LeRobot's aggregate_datasets ---------------------------------------------------------------


def aggregate(shards: list[Path], into: Path, *patches):
    from lerobot.datasets.aggregate import aggregate_datasets

    with contextlib.ExitStack() as stack:
        for p in (durability.episodes_in_memory(), durability.offline(into), *patches):
            stack.enter_context(p)
        aggregate_datasets(repo_ids=[durability.default_repo_id(s) for s in shards], aggr_repo_id="local/merged",
                           roots=shards, aggr_root=into, concatenate_videos=False, concatenate_data=False)


def shard_schema(shards):
    import pyarrow.parquet as pq

    return pq.read_schema(next(iter(sorted((shards[0] / "data").rglob("*.parquet")))))


def test_lerobot_aggregate_writes_data_with_schema(two_shards, tmp_path):
    import pyarrow.parquet as pq
    from lerobot.datasets import aggregate as agg
    from lerobot.datasets import io_utils

    assert agg.to_parquet_one_row_group_per_episode is io_utils.to_parquet_one_row_group_per_episode
    assert params(io_utils.to_parquet_one_row_group_per_episode) == ["df", "path"]
    assert params(io_utils.write_table_one_row_group_per_episode) == ["table", "path"]
    assert looks_up(agg.append_or_create_parquet_file, "to_parquet_one_row_group_per_episode"), \
        because("lerobot_aggregate_writes_data_with_schema", "append_or_create_parquet_file calling it by name")

    aggregate(two_shards, tmp_path / "merged", lp.lerobot_aggregate_without_progress_bars(),
              lp.lerobot_aggregate_writes_data_with_schema(shard_schema(two_shards)))
    files = sorted((tmp_path / "merged/data").rglob("*.parquet"))
    assert len(files) == 2  # one per shard (concatenate_data=False), one row group per episode
    for f, shard in zip(files, two_shards, strict=True):
        got, want = pq.read_table(f), pq.read_table(next((shard / "data").rglob("*.parquet")))
        assert got.schema.field("tick_commands").type == want.schema.field("tick_commands").type
        assert got["tick_commands"].to_pylist() == want["tick_commands"].to_pylist()
        assert pq.ParquetFile(f).num_row_groups == 1
    assert agg.to_parquet_one_row_group_per_episode is io_utils.to_parquet_one_row_group_per_episode


def test_lerobot_aggregate_writes_data_with_schema_is_still_needed(two_shards, tmp_path):
    """LeRobot's merge loses the Array2D columns on its own."""
    try:
        aggregate(two_shards, tmp_path / "merged", lp.lerobot_aggregate_without_progress_bars())
    except Exception as e:  # noqa: BLE001 - what pyarrow raises for it
        assert "numpy.dtype" in str(e), e
    else:
        pytest.fail("LeRobot's aggregate_datasets now writes Array2D columns itself: "
                    "lerobot_aggregate_writes_data_with_schema may go")


def test_lerobot_aggregate_without_progress_bars(two_shards, tmp_path, capsys):
    import tqdm
    from lerobot.datasets import aggregate as agg

    assert agg.tqdm is tqdm, because("lerobot_aggregate_without_progress_bars", "aggregate calling tqdm.tqdm through the module")
    assert looks_up(agg.aggregate_datasets, "tqdm") and looks_up(agg.validate_all_metadata, "tqdm")
    original = tqdm.tqdm
    schema = shard_schema(two_shards)

    aggregate(two_shards, tmp_path / "loud", lp.lerobot_aggregate_writes_data_with_schema(schema))
    assert "Copy data and videos" in capsys.readouterr().err, \
        "LeRobot's aggregate_datasets shows no progress bar any more: lerobot_aggregate_without_progress_bars may go"

    with lp.lerobot_aggregate_without_progress_bars():
        assert tqdm.tqdm is original  # tqdm itself is left alone
        bar = agg.tqdm.tqdm(range(3), desc="probe")
        assert bar.disable and isinstance(bar, original) and list(bar) == [0, 1, 2]
    aggregate(two_shards, tmp_path / "quiet", lp.lerobot_aggregate_without_progress_bars(),
              lp.lerobot_aggregate_writes_data_with_schema(schema))
    err = capsys.readouterr().err
    assert "Copy data and videos" not in err and "Validate all meta data" not in err
    assert agg.tqdm is tqdm


def test_the_ray_merge_keeps_every_column_and_line(two_shards, tmp_path):
    """The merge of the Ray recorder (`distributed.record.merge_shards`), which applies both."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from roboscope_gym.distributed.record import merge_shards

    for k, shard in enumerate(two_shards):
        durability.write_episode_line(shard, 0, f'{{"episode_index": 0, "seed": {k}}}')
    merge_shards(two_shards, tmp_path / "merged", "local/merged", tmp_path / "staging")
    root = tmp_path / "merged"
    assert [i["seed"] for i in durability.read_episode_info(root)] == [0, 1]
    assert [i["episode_index"] for i in durability.read_episode_info(root)] == [0, 1]
    got = pa.concat_tables(pq.read_table(f) for f in sorted((root / "data").rglob("*.parquet")))
    want = pa.concat_tables(pq.read_table(next((s / "data").rglob("*.parquet"))) for s in two_shards)
    assert got["tick_commands"].to_pylist() == want["tick_commands"].to_pylist()
    assert got["episode_index"].to_pylist() == [0, 0, 0, 1, 1, 1]
    assert durability.recover(root)["episodes"] == 2  # LeRobot's loader reads it back


# --- numba's disk cache -------------------------------------------------------------------------


def _fresh(tmp_path: Path, name: str):
    """Import the probe module `name` from `tmp_path` afresh (new dispatchers, the same cache files)."""
    for m in ("probe_callee", name):
        sys.modules.pop(m, None)
    importlib.invalidate_caches()
    return importlib.import_module(name)


def test_numba_cache_depends_on(tmp_path, monkeypatch):
    from numba.core.caching import IndexDataCacheFile

    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(sys, "dont_write_bytecode", True)
    callee, caller = tmp_path / "probe_callee.py", tmp_path / "probe_caller.py"
    callee.write_text("from numba import njit\n\n@njit(cache=True)\ndef g(x):\n    return x + 1\n")
    caller.write_text(textwrap.dedent("""\
        from numba import njit
        import probe_callee

        @njit(cache=True)
        def f(x):
            return probe_callee.g(x)
        """))

    mod = _fresh(tmp_path, "probe_caller")
    cache = mod.f._cache
    assert cache._cache_file._source_stamp == cache._impl.locator.get_source_stamp(), \
        because("numba_cache_depends_on", "Dispatcher._cache._cache_file._source_stamp being the function's stamp")
    assert looks_up(IndexDataCacheFile._load_index, "_source_stamp") and looks_up(IndexDataCacheFile._save_index, "_source_stamp")
    assert mod.f(1) == 2  # compiled, and cached on disk

    callee.write_text("from numba import njit\n\n@njit(cache=True)\ndef g(x):\n    return x + 100\n")
    os.utime(callee, (callee.stat().st_mtime + 5,) * 2)
    stale = _fresh(tmp_path, "probe_caller")
    assert stale.f(1) == 2, "numba now notices a change in a called function's file: numba_cache_depends_on may go"

    fresh = _fresh(tmp_path, "probe_caller")
    lp.numba_cache_depends_on([fresh.f], [caller, callee])
    assert fresh.f._cache._cache_file._source_stamp == lp.source_stamp([caller, callee])
    assert fresh.f(1) == 101  # recompiled: the stamp on disk was the caller file's own

    again = _fresh(tmp_path, "probe_caller")
    lp.numba_cache_depends_on([again.f], [caller, callee])
    assert again.f(1) == 101 and again.f.stats.cache_hits, "the stamped cache is used while nothing changes"

    lp.numba_cache_depends_on([again.f], [tmp_path / "missing.py"])  # a file that is not there: numba's stamp stays
    assert again.f._cache._cache_file._source_stamp == lp.source_stamp([caller, callee])


def test_numba_cache_holds(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(sys, "dont_write_bytecode", True)
    (tmp_path / "probe_held.py").write_text("from numba import njit\n\n@njit(cache=True)\ndef h(x):\n    return x * 2\n")
    mod = _fresh(tmp_path, "probe_held")
    assert lp.numba_cache_holds(mod.h) is False  # never compiled: nothing on disk
    assert mod.h(2) == 4
    assert lp.numba_cache_holds(_fresh(tmp_path, "probe_held").h) is True  # a new dispatcher sees the disk's
    (tmp_path / "probe_held.py").write_text("from numba import njit\n\n@njit(cache=True)\ndef h(x):\n    return x * 3\n")
    os.utime(tmp_path / "probe_held.py", (time.time() + 5,) * 2)
    assert lp.numba_cache_holds(_fresh(tmp_path, "probe_held").h) is False  # stale against the new source
    with pytest.raises(lp.LibraryPatchError, match="numba_cache_holds"):
        lp.numba_cache_holds(lambda x: x)  # not a cached dispatcher: what another numba would look like


def test_the_guards_kernels_depend_on_every_rule_file():
    from pathlib import Path

    from roboscope_gym import kernels
    from roboscope_gym.safety import base, measured, program
    from roboscope_gym.safety import rules as rules_pkg
    from roboscope_gym.safety.rules import joint_limit

    # every rule file on disk (not the list program.py imports, so a rule added there and forgotten in
    # the stamp fails here)
    rules = sorted(str(p) for p in Path(rules_pkg.__file__).parent.glob("*.py") if p.name != "__init__.py")
    assert len(rules) >= 9
    stamp = lp.source_stamp([program.__file__, base.__file__, kernels.__file__, *rules])
    for fn in (program.clip_pass, program.check_pass, program.accept_pass, program.metrics):
        assert fn._cache._cache_file._source_stamp == stamp
    assert measured.measured_pass._cache._cache_file._source_stamp == lp.source_stamp(
        [measured.__file__, base.__file__, kernels.__file__, joint_limit.__file__])


# --- gymnasium's SyncVectorEnv (envs/vector.py subclasses it) -----------------------------------


def test_gymnasium_sync_vector_env_internals_the_batched_env_uses():
    """`envs.vector._RecordingSyncVectorEnv` overrides `_add_info` (to record each env's info) and
    `_make_batch` sets `_observations` (to step into shared memory): both private to gymnasium."""
    import gymnasium as gym
    from gymnasium.vector import SyncVectorEnv
    from gymnasium.vector.vector_env import VectorEnv

    assert params(VectorEnv._add_info) == ["self", "vector_infos", "env_info", "env_num"]
    for fn in (SyncVectorEnv.reset, SyncVectorEnv.step):
        assert looks_up(fn, "_add_info") and looks_up(fn, "_observations"), \
            f"gymnasium's {fn.__qualname__} no longer uses _add_info / _observations: update envs/vector.py"
    envs = SyncVectorEnv([lambda: gym.make("CartPole-v1")] * 2, copy=False)
    buffer = np.zeros((2, 4), np.float32)
    envs._observations = buffer
    obs, _ = envs.reset(seed=0)
    assert obs is buffer and buffer.any(), "gymnasium's SyncVectorEnv no longer resets into _observations"
    before = buffer.copy()
    obs, *_ = envs.step(np.array([0, 1]))
    assert obs is buffer and not np.array_equal(buffer, before), "gymnasium's SyncVectorEnv no longer steps into _observations"
    envs.close()
