"""Recorded datasets merged into one (`roboscope datasets merge`; the Ray recorder's shards), with
LeRobot's own `aggregate_datasets`.

LeRobot's merge keeps each source's data and video files as they are and re-indexes the episodes
in the order the sources are given. On top of it: the data files are written with the sources'
own parquet schema (LeRobot writes them back from pandas, which loses their Array2D columns:
``tick_commands``, the safety and assessment features), ``meta/stats.json`` is computed again
from the merged episode table (LeRobot aggregates the sources' files, whose ``index`` and
``episode_index`` each start at 0), our per-episode metadata (``meta/roboscope_episodes.jsonl``,
the seeds and labels) follows with each line's ``episode_index`` set to the merged dataset's,
and a converted dataset's ``meta/roboscope_actions.json`` is kept where every source has the
same one. The merge is written in a staging folder and moved to its place in one rename, so the
destination is either absent or complete; the sources are only read.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from roboscope_gym import library_patches
from roboscope_gym.dataset import durability
from roboscope_gym.dataset.durability import ACTIONS_META, RecordingError
from roboscope_gym.serialize import jsonable


def restate_stats(root: Path) -> None:
    """``meta/stats.json`` from the merged episode table's per-episode statistics, as `recover`
    computes it."""
    # deferred: pyarrow and LeRobot (~9 s) that `roboscope --help`, which imports the Ray recorder, does not need
    import pyarrow as pa
    import pyarrow.parquet as pq
    from lerobot.datasets.compute_stats import aggregate_stats
    from lerobot.datasets.io_utils import write_stats

    tables = [pq.read_table(p) for p in sorted((root / durability.EPISODES_DIR).glob("*/*.parquet"))]
    rows = pa.concat_tables(tables, promote_options="default").sort_by("episode_index").to_pylist()
    with durability.atomic_lerobot_metadata():
        write_stats(aggregate_stats(durability._episode_stats(rows)), root)


def _source_facts(src: Path) -> tuple[int, dict, str | None]:
    """(episodes, features, actions file text or None) of a finalized dataset at `src`."""
    info_file = src / "meta" / "info.json"
    if not info_file.is_file():
        raise RecordingError(f"{src} is not a LeRobot dataset (no meta/info.json); give folders that "
                             "`roboscope record` wrote")
    info = json.loads(info_file.read_text(encoding="utf-8"))
    if not list((src / durability.EPISODES_DIR).glob("*/*.parquet")):
        raise RecordingError(f"{src} has no episode table (meta/episodes): an unfinished recording; run "
                             f"`roboscope recover {src}` first")
    actions = src / ACTIONS_META
    return int(info["total_episodes"]), info["features"], actions.read_text(encoding="utf-8") if actions.exists() \
        else None


def merge_datasets(sources: list[Path], root: Path, repo_id: str, staging: Path) -> dict:
    """Merge the finalized datasets `sources` (in that order) into a new dataset at `root`;
    written under `staging` (removed first) and moved to `root` in one rename. Returns
    ``{"episodes", "frames", "sources": [(path, episodes), ...]}``. Sources with different
    features, or different action modes, are refused before anything is written."""
    # deferred: pyarrow and LeRobot (~9 s)
    import pyarrow.parquet as pq
    from lerobot.datasets.aggregate import aggregate_datasets

    sources = [Path(s) for s in sources]
    if not sources:
        raise RecordingError("nothing to merge: give one or more datasets")
    facts = [_source_facts(s) for s in sources]
    counts = [n for n, _, _ in facts]
    for s, (_, feats, actions) in zip(sources[1:], facts[1:], strict=True):
        if feats != facts[0][1]:
            diff = sorted(set(feats) ^ set(facts[0][1])) or sorted(k for k in feats if feats[k] != facts[0][1][k])
            raise RecordingError(f"{s} and {sources[0]} record different features ({', '.join(diff[:6])}): only "
                                 "recordings of the same task, cameras and action mode merge")
        if actions != facts[0][2]:
            raise RecordingError(f"{s} and {sources[0]} hold different action modes ({ACTIONS_META}): convert them "
                                 "to the same one first (`roboscope datasets convert-actions`)")
    merged = staging / "merged"
    shutil.rmtree(merged, ignore_errors=True)
    schema = pq.read_schema(next(iter(sorted((sources[0] / "data").rglob("*.parquet")))))
    with durability.episodes_in_memory(), durability.offline(staging), \
            library_patches.lerobot_aggregate_without_progress_bars(), \
            library_patches.lerobot_aggregate_writes_data_with_schema(schema):
        aggregate_datasets(repo_ids=[durability.default_repo_id(s) for s in sources], aggr_repo_id=repo_id,
                           roots=sources, aggr_root=merged, concatenate_videos=False, concatenate_data=False)
    restate_stats(merged)
    lines, offset = [], 0
    for src, n in zip(sources, counts, strict=True):
        for line in durability.read_episode_info(src):
            if 0 <= line["episode_index"] < n:
                lines.append(json.dumps(jsonable({**line, "episode_index": offset + line["episode_index"]}),
                                        allow_nan=False) + "\n")
        offset += n
    durability.write_atomic(merged / durability.EPISODE_META, "".join(lines))
    if facts[0][2] is not None:
        durability.write_atomic(merged / ACTIONS_META, facts[0][2])
    root.parent.mkdir(parents=True, exist_ok=True)
    os.rename(merged, root)
    info = json.loads((root / "meta" / "info.json").read_text(encoding="utf-8"))
    return {"episodes": int(info["total_episodes"]), "frames": int(info["total_frames"]),
            "sources": [(str(s), n) for s, n in zip(sources, counts, strict=True)]}
