"""Every place where roboscope-gym reaches into another library's internals, one function each.

A patch here swaps a symbol of LeRobot, `datasets`, tqdm or numba for the duration of a ``with``
(or, for numba's cache stamp and LeRobot's writer state, sets or reads a private attribute),
because no public API of that library does the job. Each is applied explicitly by the code that
needs it; nothing is patched on import. Each docstring says what is patched, why, what public API
would replace it, and the versions it was checked against (`CHECKED_AGAINST`).
tests/test_library_patches.py checks, for each, that the symbol is still there with the signature
and the behaviour the patch relies on, and that the patch has its effect: a release that changes
one fails there, naming the patch, instead of quietly in a recording. docs/library_patches.md
lists them.

A symbol missing when a patch is applied is a `LibraryPatchError` that names it (never a silent
no-op), except numba's cache stamp: without it the cache is only as strict as numba's own.

This module imports nothing of roboscope-gym, and the libraries only inside its functions, so any
layer may use it.
"""

from __future__ import annotations

import contextlib
import hashlib
import types
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

#: the library versions every patch here was read against and tested with
CHECKED_AGAINST = {"lerobot": "0.6.1", "datasets": "4.8.5", "tqdm": "4.70.2", "numba": "0.68.1"}


class LibraryPatchError(RuntimeError):
    """A library no longer has the symbol a patch replaces: a version this code was not checked with."""


def _checked() -> str:
    return ", ".join(f"{k} {v}" for k, v in CHECKED_AGAINST.items())


@contextlib.contextmanager
def _swapped(patch: str, *changes: tuple[object, str, object]) -> Iterator[None]:
    """Set each ``(module, name, value)`` for the duration (restored in reverse order, also on an
    exception); a LibraryPatchError, before anything is set, if a name is not there."""
    missing = [f"{getattr(obj, '__name__', type(obj).__name__)}.{name}" for obj, name, _ in changes
               if not hasattr(obj, name)]
    if missing:
        raise LibraryPatchError(
            f"roboscope_gym.library_patches.{patch} replaces {', '.join(missing)}, which this version of the library "
            f"no longer has (checked against {_checked()}). Install a version in pyproject.toml's range, or update "
            "the patch (docs/library_patches.md says what it does and why)")
    old = [(obj, name, getattr(obj, name)) for obj, name, _ in changes]
    try:
        for obj, name, value in changes:
            setattr(obj, name, value)
        yield
    finally:
        for obj, name, value in reversed(old):
            setattr(obj, name, value)


# --- LeRobot's writes ---------------------------------------------------------------------------


@contextlib.contextmanager
def lerobot_metadata_written_by(write_json: Callable[[Any, Path], None],
                                write_tasks: Callable[[Any, Path], None]) -> Iterator[None]:
    """While active, LeRobot writes ``meta/info.json`` and ``meta/stats.json`` with
    ``write_json(data, path)`` and ``meta/tasks.parquet`` with ``write_tasks(tasks, root)``.

    Patches ``lerobot.datasets.io_utils.write_json`` (its `write_info` and `write_stats` look it
    up there at each call) and ``write_tasks`` in ``lerobot.datasets.io_utils`` and in
    ``lerobot.datasets.dataset_metadata`` (which imports it by name).
    Why: LeRobot rewrites these files in place; a kill mid-write left a cut-off ``info.json``,
    which holds the dataset's features and cannot be rebuilt. The recorder passes
    write-temp-fsync-rename versions (`dataset.durability.atomic_lerobot_metadata`).
    Would be replaced by: LeRobot writing its metadata atomically, or a hook for its writes.
    Checked against LeRobot 0.6.1."""
    # deferred: LeRobot's import takes ~9 s; `roboscope --help`, which imports this module, needs none of it
    from lerobot.datasets import dataset_metadata, io_utils

    with _swapped("lerobot_metadata_written_by", (io_utils, "write_json", write_json),
                  (io_utils, "write_tasks", write_tasks), (dataset_metadata, "write_tasks", write_tasks)):
        yield


@contextlib.contextmanager
def lerobot_embeds_images_only_when_needed() -> Iterator[None]:
    """While active, LeRobot's episode save runs its `embed_images` only on a table that has a
    column whose values are stored as files (images, audio); any other table is passed on as it is.

    Patches ``lerobot.datasets.dataset_writer.embed_images`` (`DatasetWriter._save_episode_data`
    looks it up there).
    Why: `embed_images` is a row-by-row ``datasets.map`` of `embed_table_storage`, which passes
    every column that does not `require_storage_embed` through unchanged; the recordings have no
    such column (their images are videos, outside the table), and the map over their ~50 columns
    cost about 0.1 s a frame, most of a state-only recording's time. The files written are the
    same (only the `datasets` fingerprint in the schema's metadata differs).
    Would be replaced by: LeRobot skipping the map where nothing needs embedding.
    Checked against LeRobot 0.6.1, datasets 4.8.5."""
    # deferred: LeRobot (~9 s), as in lerobot_metadata_written_by
    from datasets.features.features import require_storage_embed
    from lerobot.datasets import dataset_writer, io_utils

    def embed_images(dataset):
        if any(require_storage_embed(f) for f in dataset.features.values()):
            return io_utils.embed_images(dataset)
        return dataset

    with _swapped("lerobot_embeds_images_only_when_needed", (dataset_writer, "embed_images", embed_images)):
        yield


def lerobot_disarm(ds) -> None:
    """Make a `LeRobotDataset` whose save failed write nothing more: cancel its streaming video
    encoder and close it, drop its buffered episode metadata, close its parquet writers and mark
    the writer, the metadata and the dataset finalized, so that the finalizers they run when
    garbage-collected do not write the interrupted episode's table after `recover` has run.

    Sets private attributes: ``DatasetWriter._streaming_encoder`` (read), ``._pq_writer`` and
    ``._finalized``; ``LeRobotDatasetMetadata._metadata_buffer`` (cleared), ``._pq_writer`` and
    ``._finalized``; ``LeRobotDataset._is_finalized``.
    Why: LeRobot's public `finalize` is the only way to stop its writers, and it flushes the
    buffered metadata first: it would commit the episode whose save failed.
    Would be replaced by: a public "abort" of LeRobot's writer.
    Checked against LeRobot 0.6.1."""
    writer, meta = getattr(ds, "writer", None), ds.meta
    enc = getattr(writer, "_streaming_encoder", None)
    if enc is not None:
        with contextlib.suppress(Exception):
            enc.cancel_episode()
        with contextlib.suppress(Exception):
            enc.close()
    with contextlib.suppress(Exception):
        meta._metadata_buffer.clear()
    for owner in (writer, meta):
        pq_writer = getattr(owner, "_pq_writer", None)
        if owner is not None and pq_writer is not None:
            with contextlib.suppress(Exception):
                pq_writer.close()
            owner._pq_writer = None
    for owner in (writer, meta):
        if owner is not None:
            owner._finalized = True
    ds._is_finalized = True


def lerobot_dropped_video_frames(ds) -> int:
    """How many frames LeRobot's streaming video encoder of `ds` dropped in the episode being
    recorded (its queue was full); 0 without one.

    Reads ``StreamingVideoEncoder._dropped_frames`` (a dict per camera, cleared by
    `start_episode`) through ``ds.writer._streaming_encoder``.
    Why: LeRobot only logs the count; the recorder stores it with the episode.
    Would be replaced by: a public count on LeRobot's encoder.
    Checked against LeRobot 0.6.1."""
    enc = getattr(ds.writer, "_streaming_encoder", None)
    return int(sum(getattr(enc, "_dropped_frames", {}).values())) if enc is not None else 0


# --- LeRobot's reads ----------------------------------------------------------------------------


@contextlib.contextmanager
def lerobot_hub_refused(error: Callable[[], BaseException]) -> Iterator[None]:
    """While active, where LeRobot would go to the Hugging Face hub (a file it expects is not on
    disk) it raises ``error()`` instead of downloading or, offline, failing with a traceback.

    Patches `snapshot_download` and `get_safe_version` in ``lerobot.datasets.lerobot_dataset``
    and ``lerobot.datasets.dataset_metadata`` (both import them by name): every way to the hub of
    `LeRobotDataset` and `LeRobotDatasetMetadata` for a dataset given a `root`.
    Why: a recording that a kill left unfinished is not complete on disk, and LeRobot's loader
    then looks it up online; roboscope says to run `roboscope recover` instead
    (`dataset.durability.offline`).
    Would be replaced by: an "offline" or ``local_files_only`` argument of LeRobot's dataset
    classes (``HF_HUB_OFFLINE`` is read once, when `huggingface_hub` is imported, and holds for
    the whole process).
    Checked against LeRobot 0.6.1, huggingface_hub 1.x."""
    # deferred: LeRobot (~9 s), as in lerobot_metadata_written_by
    from lerobot.datasets import dataset_metadata, lerobot_dataset

    def refuse(*args, **kwargs):
        raise error()

    with _swapped("lerobot_hub_refused", *((mod, name, refuse) for mod in (lerobot_dataset, dataset_metadata)
                                           for name in ("snapshot_download", "get_safe_version"))):
        yield


@contextlib.contextmanager
def lerobot_episodes_loaded_by(load: Callable[[Path], Any]) -> Iterator[None]:
    """While active, LeRobot's dataset metadata reads its episode table with ``load(root)``
    (which returns what LeRobot's `load_episodes` does: a `datasets.Dataset` of the table's
    columns but its ``stats/*`` ones).

    Patches ``lerobot.datasets.dataset_metadata.load_episodes`` (looked up there by
    `LeRobotDatasetMetadata._load_metadata` and its path getters).
    Why: LeRobot's `load_episodes` goes through ``datasets.Dataset.from_parquet``, which caches
    the table under the Hugging Face cache once per state of the dataset: the recorder reopens
    the dataset after every episode, and that cache grew as the square of the episode count. The
    recorder passes a pyarrow read into memory (`dataset.durability.episodes_in_memory`).
    Would be replaced by: a ``cache_dir`` or ``keep_in_memory`` argument of LeRobot's metadata.
    Checked against LeRobot 0.6.1, datasets 4.8.5."""
    # deferred: LeRobot (~9 s), as in lerobot_metadata_written_by
    from lerobot.datasets import dataset_metadata

    with _swapped("lerobot_episodes_loaded_by", (dataset_metadata, "load_episodes", load)):
        yield


@contextlib.contextmanager
def datasets_cache_in(folder: Path) -> Iterator[None]:
    """While active, the `datasets` library caches the files it loads (LeRobot's loader goes
    through ``Dataset.from_parquet``) under `folder` instead of the Hugging Face cache.

    Patches ``datasets.config.HF_DATASETS_CACHE`` (read by each dataset builder when it is made).
    Why: `datasets` caches every parquet file set it loads, once per state of the dataset, and
    never removes them; `recover` reads into a temporary folder that it removes
    (`dataset.durability.scratch_datasets_cache`).
    Would be replaced by: a ``cache_dir`` argument of LeRobot's `LeRobotDataset` (the
    ``HF_DATASETS_CACHE`` environment variable is read once, when `datasets` is imported).
    Checked against datasets 4.8.5."""
    import datasets  # deferred: datasets (~2 s), which `roboscope --help` (it imports this module) does not need

    with _swapped("datasets_cache_in", (datasets.config, "HF_DATASETS_CACHE", Path(folder))):
        yield


# --- LeRobot's aggregate_datasets ---------------------------------------------------------------


@contextlib.contextmanager
def lerobot_aggregate_without_progress_bars() -> Iterator[None]:
    """While active, LeRobot's `aggregate_datasets` shows no tqdm progress bars (the command that
    merges shows its own).

    Patches ``lerobot.datasets.aggregate.tqdm`` (the `tqdm` module, whose ``tqdm.tqdm`` it calls)
    with a copy of that module whose `tqdm` class is disabled; tqdm itself is left alone.
    Why: neither LeRobot's `aggregate_datasets` nor tqdm has a switch for it at run time
    (tqdm's ``TQDM_DISABLE`` environment variable is read once, when tqdm is imported).
    Would be replaced by: a progress-bar argument of `aggregate_datasets`.
    Checked against LeRobot 0.6.1, tqdm 4.70.2."""
    # deferred: tqdm (~40 ms) and LeRobot (~9 s), which `roboscope --help` (it imports this module) does not need
    import tqdm as tqdm_module
    from lerobot.datasets import aggregate

    class QuietTqdm(tqdm_module.tqdm):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **{**kwargs, "disable": True})

    quiet = types.SimpleNamespace(**{**vars(tqdm_module), "tqdm": QuietTqdm})
    with _swapped("lerobot_aggregate_without_progress_bars", (aggregate, "tqdm", quiet)):
        yield


def arrow_table(df, schema):
    """`df` (a data file read back by pandas with the `datasets` library loaded: its 2-D features
    as `datasets`' Array2D extension columns) as an Arrow table of `schema`, extension types and
    metadata included."""
    import pyarrow as pa  # deferred: pyarrow (~40 ms), which `roboscope --help` (it imports this module) does not need

    arrays = []
    for f in schema:
        col = df[f.name]
        if isinstance(f.type, pa.ExtensionType):
            storage = pa.array([np.asarray(x).tolist() for x in col], type=f.type.storage_type)
            arrays.append(pa.ExtensionArray.from_storage(f.type, storage))
        else:
            arrays.append(pa.array(col, type=f.type, from_pandas=True))
    return pa.Table.from_arrays(arrays, schema=schema)


@contextlib.contextmanager
def lerobot_aggregate_writes_data_with_schema(schema) -> Iterator[None]:
    """While active, LeRobot's `aggregate_datasets` writes each data file as an Arrow table of
    `schema` (the source data files' own schema; `arrow_table`), one row group per episode by
    LeRobot's own `write_table_one_row_group_per_episode`, as before.

    Patches ``lerobot.datasets.aggregate.to_parquet_one_row_group_per_episode`` (imported there by
    name; `append_or_create_parquet_file` calls it for the data files).
    Why: `aggregate_datasets` reads each data file with pandas and writes it back with
    ``pa.Table.from_pandas``, which fails on the Array2D columns the recordings have
    (``tick_commands``, the safety and assessment features: "Did not pass numpy.dtype object").
    Would be replaced by: LeRobot writing back with the source file's schema.
    Checked against LeRobot 0.6.1, datasets 4.8.5."""
    # deferred: LeRobot (~9 s), as in lerobot_metadata_written_by
    from lerobot.datasets import aggregate
    from lerobot.datasets.io_utils import write_table_one_row_group_per_episode

    def write(df, path):
        write_table_one_row_group_per_episode(arrow_table(df, schema), path)

    with _swapped("lerobot_aggregate_writes_data_with_schema",
                  (aggregate, "to_parquet_one_row_group_per_episode", write)):
        yield


# --- numba's disk cache -------------------------------------------------------------------------


def source_stamp(files: Iterable[str | Path]) -> bytes | None:
    """A digest of the contents of `files`, taken in the order of their paths (None if one cannot be read)."""
    h = hashlib.sha256()
    try:
        for f in sorted(str(p) for p in files):  # in a set order, whatever order the caller lists them in
            data = Path(f).read_bytes()
            h.update(len(data).to_bytes(8, "little"))
            h.update(data)
    except OSError:
        return None
    return h.digest()


def numba_cache_depends_on(functions: Iterable[Any], files: Iterable[str | Path]) -> None:
    """Make the disk cache of each of `functions` (``@njit(cache=True)``) stale whenever any of
    `files` changes, not only their own file.

    Sets ``Dispatcher._cache._cache_file._source_stamp`` (`numba.core.caching.IndexDataCacheFile`:
    the stamp written into the cache's index and compared with the index found on disk) to a
    digest of the files' contents (`source_stamp`), where numba puts one of the function's own
    file (numba 0.68: its contents; older: its date and size).
    Why: numba's cache does not see a change in a file whose kernels a cached function calls (a
    documented limitation), so an edited safety rule would leave the guard's compiled pass stale.
    Where the attribute is not there (another numba), numba's own stamp stays: then touch the
    caller's file after editing one of `files`.
    Would be replaced by: numba tracking a cached function's dependencies.
    Checked against numba 0.68.1."""
    stamp = source_stamp(files)
    if stamp is None:
        return
    for fn in functions:
        with contextlib.suppress(AttributeError):
            fn._cache._cache_file._source_stamp = stamp


def numba_cache_holds(function: Any) -> bool:
    """Whether numba's disk cache holds a compiled version of `function` (``@njit(cache=True)``) for
    its source as it is now: its cache index lists at least one signature.

    Reads ``Dispatcher._cache._cache_file._load_index()`` (`numba.core.caching.IndexDataCacheFile`:
    the index of the compiled signatures, empty when there is none on disk or when its source stamp
    is not the function's, including the stamp `numba_cache_depends_on` sets). Changes nothing.
    Why: `recording.warmup` compiles the control kernels in a child process on a fresh install
    only; numba has no public way to ask whether a cached version exists short of compiling one.
    Would be replaced by: a public query of numba's cache.
    Checked against numba 0.68.1. A LibraryPatchError where numba lacks it."""
    try:
        load = function._cache._cache_file._load_index
    except AttributeError:
        raise LibraryPatchError(
            "roboscope_gym.library_patches.numba_cache_holds reads Dispatcher._cache._cache_file._load_index, which "
            f"this numba no longer has (checked against {_checked()}). Install a version in pyproject.toml's range, "
            "or update it (docs/library_patches.md says what it does and why)") from None
    return bool(load())


#: the context managers and functions above, by name (docs/library_patches.md lists each)
PATCHES = (
    "lerobot_metadata_written_by", "lerobot_embeds_images_only_when_needed", "lerobot_disarm",
    "lerobot_dropped_video_frames", "lerobot_hub_refused", "lerobot_episodes_loaded_by", "datasets_cache_in",
    "lerobot_aggregate_without_progress_bars", "lerobot_aggregate_writes_data_with_schema", "numba_cache_depends_on",
    "numba_cache_holds",
)
