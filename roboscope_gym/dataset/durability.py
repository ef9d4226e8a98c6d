"""How a recording survives being interrupted: the order of a save's writes, atomic metadata,
`recover`, and reading a dataset without side effects (no hub, no growing cache). It also holds
the few names the rest of the recorder builds on (`RecordingError`, `require_dataset`, the
metadata file and its reader; `dataset` re-exports them), so that it imports nothing of it.

**What is guaranteed** (each case is a test in tests/dataset/test_recording_kill.py):

- An episode saved stays saved, with its line in ``meta/roboscope_episodes.jsonl`` (its seed:
  it replays), whatever comes after; an episode interrupted while it is recorded is dropped.
- Ctrl-C while an episode is being saved: the save finishes first (the episode is kept), then the
  recording stops. A second Ctrl-C, or an exception (a full disk, a folder that turned
  read-only), stops the save at once: the recorder stops LeRobot's writer from writing more
  (`library_patches.lerobot_disarm`) and runs `recover` itself. The folder then loads as it is,
  with the episodes saved before; the interrupted one is dropped, unless LeRobot had written its
  episode table's rows (then closing that table completes it). A full disk is an error that says
  so, not a traceback.
- `kill -9` (or a crash of the interpreter) at any point of the save: the folder may hold a
  half-saved episode, which LeRobot's loader fails on, until `recover` runs (`roboscope recover
  --root ...`; `--resume` runs it first; our own readers refuse such a folder and say to run it).
  `recover` moves that episode's files aside and leaves every episode saved before loadable with
  LeRobot's own loader, its video decoding, its line in place. The writes are fsync'd in the
  commit's order, so a power cut should be the same as a kill (no test cuts the power).
- `recover` deletes nothing (tests/dataset/test_recover_damaged.py): what no saved episode uses
  is moved (renamed) into ``quarantine/<UTC time>/`` of the dataset, with a ``manifest.json``
  giving each file's place, size, SHA-256 and why, and the previous version of each metadata
  file it rewrites is kept there too. Where no episode table is left (``meta/episodes/``
  deleted), the tables are rebuilt from the data files (`_rebuild_tables`). Metadata that leads
  outside the dataset (``data_path``, ``video_path``, a link), that names one file for every
  episode, or that does not match the files in a way an interrupted save cannot leave, is an
  error, and nothing is changed.
- A file of a saved episode that is missing or damaged later (not something a kill does) is not
  repaired: `recover` names it and changes nothing. `recover` never goes online.

**The save** (`DemoWriter.save`) of episode k, a fresh LeRobot writer per episode (so every
episode has its own data, video and episode-table files; LeRobot's other writes in brackets):

1. our line for episode k in ``meta/roboscope_episodes.jsonl`` (the file rewritten with the lines
   of episodes 0..k-1 and this one: write-temp, fsync, rename);
2. LeRobot's ``save_episode``: [``meta/tasks.parquet`` if the task is new], the episode's data
   file ``data/chunk-*/file-*.parquet`` (no footer yet), its video moved from LeRobot's ``tmp*``
   folder into ``videos/<camera>/chunk-*/file-*.mp4``, [``meta/info.json`` with the video's
   encoding, episode 0 only], ``meta/info.json`` counting k + 1 episodes, ``meta/stats.json``
   with them; the JSON and tasks files by write-temp-then-rename here, fsync'd
   (`atomic_lerobot_metadata`), where LeRobot rewrites them in place;
3. the data file's footer, then fsync of the data and video files;
4. LeRobot's episode table for episode k, ``meta/episodes/chunk-*/file-*.parquet``, footer
   included, fsync'd: **the commit**. An episode is saved exactly when its episode table is
   complete;
5. a new LeRobot writer (`LeRobotDataset.resume`) for the next episode, reading the episode
   table into memory (`episodes_in_memory`: LeRobot's loader would cache it again under the
   Hugging Face cache at every save, a cache that grew as the square of the episode count).

A kill before step 4 completes leaves files that no complete episode table lists, and totals
that count an episode too many; `recover` moves the first aside (into ``quarantine/``), recounts
the second (and recomputes ``meta/stats.json`` from the per-episode statistics of the episode
table) and drops lines of episodes that were not saved. A kill after step 4 loses nothing.
"""


from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import re
import shutil
import signal
import string
import tempfile
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

import numpy as np

from roboscope_gym import library_patches
from roboscope_gym.dataset.video import video_backend
from roboscope_gym.serialize import jsonable

EPISODE_META = "meta/roboscope_episodes.jsonl"
#: the file that names a converted dataset's action mode (`dataset.convert`; a recording has none)
ACTIONS_META = "meta/roboscope_actions.json"
#: the suffix of our temporary files (a write in progress); `recover` removes any it finds
TMP_SUFFIX = ".roboscope-tmp"
EPISODES_DIR = "meta/episodes"


class RecordingError(RuntimeError):
    """A recording that cannot start or go on; nothing saved has been touched."""


def default_repo_id(root: Path) -> str:
    """The dataset id used when none is given: ``local/<folder name>``."""
    return f"local/{Path(root).name}"


def require_dataset(root: Path, hint: str = "") -> Path:
    """`root` if it holds a LeRobot dataset (meta/info.json), else a RecordingError (+ `hint`)."""
    root = Path(root)
    if not (root / "meta" / "info.json").exists():
        raise RecordingError(f"{root} is not a LeRobot dataset (no meta/info.json){hint}")
    return root


def read_episode_info(root: Path) -> list[dict]:
    """The lines of ``meta/roboscope_episodes.jsonl``: the JSON objects with an integer
    ``episode_index`` (a line that does not parse, or is another JSON value, is skipped)."""
    path = Path(root) / EPISODE_META
    if not path.exists():
        return []
    out = []
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        try:
            obj = json.loads(line)
        except (json.JSONDecodeError, RecursionError):
            continue  # not written by this version (its writes are atomic): skipped, and `recover` drops it
        idx = obj.get("episode_index") if isinstance(obj, dict) else None
        if isinstance(idx, int) and not isinstance(idx, bool):
            out.append(obj)
    return out


# --- notes on saved episodes -------------------------------------------------------------------

#: the instructors' notes on saved episodes, one JSON line each, appended (never rewritten)
NOTES = "meta/roboscope_notes.jsonl"


def append_note(root: Path, note: dict) -> None:
    """Add one note on a saved episode (``episode_index``, ``text``, and who wrote it when) to the
    dataset at `root`, in ``meta/roboscope_notes.jsonl``.

    A note may come long after its episode was saved, so it never touches what a save wrote: it
    is one line appended to a file of its own (``O_APPEND``, one write, then fsync of the file and
    its folder). A kill mid-write can leave only a cut-off last line, which `read_notes` skips;
    the next note then starts on a line of its own. `recover` leaves this file alone."""
    root = require_dataset(Path(root), "; notes go with a recorded dataset")
    k = note.get("episode_index")
    if not isinstance(k, int) or isinstance(k, bool) or k < 0:
        raise RecordingError(f"a note needs the episode_index of a saved episode (0, 1, ...); got {k!r}")
    text = note.get("text")
    if not isinstance(text, str) or not text.strip():
        raise RecordingError("a note needs its text (a non-empty string)")
    saved = {i.get("episode_index") for i in read_episode_info(root)}
    if k not in saved:
        raise RecordingError(f"episode {k} is not saved in {root} (it holds {len(saved)} episode(s)): a note goes on "
                             "a saved episode")
    line = json.dumps(jsonable(note), ensure_ascii=False, allow_nan=False) + "\n"
    path = root / NOTES
    with _NOTES_LOCK:  # two notes at once (two pages): one after the other
        _append_line(path, line)
    _fsync_dir(path.parent)


_NOTES_LOCK = threading.Lock()


def _append_line(path: Path, line: str) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        if os.fstat(fd).st_size > 0:
            with open(path, "rb") as f:  # a line cut off by a kill: this note starts a line of its own
                f.seek(-1, os.SEEK_END)
                if f.read(1) != b"\n":
                    line = "\n" + line
        data = line.encode("utf-8")
        if os.write(fd, data) != len(data):
            raise OSError(errno.EIO, "short write", str(path))
        os.fsync(fd)
    finally:
        os.close(fd)


def read_notes(root: Path) -> dict[int, list[dict]]:
    """episode index -> its notes (oldest first) from ``meta/roboscope_notes.jsonl``; none when the
    file is not there. A line that does not parse (cut off by a kill) is skipped."""
    path = Path(root) / NOTES
    if not path.is_file():
        return {}
    out: dict[int, list[dict]] = {}
    for raw in path.read_text(encoding="utf-8", errors="replace").splitlines():
        try:
            n = json.loads(raw)
        except json.JSONDecodeError:
            continue
        if isinstance(n, dict) and isinstance(n.get("episode_index"), int) and isinstance(n.get("text"), str):
            out.setdefault(n["episode_index"], []).append(n)
    return out


# --- questionnaires at a session's end -----------------------------------------------------------

#: the usability study's questionnaire responses (SUS, NASA-TLX), one JSON line each, appended
QUESTIONNAIRES = "meta/roboscope_questionnaires.jsonl"
_RESPONSE_KEYS = ("instrument", "version", "status", "answers", "score", "trainee", "episodes", "answered_at")


def append_questionnaire(root: Path, record: dict) -> None:
    """Add one questionnaire response (`assessment.questionnaires.response`: the instrument, its
    version, answered or skipped, the answers and score, the trainee, the session's episode indices,
    when) to the dataset at `root`, in ``meta/roboscope_questionnaires.jsonl``, as `append_note`
    adds a note: one line appended (``O_APPEND``, one write, fsync of the file and its folder), what
    is already there never rewritten. The answers are checked by the caller (the instruments are the
    assessment layer's); here the record's shape and its episodes are."""
    root = require_dataset(Path(root), "; questionnaires go with a recorded dataset")
    missing = [k for k in _RESPONSE_KEYS if k not in record]
    if missing:
        raise RecordingError(f"a questionnaire response needs {', '.join(missing)}")
    if record["status"] not in ("answered", "skipped"):
        raise RecordingError(f"a questionnaire response is answered or skipped, got {record['status']!r}")
    episodes = record["episodes"]
    if not isinstance(episodes, list) or not all(isinstance(k, int) and not isinstance(k, bool) for k in episodes):
        raise RecordingError(f"a questionnaire response names the session's episode indices (a list), got {episodes!r}")
    saved = {i.get("episode_index") for i in read_episode_info(root)}
    unsaved = [k for k in episodes if k not in saved]
    if unsaved:
        raise RecordingError(f"episode(s) {unsaved} are not saved in {root}: a questionnaire goes with the session's "
                             "saved episodes")
    line = json.dumps(jsonable(record), ensure_ascii=False, allow_nan=False) + "\n"
    path = root / QUESTIONNAIRES
    with _NOTES_LOCK:  # two pages at once: one line after the other
        _append_line(path, line)
    _fsync_dir(path.parent)


def read_questionnaires(root: Path) -> tuple[list[dict], list[str]]:
    """The questionnaire responses in ``meta/roboscope_questionnaires.jsonl`` (oldest first; none
    when the file is not there) and the problems: each line that does not parse (cut off by a kill)
    or is not a response is named in a problem and skipped; the file is never changed."""
    path = Path(root) / QUESTIONNAIRES
    if not path.is_file():
        return [], []
    out, problems = [], []
    for n, raw in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), start=1):
        if not raw.strip():
            continue
        try:
            r = json.loads(raw)
        except json.JSONDecodeError as e:
            problems.append(f"{path} line {n}: not JSON ({e.msg}; cut off by a kill?): skipped")
            continue
        if not isinstance(r, dict) or any(k not in r for k in _RESPONSE_KEYS):
            problems.append(f"{path} line {n}: not a questionnaire response: skipped")
            continue
        out.append(r)
    return out, problems


# --- errors a user can act on -------------------------------------------------------------------


def os_error_text(e: OSError) -> str:
    """An OSError in words: "No space left on device: '/data/x'"."""
    if e.strerror and e.filename:
        return f"{e.strerror}: {e.filename}"
    return e.strerror or str(e) or type(e).__name__


def is_write_failure(e: BaseException) -> bool:
    """Whether `e` is the disk refusing a write: an OSError, or LeRobot's video encoder thread
    failing (it reports its OSError as a RuntimeError)."""
    return isinstance(e, OSError) or (isinstance(e, RuntimeError) and str(e).startswith("Encoder thread for"))


def failure_text(e: BaseException) -> str:
    return os_error_text(e) if isinstance(e, OSError) else str(e)


def failure_hint(e: BaseException) -> str:
    """What to do about a write failure."""
    code, text = getattr(e, "errno", None), failure_text(e)
    if code == errno.ENOSPC or "No space left" in text:
        return "Free some space on that disk"
    if code in (errno.EROFS, errno.EACCES, errno.EPERM) or "Read-only" in text or "Permission denied" in text:
        return "Make the folder writable"
    return "Check the disk"


# --- atomic writes ------------------------------------------------------------------------------


def _fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):  # not every filesystem lets a directory be opened
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _tmp_path(path: Path) -> Path:
    return path.with_name(f".{path.name}{TMP_SUFFIX}")


@contextlib.contextmanager
def _replacing(path: Path) -> Iterator[Path]:
    """Write to the yielded temporary path; on success it is fsync'd and renamed over `path`
    (and the folder fsync'd), so `path` holds the old content or the new, never a part."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _tmp_path(path)
    try:
        yield tmp
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    _fsync_dir(path.parent)


def write_atomic(path: Path, text: str) -> None:
    """`path` holds `text`, or what it held before: never a part."""
    with _replacing(path) as tmp, open(tmp, "w", encoding="utf-8") as f:
        f.write(text)


def _write_json_atomic(data, fpath: Path) -> None:
    """LeRobot's `write_json` (same format), by write-temp-then-rename."""
    with _replacing(Path(fpath)) as tmp, open(tmp, "w", encoding="utf-8") as f:
        json.dump(data, f, indent=4, ensure_ascii=False)


def _write_tasks_atomic(tasks, local_dir: Path) -> None:
    """LeRobot's `write_tasks`, by write-temp-then-rename."""
    from lerobot.datasets.utils import DEFAULT_TASKS_PATH  # deferred: LeRobot (~9 s), as in _apply

    with _replacing(Path(local_dir) / DEFAULT_TASKS_PATH) as tmp:
        tasks.to_parquet(tmp)


@contextlib.contextmanager
def atomic_lerobot_metadata() -> Iterator[None]:
    """LeRobot's writes of ``meta/info.json``, ``meta/stats.json`` and ``meta/tasks.parquet`` go
    through write-temp-fsync-rename while this is active (LeRobot rewrites them in place: a kill
    mid-write left a cut-off ``info.json``; `library_patches.lerobot_metadata_written_by`)."""
    with library_patches.lerobot_metadata_written_by(_write_json_atomic, _write_tasks_atomic):
        yield


def fsync_episode_files(root: Path, meta, *, data: bool = False, videos: bool = False, episodes: bool = False) -> None:
    """fsync the files of the episode LeRobot is saving (`meta.latest_episode`) and their folders."""
    ep = meta.latest_episode
    if ep is None:
        return

    def v(key):
        x = ep[key]
        return x[0] if isinstance(x, list) else x

    paths = []
    if data:
        paths.append(root / meta.data_path.format(chunk_index=v("data/chunk_index"), file_index=v("data/file_index")))
    if videos:
        for key in meta.video_keys:
            paths.append(root / meta.video_path.format(video_key=key, chunk_index=v(f"videos/{key}/chunk_index"),
                                                       file_index=v(f"videos/{key}/file_index")))
    if episodes:
        paths.append(root / EPISODES_DIR / f"chunk-{v('meta/episodes/chunk_index'):03d}" /
                     f"file-{v('meta/episodes/file_index'):03d}.parquet")
    folders = set()
    for p in paths:
        fd = os.open(p, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        d = p.parent
        while d != root.parent and d not in folders:
            folders.add(d)
            d = d.parent
    for d in sorted(folders, key=lambda d: -len(d.parts)):
        _fsync_dir(d)


def write_episode_line(root: Path, k: int, line: str) -> None:
    """Our metadata file with the lines of episodes 0..k-1 as they are and `line` for episode k
    (a line of an episode k or later, left by a save that did not commit, is dropped)."""
    path = Path(root) / EPISODE_META
    kept = []
    if path.exists():
        for raw in path.read_text().splitlines():
            try:
                idx = json.loads(raw).get("episode_index")
            except (json.JSONDecodeError, AttributeError):
                continue
            if isinstance(idx, int) and 0 <= idx < k:
                kept.append(raw)
    write_atomic(path, "".join(f"{x}\n" for x in [*kept, line]))


# --- reading without side effects ---------------------------------------------------------------


@contextlib.contextmanager
def offline(root: Path) -> Iterator[None]:
    """LeRobot may not go to the Hugging Face hub while this is active: where it would (a file it
    expects is not on disk), a RecordingError says so instead of a download or, offline, a
    traceback (`library_patches.lerobot_hub_refused`)."""

    def refusal() -> RecordingError:
        return RecordingError(
            f"{root}: LeRobot did not find all of the dataset on disk and would look it up on the Hugging Face hub; "
            f"nothing was downloaded. Run `roboscope recover --root {root}`: it says what is missing")

    with library_patches.lerobot_hub_refused(refusal):
        yield


@contextlib.contextmanager
def scratch_datasets_cache() -> Iterator[Path]:
    """The `datasets` library caches every parquet file set it loads (LeRobot's loader goes
    through it) under the Hugging Face cache, once per state of the dataset, and never removes
    them. While this is active it caches into a temporary folder, removed at the end: for reads
    whose result does not outlive them (`recover`; `library_patches.datasets_cache_in`)."""
    tmp = Path(tempfile.mkdtemp(prefix="roboscope-datasets-cache-"))
    try:
        with library_patches.datasets_cache_in(tmp):
            yield tmp
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _load_episodes_in_memory(local_dir: Path):
    """LeRobot's `load_episodes` (the episode table without its statistics columns), read with
    pyarrow into memory: no cache files."""
    # deferred: pyarrow and datasets (~2 s) that `roboscope --help`, which imports this module, does not need
    import pyarrow as pa
    import pyarrow.parquet as pq
    from datasets.table import InMemoryTable

    import datasets

    paths = sorted((Path(local_dir) / EPISODES_DIR).glob("*/*.parquet"))
    if not paths:
        raise FileNotFoundError(f"no episode table under {Path(local_dir) / EPISODES_DIR}")
    tables = []
    for p in paths:
        f = pq.ParquetFile(p)
        tables.append(f.read(columns=[c for c in f.schema_arrow.names if not c.startswith("stats/")]))
    return datasets.Dataset(InMemoryTable(pa.concat_tables(tables, promote_options="default")))


@contextlib.contextmanager
def episodes_in_memory() -> Iterator[None]:
    """LeRobot's metadata reads its episode table into memory while this is active
    (`library_patches.lerobot_episodes_loaded_by`)."""
    with library_patches.lerobot_episodes_loaded_by(_load_episodes_in_memory):
        yield


def read_info(root: Path) -> dict:
    """``meta/info.json``, or a RecordingError saying it is damaged."""
    path = Path(root) / "meta" / "info.json"
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise RecordingError(
            f"{path} is damaged ({e}): it was cut off while being written (by an older roboscope, which rewrote it in "
            "place, or by another program). It holds the dataset's features and cannot be rebuilt from the rest; "
            "restore it from a backup") from None


# --- Ctrl-C during a save -----------------------------------------------------------------------


@contextlib.contextmanager
def sigint_held() -> Iterator[None]:
    """A Ctrl-C while this is active waits until it ends (the episode being saved is kept), then
    raises KeyboardInterrupt; a second Ctrl-C raises at once. Only in the main thread, and only
    where Python's own handler is installed."""
    if threading.current_thread() is not threading.main_thread() or \
            signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        yield
        return
    held = []

    def hold(signum, frame):
        held.append(signum)
        if len(held) > 1:
            raise KeyboardInterrupt

    signal.signal(signal.SIGINT, hold)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if held:
        raise KeyboardInterrupt


# --- what is on disk, and recover ---------------------------------------------------------------

#: the folder of a dataset where `recover` moves what no saved episode uses (it never deletes):
#: ``quarantine/<UTC time>/`` holds each file at its dataset-relative path and ``manifest.json``
#: saying where it was, its size, its SHA-256 and why it was moved
QUARANTINE = "quarantine"
#: LeRobot's layout (v3.0): what ``data_path`` and ``video_path`` of ``meta/info.json`` must look like
_LAYOUT = {"data_path": ("data/", ("chunk_index", "file_index")),
           "video_path": ("videos/", ("video_key", "chunk_index", "file_index"))}


@dataclass
class _Survey:
    info: dict
    #: the rows of the complete episode tables, episodes 0..n-1 in order
    episodes: list[dict]
    #: temporary folders and files: an episode in progress (LeRobot's ``tmp*`` and ``images/``)
    #: or a write of ours that did not finish; loading does not see them
    temp: list[Path] = field(default_factory=list)
    #: files of a save that did not commit (no complete episode table lists them)
    leftovers: list[Path] = field(default_factory=list)
    #: why each of `temp` and `leftovers` is moved aside, in words
    why: dict[Path, str] = field(default_factory=dict)
    #: episode tables rebuilt from the data files (where none was left): path -> its rows
    rebuilt: dict[Path, list[dict]] = field(default_factory=dict)
    #: what was found inconsistent, in words
    repairs: list[str] = field(default_factory=list)
    new_info: dict | None = None
    new_stats: dict | None = None
    remove_stats: bool = False
    new_lines: str | None = None
    lines_dropped: int = 0

    @property
    def frames(self) -> int:
        return int(self.episodes[-1]["dataset_to_index"]) if self.episodes else 0

    @property
    def unfinished(self) -> bool:
        """Whether LeRobot's loader would fail (or miscount) on the folder as it is."""
        return bool(self.leftovers or self.new_info or self.rebuilt)

    def aside(self, path: Path, why: str, temp: bool = False) -> None:
        (self.temp if temp else self.leftovers).append(path)
        self.why[path] = why


def _rel(root: Path, p: Path) -> str:
    return str(p.relative_to(root))


def _inside(root: Path, p: Path) -> bool:
    """Whether `p`, links followed, is inside the dataset folder `root`."""
    return p.resolve().is_relative_to(root.resolve())


def _check_layout(root: Path, info: dict) -> None:
    """``data_path`` and ``video_path`` of ``meta/info.json`` are LeRobot's templates of files
    inside the dataset, one file per (chunk, file) index: a RecordingError otherwise, before
    anything is read through them (a damaged template made `recover` take every file for a
    leftover)."""
    videos = any(isinstance(v, dict) and v.get("dtype") == "video" for v in info.get("features", {}).values())
    for key, (prefix, needed) in _LAYOUT.items():
        if key == "video_path" and not videos:
            continue
        t = info.get(key)
        where = f"{root / 'meta' / 'info.json'}: its {key} {t!r}"
        fix = ("Restore meta/info.json from a backup (LeRobot writes "
               + ("'data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet'" if key == "data_path" else
                  "'videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4'") + "); nothing was changed")
        if not isinstance(t, str):
            raise RecordingError(f"{where} is not a path template. {fix}")
        parts = PurePosixPath(t).parts
        if PurePosixPath(t).is_absolute() or "\\" in t or ".." in parts or not t.startswith(prefix):
            raise RecordingError(f"{where} leads outside the dataset's {prefix} folder: roboscope reads and moves the "
                                 f"files of a dataset inside it only. {fix}")
        try:
            names = [f for _, f, _, _ in string.Formatter().parse(t) if f is not None]
        except ValueError as e:
            raise RecordingError(f"{where} is not a path template ({e}). {fix}") from None
        missing = [n for n in needed if n not in names]
        odd = [n for n in names if n not in needed]
        if missing or odd:
            raise RecordingError(
                f"{where} " + (f"has no {{{missing[0]}}}: it names the same file for different episodes"
                               if missing else f"names {{{odd[0]}}}, which LeRobot's layout has not") + f". {fix}")


def _indices(template: str, rel: str, **fixed: str) -> tuple[int, int] | None:
    """The (chunk, file) index of the dataset-relative path `rel` under a ``data_path`` or
    ``video_path`` template, or None where `rel` is not such a file."""
    pattern = ""
    for literal, name, _spec, _ in string.Formatter().parse(template):
        pattern += re.escape(literal)
        if name in fixed:
            pattern += re.escape(fixed[name])
        elif name is not None:
            pattern += rf"(?P<{name}>\d+)"
    m = re.fullmatch(pattern, rel)
    return (int(m["chunk_index"]), int(m["file_index"])) if m else None


def _episode_tables(root: Path, s: _Survey, with_stats: bool) -> None:
    # deferred: pyarrow (~0.1 s with parquet) that `roboscope --help`, which imports this module, does not need
    import pyarrow as pa
    import pyarrow.parquet as pq

    files = sorted((root / EPISODES_DIR).glob("*/*.parquet"))
    for p in files:
        if not _inside(root, p):
            raise RecordingError(f"{p} leads outside {root} (a link): roboscope reads the files of a dataset inside it "
                                 "only; nothing was changed")
    if not files:
        _rebuild_tables(root, s, with_stats)
        return
    for i, path in enumerate(files):
        try:
            f = pq.ParquetFile(path)
            cols = None if with_stats else [c for c in f.schema_arrow.names if not c.startswith("stats/")]
            table = f.read(columns=cols)
        except (pa.ArrowException, OSError, ValueError) as e:
            if i < len(files) - 1:
                raise RecordingError(
                    f"{path} is damaged ({e}) while the episode tables after it are not: that is not what an "
                    "interrupted save leaves, and roboscope does not repair it. Restore it from a backup; nothing "
                    "was changed") from None
            s.aside(path, "cut off while being written: the save of its episode did not finish (its data and video "
                          "are moved aside too)")
            s.repairs.append(f"{_rel(root, path)} was cut off while being written (the episode it was saving is "
                             "dropped)")
            continue
        if table.num_rows == 0:
            s.aside(path, "lists no episode (an interrupted save)")
            s.repairs.append(f"{_rel(root, path)} lists no episode (an interrupted save)")
            continue
        s.episodes.extend(table.to_pylist())
    idx = [int(e["episode_index"]) for e in s.episodes]
    chained = all(int(a["dataset_to_index"]) == int(b["dataset_from_index"])
                  for a, b in zip(s.episodes, s.episodes[1:], strict=False))
    if idx != list(range(len(idx))) or not chained or (s.episodes and int(s.episodes[0]["dataset_from_index"]) != 0):
        raise RecordingError(f"{root / EPISODES_DIR} does not list episodes 0..{len(idx) - 1} in order "
                             f"({idx[:20]}...): "
                             "not what an interrupted save leaves; roboscope does not repair it; nothing was changed")


def _video_frames(path: Path, each=None) -> int:
    """The number of frames of the video `path` (all decoded: a cut-off file counts the frames it
    holds); `each`, if given, is called with every frame (channels first, uint8), one at a time."""
    import av  # deferred: PyAV (LeRobot's video decoder; ~0.2 s)

    n = 0
    with av.open(str(path)) as c:
        for frame in c.decode(video=0):
            if each is not None:
                each(frame.to_ndarray(format="rgb24").transpose(2, 0, 1))
            n += 1
    return n


def _rebuilt_stats(table, info: dict, videos: dict[str, Path]) -> dict:
    """An episode's per-feature statistics as LeRobot's writer computes them: from its data rows
    (`compute_episode_stats`) and from every pixel of its video's frames (`RunningQuantileStats`,
    as LeRobot's streaming encoder does; it sees the frames before encoding, these are decoded from
    the lossy video, so the image statistics differ a little: an approximation, said in the docs)."""
    from lerobot.datasets.compute_stats import (  # deferred: LeRobot (~9 s), as in _apply
        RunningQuantileStats,
        auto_downsample_height_width,
        compute_episode_stats,
    )

    feats = {k: v for k, v in info["features"].items() if v.get("dtype") not in ("video", "string", "language")}
    data = {}
    for k, ft in feats.items():
        a = np.asarray(table[k].to_pylist(), dtype=np.dtype(ft["dtype"]) if ft["dtype"] != "bool" else bool)
        data[k] = a.reshape(len(a)) if tuple(ft["shape"]) == (1,) else a
    stats = compute_episode_stats(data, feats)
    for key, path in videos.items():
        tracker = RunningQuantileStats()

        def update(f, tracker=tracker):
            img = auto_downsample_height_width(f)
            tracker.update(img.transpose(1, 2, 0).reshape(-1, img.shape[0]))

        _video_frames(path, update)
        st = tracker.get_statistics()
        stats[key] = {k: v if k == "count" else np.squeeze(v.reshape(1, -1, 1, 1) / 255.0, axis=0)
                      for k, v in st.items()}
    return stats


def _rebuild_tables(root: Path, s: _Survey, with_stats: bool) -> None:
    """No episode table is left (``meta/episodes/`` deleted, or a kill during the first save):
    the episode tables of the episodes whose frames are all on disk, rebuilt from their data
    files, which hold each frame's episode, frame and dataset index (and from their videos,
    whose frames are counted). Episodes are numbered without gaps, so the rebuilt ones are
    0..m-1; a data file that cannot be read, and every episode after a gap, is moved aside
    (never deleted). Simplification: one episode per data and video file with the same
    (chunk, file) index, the layout `roboscope record` writes; other layouts are refused."""
    import pyarrow.compute as pc  # deferred: pyarrow (~0.1 s), as in _episode_tables
    import pyarrow.parquet as pq  # deferred with pyarrow.compute above

    info = s.info
    files = sorted((root / "data").glob("*/*.parquet"))
    if not files:
        return
    keys = [k for k, v in info["features"].items() if v.get("dtype") == "video"]
    found = []
    for p in files:
        ci = _indices(info["data_path"], _rel(root, p))
        if ci is None or not _inside(root, p):
            raise RecordingError(f"{p} is not a data file of {root}'s layout ({info['data_path']}): recover "
                                 "rebuilds the episode tables of the layout `roboscope record` writes only; nothing "
                                 "was changed")
        try:
            cols = pq.read_table(p, columns=["episode_index", "frame_index", "index", "task_index"])
        except Exception as e:  # noqa: BLE001 - cut off or not parquet: no frame of it can be read
            s.aside(p, f"its frames cannot be read ({str(e).splitlines()[0] if str(e) else type(e).__name__}): no "
                       "episode can be rebuilt from it (a save interrupted before the data file was complete?)")
            continue
        eps = pc.unique(cols["episode_index"]).to_pylist()
        if len(eps) != 1:
            raise RecordingError(f"{p} holds the frames of episodes {sorted(eps)[:10]}: recover rebuilds the episode "
                                 "tables of one episode per data file (what `roboscope record` writes) only; nothing "
                                 "was changed. Restore meta/episodes/ from a backup")
        frame, index = cols["frame_index"].to_pylist(), cols["index"].to_pylist()
        found.append((int(eps[0]), p, ci, frame, index, sorted(set(cols["task_index"].to_pylist()))))
    found.sort(key=lambda x: x[0])
    s.repairs.append(f"{EPISODES_DIR}/ holds no episode table while data/ holds {len(files)} data file(s): the episode "
                     "tables are rebuilt from them")
    try:
        tasks = {int(i): t for t, i in zip(*_tasks_table(root), strict=True)}
    except Exception as e:  # noqa: BLE001 - missing, cut off or not parquet: the episodes' task is unknown
        raise RecordingError(f"{root / 'meta' / 'tasks.parquet'} is missing or damaged ({e}): without it the episode "
                             "tables cannot be rebuilt; nothing was changed. Restore it from a backup") from None
    fps = info.get("fps")
    if not isinstance(fps, (int, float)) or isinstance(fps, bool) or not fps > 0:
        raise RecordingError(f"{root / 'meta' / 'info.json'}: fps {fps!r} is not a frame rate; the episode tables "
                             "cannot be rebuilt; nothing was changed. Restore info.json from a backup")
    start, gap = 0, None
    for k, p, (chunk, file), frame, index, task_ids in found:
        n = len(frame)
        why = None
        if gap is not None:
            why = f"holds episode {k}, after {gap}: LeRobot numbers episodes without gaps, so it cannot be rebuilt"
        elif k != len(s.episodes):
            why = (f"holds episode {k} where episode {len(s.episodes)} is missing: LeRobot numbers episodes without "
                   "gaps, so it cannot be rebuilt")
        elif frame != list(range(n)) or index != list(range(start, start + n)) or not n:
            why = f"the frames of episode {k} are not numbered 0..{n - 1} from dataset index {start}: not rebuilt"
        elif any(t not in tasks for t in task_ids):
            why = f"episode {k}'s task {task_ids} is not in meta/tasks.parquet: not rebuilt"
        vids = {key: root / info["video_path"].format(video_key=key, chunk_index=chunk, file_index=file)
                for key in keys}
        if why is None:
            for key, v in vids.items():
                try:
                    count = _video_frames(v) if v.is_file() and _inside(root, v) else None
                except Exception:  # noqa: BLE001 - a video that does not decode: the episode is not whole
                    count = None
                if count != n:
                    why = (f"episode {k}'s {key} video {_rel(root, v)} "
                           + ("is missing" if count is None else f"holds {count} frames, not {n}") + ": not rebuilt")
                    break
        if why is not None:
            gap = gap or f"episode {k}, which could not be rebuilt"
            s.aside(p, why)
            for v in vids.values():
                if v.is_file():
                    s.aside(v, f"the video of episode {k}, whose data file is moved aside: {why}")
            continue
        row = {"episode_index": k, "tasks": [tasks[t] for t in task_ids], "length": n,
               "data/chunk_index": chunk, "data/file_index": file,
               "dataset_from_index": start, "dataset_to_index": start + n}
        for key in keys:
            row.update({f"videos/{key}/chunk_index": chunk, f"videos/{key}/file_index": file,
                        f"videos/{key}/from_timestamp": 0.0, f"videos/{key}/to_timestamp": n / fps})
        if with_stats:
            for feature, st in _rebuilt_stats(pq.read_table(p), info, vids).items():
                for stat, value in st.items():
                    row[f"stats/{feature}/{stat}"] = np.asarray(value).tolist()
        row.update({"meta/episodes/chunk_index": chunk, "meta/episodes/file_index": file})
        table_path = root / EPISODES_DIR / f"chunk-{chunk:03d}" / f"file-{file:03d}.parquet"
        s.rebuilt[table_path] = [row]
        s.episodes.append(row)
        start += n


def _tasks_table(root: Path) -> tuple[list[str], list[int]]:
    """``meta/tasks.parquet``: the tasks and their indices (LeRobot writes the task as the index)."""
    import pandas as pd  # deferred: pandas (~0.3 s), LeRobot's own format for this file

    df = pd.read_parquet(root / "meta" / "tasks.parquet")
    return [str(t) for t in df.index], [int(i) for i in df["task_index"]]


def _data_and_videos(root: Path, s: _Survey) -> None:
    import pyarrow.compute as pc  # deferred: pyarrow (~0.1 s), as in _episode_tables
    import pyarrow.parquet as pq  # deferred with pyarrow.compute above

    info, n = s.info, len(s.episodes)

    def listed_or_refused(p: Path, what: str) -> None:
        if not _inside(root, p):
            raise RecordingError(f"{p}, {what}, leads outside {root} (a link): roboscope reads the files of a dataset "
                                 "inside it only; nothing was changed")

    def unlisted(p: Path, kind: str, template: str, listed: dict[Path, list[int]], **fixed: str) -> None:
        """A file no episode table lists: an interrupted save's (moved aside), or, where it is
        not what a save leaves, a RecordingError (nothing is changed)."""
        if p in s.why:
            return
        at = _indices(template, _rel(root, p), **fixed)
        last = max((_indices(template, _rel(root, q), **fixed) or (-1, -1) for q in listed), default=(-1, -1))
        if at is None or at < last:
            raise RecordingError(
                f"{p} belongs to no saved episode, yet "
                + ("is not named as LeRobot names its files" if at is None
                   else "it lies among the saved episodes' files")
                + f": not what an interrupted save leaves (the episode tables of {root} may be damaged). Nothing was "
                "changed; restore meta/ from a backup, or move the file out of the dataset yourself")
        if kind == "data":
            try:
                eps = pc.unique(pq.read_table(p, columns=["episode_index"])["episode_index"]).to_pylist()
            except Exception:  # noqa: BLE001 - cut off (no footer): what a kill before the footer leaves
                eps = None
            if eps and min(eps) < n:
                raise RecordingError(f"{p} holds frames of episode(s) {sorted(eps)[:10]}, which the episode tables "
                                     "list in other files: the metadata does not match the data. Nothing was "
                                     "changed; restore meta/ from a backup")
            why = (f"the frames of episode {', '.join(map(str, sorted(eps)))}, whose save did not finish (no complete "
                   "episode table lists it)" if eps else "cut off (no parquet footer): the data of an episode whose "
                   "save was interrupted")
        else:
            why = "the video of an episode whose save did not finish (no complete episode table lists it)"
        s.aside(p, why)
        s.repairs.append(f"{_rel(root, p)} belongs to no saved episode: {why}")

    data: dict[Path, list[int]] = {}
    for e in s.episodes:
        p = root / info["data_path"].format(chunk_index=e["data/chunk_index"], file_index=e["data/file_index"])
        data.setdefault(p, []).append(int(e["episode_index"]))
    for p in data:
        listed_or_refused(p, f"the data of episode(s) {data[p]}")
    for p in sorted((root / "data").glob("*/*.parquet")):
        if p not in data:
            unlisted(p, "data", info["data_path"], data)
    for p, eps in data.items():
        try:
            rows = pq.ParquetFile(p).metadata.num_rows
        except Exception as err:  # noqa: BLE001 - missing, cut off or not parquet: all the same to the user
            raise RecordingError(f"{p}, the data of episode(s) {eps}, is missing or damaged ({err}); that is not what "
                                 "an interrupted save leaves (the episodes were saved). Nothing was changed; restore "
                                 "it from a backup") from None
        want = sum(int(e["length"]) for e in s.episodes if int(e["episode_index"]) in eps)
        if rows != want:
            raise RecordingError(f"{p} holds {rows} frames where the episode table lists {want} (episodes {eps}); "
                                 "roboscope does not repair that; nothing was changed")
    for key in [k for k, v in info["features"].items() if v.get("dtype") == "video"]:
        videos: dict[Path, list[int]] = {}
        for e in s.episodes:
            p = root / info["video_path"].format(video_key=key, chunk_index=e[f"videos/{key}/chunk_index"],
                                                 file_index=e[f"videos/{key}/file_index"])
            videos.setdefault(p, []).append(int(e["episode_index"]))
        for p in videos:
            listed_or_refused(p, f"the {key} video of episode(s) {videos[p]}")
        for p in sorted((root / "videos" / key).glob("*/*.mp4")):
            if p not in videos:
                unlisted(p, "video", info["video_path"], videos, video_key=key)
        for p, eps in videos.items():
            if not p.is_file():
                raise RecordingError(
                    f"{p}, the {key} video of episode(s) {eps}, is missing; without it the dataset does not load "
                    "(LeRobot would look the dataset up on the Hugging Face hub for it; roboscope does not). Put the "
                    "file back from a backup (nothing was changed)")


def _episode_stats(episodes: list[dict]) -> list[dict]:
    """The per-episode statistics of the episode table (``stats/<feature>/<stat>`` columns)."""
    out = []
    for e in episodes:
        st: dict[str, dict] = {}
        for key, value in e.items():
            if key.startswith("stats/") and value is not None:
                feature, stat = key[len("stats/"):].rsplit("/", 1)
                st.setdefault(feature, {})[stat] = np.asarray(value, dtype=np.float64)
        out.append(st)
    return out


def _counts(stats: dict) -> dict[str, int]:
    return {k: int(np.asarray(v.get("count", 0)).sum()) for k, v in stats.items() if isinstance(v, dict)}


def _totals_and_stats(root: Path, s: _Survey, with_stats: bool) -> None:
    import pyarrow.parquet as pq  # deferred: pyarrow (~0.1 s), as in _episode_tables

    info, n = s.info, len(s.episodes)
    tasks = root / "meta" / "tasks.parquet"
    if n:
        try:
            total_tasks = pq.ParquetFile(tasks).metadata.num_rows
        except Exception as e:  # noqa: BLE001 - missing, cut off or not parquet: all the same to the user
            raise RecordingError(f"{tasks} is missing or damaged ({e}); roboscope does not repair it") from None
    else:
        total_tasks = 0
        if tasks.exists():  # only the interrupted first episode's task
            s.aside(tasks, "the task of an episode whose save did not finish: no saved episode uses it")
    want = {**info, "total_episodes": n, "total_frames": s.frames, "total_tasks": total_tasks,
            "splits": {"train": f"0:{n}"} if n else {}}
    if want != info:
        s.new_info = want
        s.repairs.append(f"meta/info.json counted {info.get('total_episodes')} episode(s) and "
                         f"{info.get('total_frames')} "
                         f"frames, the episode table lists {n} and {s.frames}: recounted")
    if not with_stats:
        return
    path = root / "meta" / "stats.json"
    if not n:
        if path.exists():
            s.remove_stats = True
            s.repairs.append("meta/stats.json held the statistics of an episode that was not saved: moved aside")
        return
    from lerobot.datasets.compute_stats import aggregate_stats  # deferred: LeRobot (~9 s), as in _apply

    fresh = aggregate_stats(_episode_stats(s.episodes))
    try:
        stored = json.loads(path.read_text())
    except (OSError, ValueError):
        stored = None
    if stored is None or _counts(stored) != _counts(fresh):
        s.new_stats = fresh
        s.repairs.append("meta/stats.json did not match the episodes saved: recomputed from their per-episode "
                         "statistics")


def _metadata_lines(root: Path, s: _Survey) -> None:
    path, n = root / EPISODE_META, len(s.episodes)
    if not path.exists():
        return
    text = path.read_text()
    lines = read_episode_info(root)
    by_index = {}
    for i in lines:
        idx = i.get("episode_index") if isinstance(i, dict) else None
        if isinstance(idx, int) and 0 <= idx < n:
            by_index[idx] = i
    want = "".join(json.dumps(jsonable(by_index[k]), allow_nan=False) + "\n" for k in sorted(by_index))
    if want != text:
        s.new_lines = want
        s.lines_dropped = len(text.splitlines()) - len(by_index)
        s.repairs.append(f"{EPISODE_META}: {s.lines_dropped} line(s) of episodes that were not saved (or cut off) "
                         "dropped")


def _survey(root: Path, with_stats: bool = True) -> _Survey:
    """What is on disk at `root`, and what `recover` would change (nothing is written)."""
    root = require_dataset(root)
    s = _Survey(info=read_info(root), episodes=[])
    if not isinstance(s.info, dict) or not isinstance(s.info.get("features"), dict):
        raise RecordingError(f"{root / 'meta' / 'info.json'} holds no features (it is not LeRobot's info.json); it "
                             "cannot be rebuilt from the rest: restore it from a backup. Nothing was changed")
    _check_layout(root, s.info)
    for p in sorted(root.glob("tmp*")):
        if p.is_dir():
            s.aside(p, "LeRobot's temporary folder of an episode being saved (its video while encoded)", temp=True)
    if (root / "images").is_dir():
        s.aside(root / "images", "LeRobot's frames of an episode being recorded, not yet encoded", temp=True)
    for p in sorted((root / "meta").rglob(f"*{TMP_SUFFIX}")):
        s.aside(p, "a write of roboscope's that did not finish (the file it was to replace is intact)", temp=True)
    _episode_tables(root, s, with_stats)
    _data_and_videos(root, s)
    _totals_and_stats(root, s, with_stats)
    _metadata_lines(root, s)
    return s


def _saved_episode_survey(root: Path, episode: int):
    """The dataset's survey, checked: a RecordingError if the folder needs `recover` or holds no
    saved episode `episode`."""
    s = _survey(Path(root), with_stats=False)
    if s.unfinished:
        raise RecordingError(_unfinished_text(root, s))
    n = len(s.episodes)
    if not 0 <= episode < n:
        raise RecordingError(f"episode {episode} is not in {root}: it holds "
                             + (f"episodes 0..{n - 1}" if n else "no saved episode"))
    return s


def episode_columns(root: Path, episode: int, columns: tuple[str, ...]) -> dict:
    """Some columns of one saved episode, as numpy arrays (frames first), read with pyarrow from
    its data file: for replay, which needs four columns of one episode and no video. A
    RecordingError if the folder needs `recover` or the episode is not there."""
    # deferred: pyarrow (~0.1 s with parquet) that `roboscope --help`, which imports this module, does not need
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    s = _saved_episode_survey(root, episode)
    missing = [c for c in columns if c not in s.info["features"]]
    if missing:
        raise RecordingError(f"{root} has no {', '.join(missing)} feature: it was not recorded by roboscope record")
    e = s.episodes[episode]
    path = Path(root) / s.info["data_path"].format(chunk_index=e["data/chunk_index"], file_index=e["data/file_index"])
    table = pq.read_table(path, columns=[*columns, "episode_index", "frame_index"])
    table = table.filter(pc.equal(table["episode_index"], episode)).sort_by("frame_index")
    dtypes = {c: s.info["features"][c]["dtype"] for c in columns}
    return {c: np.array(table[c].to_pylist(), dtype=np.dtype(dtypes[c]) if dtypes[c] != "bool" else bool)
            for c in columns}


def episode_videos(root: Path, episode: int) -> dict[str, tuple[Path, float, float]]:
    """Each camera's video of one saved episode: camera key -> (the mp4 file, the episode's first and
    end timestamps in it, s), as LeRobot's episode table lists them (an episode is a time range of
    its camera's file; this recorder writes one file per episode, a merged dataset may not). Empty
    for a dataset without cameras. A RecordingError if the folder needs `recover` or the episode
    is not there."""
    s = _saved_episode_survey(root, episode)
    e = s.episodes[episode]
    out = {}
    for key in [k for k, v in s.info["features"].items() if v.get("dtype") == "video"]:
        path = Path(root) / s.info["video_path"].format(video_key=key, chunk_index=e[f"videos/{key}/chunk_index"],
                                                        file_index=e[f"videos/{key}/file_index"])
        out[key] = (path, float(e[f"videos/{key}/from_timestamp"]), float(e[f"videos/{key}/to_timestamp"]))
    return out


def _unfinished_text(root: Path, s: _Survey) -> str:
    return (f"{root} was left unfinished by a recording stopped while it saved an episode, or its metadata is "
            f"incomplete ({'; '.join(s.repairs)}). Run `roboscope recover --root {root}`: it keeps every saved "
            f"episode, rebuilds missing episode tables from the data files, and deletes nothing (what no saved "
            f"episode uses goes to {root / QUARANTINE}, with a manifest saying why)")


def require_consistent(root: Path) -> None:
    """A RecordingError if LeRobot's loader would fail on `root` because a save was interrupted
    (it says to run `roboscope recover`), or if a saved episode's file is missing or damaged."""
    s = _survey(Path(root), with_stats=False)
    if s.unfinished:
        raise RecordingError(_unfinished_text(root, s))


def saved_episodes(root: Path) -> int:
    """How many episodes are saved at `root` (committed), for messages."""
    try:
        return len(_survey(Path(root), with_stats=False).episodes)
    except Exception:  # noqa: BLE001 - a count for a message: the dataset's own count will do
        try:
            return int(read_info(Path(root)).get("total_episodes", 0))
        except Exception:  # noqa: BLE001 - an unreadable info too: none to count
            return 0


def _fingerprint(p: Path) -> dict:
    """A moved file's size and SHA-256 (a folder's: its files' count and bytes), for the manifest."""
    if p.is_dir():
        files = [f for f in p.rglob("*") if f.is_file()]
        return {"files": len(files), "bytes": sum(f.stat().st_size for f in files)}
    h = hashlib.sha256()
    with open(p, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return {"bytes": p.stat().st_size, "sha256": h.hexdigest()}


def _new_quarantine(root: Path) -> Path:
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    for n in range(1000):
        q = root / QUARANTINE / (stamp if n == 0 else f"{stamp}-{n}")
        try:
            q.mkdir(parents=True)
            return q
        except FileExistsError:
            continue
    raise RecordingError(f"{root / QUARANTINE} holds 1000 folders of this second; move them out and run it again")


def _apply(root: Path, s: _Survey) -> tuple[Path | None, list[dict]]:
    """Make the folder what `s` says it should be, deleting nothing: what no saved episode uses
    is moved (renamed, never copied and removed) into ``quarantine/<UTC time>/`` with a
    ``manifest.json`` saying why, and the previous version of each metadata file rewritten goes
    there too. The manifest is written first, then the moves, then the new files; each file
    write atomic, so an interrupted `recover` is finished by running it again. Returns the
    quarantine folder (None if nothing was moved or rewritten) and what was done, file by file."""
    # deferred: LeRobot's import takes ~9 s; `roboscope --help` imports this module and needs none of it
    import pyarrow as pa
    from lerobot.datasets.io_utils import write_stats

    moves = [*s.leftovers, *s.temp]
    why = dict(s.why)
    if s.remove_stats and (root / "meta" / "stats.json").exists():
        moves.append(root / "meta" / "stats.json")
        why[root / "meta" / "stats.json"] = "the statistics of an episode that was not saved (no episode is saved)"
    rewrites = {p: w for p, w in ((root / "meta" / "info.json", "recounted" if s.new_info is not None else None),
                                  (root / "meta" / "stats.json",
                                   "recomputed from the episodes' statistics" if s.new_stats is not None else None),
                                  (root / EPISODE_META,
                                   "lines of episodes that are not saved dropped" if s.new_lines is not None else None))
                if w is not None and p.exists()}
    if not (moves or rewrites or s.rebuilt):
        return None, []
    for p in moves:
        if not _inside(root, p):
            raise RecordingError(f"{p} leads outside {root} (a link): recover moves files inside a dataset only; "
                                 "nothing was changed")
    q = _new_quarantine(root) if moves or rewrites else None  # rebuilt tables alone need none
    done = [{"path": _rel(root, p), "action": "moved aside", "why": why.get(p, "no saved episode uses it"),
             "to": _rel(root, q / _rel(root, p)), **_fingerprint(p)} for p in moves if q is not None]
    done += [{"path": _rel(root, p), "action": "rewritten", "why": w, "to": _rel(root, q / _rel(root, p)),
              **_fingerprint(p)} for p, w in rewrites.items() if q is not None]
    done += [{"path": _rel(root, p), "action": "rebuilt",
              "why": f"episode {rows[0]['episode_index']} from {_rel(root, root / s.info['data_path'].format(chunk_index=rows[0]['data/chunk_index'], file_index=rows[0]['data/file_index']))}"}  # noqa: E501
             for p, rows in s.rebuilt.items()]
    manifest = {"dataset": root.name, "recovered_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                "note": "roboscope recover moved these files here instead of deleting them (and kept here the "
                        "previous version of each metadata file it rewrote). Nothing of the dataset loads from this "
                        "folder; put a file back to its 'path' to undo, or delete the folder once you are sure.",
                "files": done}
    if q is not None:
        try:
            write_atomic(q / "manifest.json", json.dumps(manifest, indent=2, ensure_ascii=False) + "\n")
        except OSError:
            with contextlib.suppress(OSError):  # the empty folder made above (nothing was moved yet)
                q.rmdir()
                q.parent.rmdir()  # only if it is empty too
            raise
        for p in rewrites:  # the previous versions, copied (the rename below replaces the file atomically)
            (q / _rel(root, p)).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(p, q / _rel(root, p))
        for p in moves:
            dst = q / _rel(root, p)
            dst.parent.mkdir(parents=True, exist_ok=True)
            os.replace(p, dst)  # a rename: same filesystem, never a copy-then-delete
        _fsync_dir(q)
    for path, rows in s.rebuilt.items():
        with _replacing(path) as tmp:
            import pyarrow.parquet as pq  # deferred with pyarrow above

            pq.write_table(pa.Table.from_pylist(rows), tmp, compression="snappy", use_dictionary=True)
    if s.new_info is not None:
        _write_json_atomic(s.new_info, root / "meta" / "info.json")
    if s.new_stats is not None:
        with atomic_lerobot_metadata():
            write_stats(s.new_stats, root)
    if s.new_lines is not None:
        write_atomic(root / EPISODE_META, s.new_lines)
    return q, done


def _verify(root: Path, s: _Survey) -> int:
    """Load the dataset with LeRobot's own loader and decode the first and last frame of every
    episode from each camera's video; a RecordingError names the episode that fails. Returns the
    number of video frames decoded."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset  # deferred: LeRobot (~9 s), as in _apply

    if not s.episodes:
        return 0
    decoded = 0
    with scratch_datasets_cache(), offline(root), episodes_in_memory():
        try:
            ds = LeRobotDataset(default_repo_id(root), root=root, video_backend=video_backend())
        except RecordingError:
            raise
        except Exception as err:
            raise RecordingError(f"{root} does not load with LeRobot's loader ({type(err).__name__}: {err})") from err
        keys = ds.meta.video_keys
        for e in s.episodes:
            first, last = int(e["dataset_from_index"]), int(e["dataset_to_index"]) - 1
            for idx in sorted({first, last}):
                try:
                    item = ds[idx]
                    missing = [k for k in keys if k not in item]
                    if missing:
                        raise KeyError(f"no frame for {missing}")
                except Exception as err:
                    files = [str(root / s.info["video_path"].format(video_key=k,
                                                                    chunk_index=e[f"videos/{k}/chunk_index"],
                                                                    file_index=e[f"videos/{k}/file_index"]))
                             for k in keys]
                    why = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
                    raise RecordingError(
                        f"episode {e['episode_index']} of {root} does not load: its frame {idx - first} failed to "
                        f"decode ({type(err).__name__}: {why}). Its video file(s) {', '.join(files)} are damaged (not "
                        "what an interrupted save leaves); restore them from a backup") from err
                decoded += len(keys)
        del ds
    return decoded


def _kept(root: Path, s: _Survey) -> list[dict]:
    """The data and video files of the saved episodes (left where they are), one entry each."""
    files: dict[Path, list[int]] = {}
    keys = [k for k, v in s.info["features"].items() if v.get("dtype") == "video"]
    for e in s.episodes:
        k = int(e["episode_index"])
        files.setdefault(root / s.info["data_path"].format(chunk_index=e["data/chunk_index"],
                                                           file_index=e["data/file_index"]), []).append(k)
        for key in keys:
            files.setdefault(root / s.info["video_path"].format(
                video_key=key, chunk_index=e[f"videos/{key}/chunk_index"], file_index=e[f"videos/{key}/file_index"]),
                []).append(k)
    return [{"path": _rel(root, p), "action": "kept",
             "why": f"episode{'s' if len(eps) > 1 else ''} {', '.join(map(str, eps))}"} for p, eps in files.items()]


def recover(root: Path, verify: bool = True) -> dict:
    """Put a dataset whose recording was interrupted back to the episodes it had saved (see the
    module docstring), then check them (`verify`): every episode loads with LeRobot's loader and
    the first and last frame of each of its videos decode. Never goes online, caches nothing,
    and deletes nothing: what no saved episode uses is moved into ``quarantine/<UTC time>/`` of
    the dataset, with a ``manifest.json`` saying why (`_apply`). Where no episode table is left,
    they are rebuilt from the data files (`_rebuild_tables`). Metadata that points outside the
    dataset, or that does not match its files in a way an interrupted save cannot leave, is an
    error, and then nothing is changed.
    (The recorder's own roll-back after a failed save runs it with ``verify=False``: the episodes
    before were checked when the session began, or saved by it.)

    Returns what was found and done: ``episodes``, ``frames``, ``files`` (one entry per file:
    its ``path`` relative to `root`, ``action`` -- kept, moved aside, rebuilt or rewritten --,
    ``why``, and for the moved and rewritten ones ``to``, where it or its previous version now
    is, with its ``bytes`` and ``sha256``), ``moved`` (the paths moved aside), ``rebuilt`` (the
    episode tables rebuilt), ``quarantine`` (the folder, relative to `root`, or None),
    ``repaired`` (what was inconsistent, in words), ``decoded_frames``,
    ``metadata_lines_dropped`` and ``episodes_without_metadata`` (episodes saved by a version
    that wrote their line after LeRobot's files: no seed, they cannot be replayed)."""
    root = require_dataset(Path(root))
    s = _survey(root)
    try:
        q, done = _apply(root, s)
    except OSError as e:
        raise RecordingError(f"recover could not tidy {root}: {os_error_text(e)}. Nothing was deleted (what it had "
                             f"moved is in {root / QUARANTINE}, with its manifest); run it again once the folder is "
                             "writable and its disk has room") from e
    decoded = _verify(root, s) if verify else 0
    with_line = {i.get("episode_index") for i in read_episode_info(root)}
    files = [*_kept(root, s), *done]
    return {"episodes": len(s.episodes), "frames": s.frames, "files": files,
            "moved": [f["path"] for f in files if f["action"] == "moved aside"],
            "rebuilt": [f["path"] for f in files if f["action"] == "rebuilt"],
            "quarantine": _rel(root, q) if q is not None else None, "repaired": s.repairs,
            "decoded_frames": decoded, "metadata_lines_dropped": s.lines_dropped,
            "episodes_without_metadata": [k for k in range(len(s.episodes)) if k not in with_line]}
