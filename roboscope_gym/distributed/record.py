"""`roboscope record --device expert|policy --ray`: demonstrations recorded on Ray workers, one
LeRobot dataset per episode (a shard), merged with LeRobot's own `aggregate_datasets`.

Each episode k is recorded by `recording.session.record_session`, the recorder of the
one-process path, with one episode and seed ``seed + k``, into a fresh dataset in the worker's
temporary folder. When that session returns, the shard is finalized (LeRobot's files closed, its
episode table written); the worker packs it into a tar archive and returns it as the task's
result, so the workers need no disk shared with the driver. The driver unpacks the shards as
they come, in a staging folder beside ``--root`` (``.<name>.ray-shards``), and when every episode
is in, merges them in episode order with `aggregate_datasets` (each shard's data and video files
kept as they are, one per episode, as the one-process recorder writes them) and writes our
per-episode metadata (``meta/roboscope_episodes.jsonl``, each line's ``episode_index`` set to
the merged dataset's); then moves the merged dataset to ``--root`` in one rename.

The trade-off, one shard per episode: a worker killed mid-episode loses only its unfinished
shard, never a finalized one (a shard is finalized before it leaves the worker, and the driver
only ever reads finalized shards); the episode is recorded again from its start by a fresh
worker. The price is LeRobot's per-dataset overhead once per episode (creating and finalizing a
dataset, a tar of its files through Ray's object store, the merge's copy), small against an
episode's simulation. A shard per worker holding many episodes would cost less but could be
left half-written by a kill (`dataset.durability` says what `recover` would then do); this
path never has to recover anything. A dead worker's unfinished shard stays in that machine's
temporary folder (``roboscope-shard-*``) until its temp folder is cleaned. The driver dying
loses the run (the staging folder is removed by the next run into the same ``--root``).
"""

from __future__ import annotations

import dataclasses
import io
import shutil
import tarfile
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

from roboscope_gym.dataset.merge import merge_datasets
from roboscope_gym.distributed import PoolResult, RayOptions, kill_hook, ray_session, run_pool

if TYPE_CHECKING:
    from roboscope_gym.envs.base import RoboScopeEnv
    from roboscope_gym.teleop.device import InputDevice


def shard_name(index: int) -> str:
    return f"episode_{index:06d}"


class RecordWorker:
    """A Ray actor's state: one env and one device (the expert, or a loaded policy), built by
    `ready`; each episode a new shard."""

    def __init__(self, cfg, device: str, policy_path: str | None, kill_episode: int | None = None):
        self.cfg, self.device, self.policy_path, self.kill_episode = cfg, device, policy_path, kill_episode
        self.env: RoboScopeEnv | None = None
        self.dev: InputDevice | None = None

    def ready(self) -> None:
        """Build the env and the device, and import what recording needs (LeRobot: seconds)."""
        # deferred: LeRobot (~9 s) and the recorder (MuJoCo, numba: ~2 s), loaded in the worker before the first
        # episode is timed; `roboscope --help`, which imports this module, needs neither
        import lerobot.datasets.lerobot_dataset  # noqa: F401

        from roboscope_gym.recording.session import make_env, open_device

        if self.env is None:
            self.env = make_env(self.cfg)
            self.dev = open_device(self.device, self.env, None,
                                   None if self.policy_path is None else Path(self.policy_path))

    def run(self, index: int, seed: int, attempt: int) -> dict:
        from roboscope_gym.recording.session import record_session  # deferred: the recorder, as in ready

        self.ready()
        assert self.dev is not None
        tmp = Path(tempfile.mkdtemp(prefix="roboscope-shard-"))
        try:
            shard = tmp / shard_name(index)
            cfg = dataclasses.replace(self.cfg, root=shard, seed=seed, episodes=1, resume=False,
                                      repo_id=f"local/{shard_name(index)}")
            summary = record_session(cfg, self.dev, env=self.env,
                                     on_frame=kill_hook(self.kill_episode, index, attempt))
            return {"tar": _pack(shard), "episodes": summary["episodes"], "wall_s": summary["wall_s"]}
        finally:
            shutil.rmtree(tmp, ignore_errors=True)


def _pack(folder: Path) -> bytes:
    """`folder` as an uncompressed tar archive (its parquet and mp4 files are compressed already)."""
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w") as tar:
        tar.add(folder, arcname=folder.name)
    return buf.getvalue()


def _unpack(data: bytes, into: Path) -> Path:
    """A shard from `_pack` under `into`; returns its folder."""
    with tarfile.open(fileobj=io.BytesIO(data), mode="r") as tar:
        names = {m.name.split("/", 1)[0] for m in tar.getmembers()}
        tar.extractall(into, filter="data")
    (name,) = names
    return into / name


def staging_folder(root: Path) -> Path:
    """Where a Ray recording into `root` keeps its shards until they are merged."""
    return root.parent / f".{root.name}.ray-shards"


def merge_shards(shards: list[Path], root: Path, repo_id: str, staging: Path) -> None:
    """Merge the finalized shards (one episode each, in episode order) into a new dataset at
    `root` (`dataset.merge.merge_datasets`: LeRobot's `aggregate_datasets` plus our metadata
    lines); written under `staging` and moved to `root` in one rename, so `root` is either absent
    or complete."""
    merge_datasets(shards, root, repo_id, staging)


def record(cfg, device: str, policy_path: Path | None = None, options: RayOptions | None = None,
           on_episode=None) -> dict:
    """Record `cfg.episodes` episodes (seeds ``cfg.seed + k``) of `device` ("expert" or "policy")
    into a new dataset at `cfg.root`, on Ray workers; `on_episode(k, info)` is called as each
    comes back (in completion order; `info` an `EpisodeInfo` with the merged dataset's index).
    Returns `record_session`'s summary (the episodes in order) with a ``ray`` entry."""
    # deferred: the writer pulls in MuJoCo and numba (~1 s) that `roboscope --help`, which imports this module,
    # does not need
    from roboscope_gym.dataset.writer import EpisodeInfo, check_destination

    options = options or RayOptions()
    root = Path(cfg.root)
    check_destination(root)
    if cfg.resume:
        raise ValueError("--ray records into a new dataset: --resume is for one process")
    staging = staging_folder(root)
    shutil.rmtree(staging, ignore_errors=True)  # a driver that died before merging left it; it is nothing else's
    staging.mkdir(parents=True)
    t0 = time.perf_counter()
    shards: dict[int, Path] = {}

    def arrived(k: int, result: dict) -> None:
        shards[k] = _unpack(result.pop("tar"), staging)  # unpacked at once: the driver holds no archives
        if on_episode is not None:
            on_episode(k, EpisodeInfo(**{**result["episodes"][0], "episode_index": k}))

    base = dataclasses.replace(cfg, root=staging / "worker", episodes=1, resume=False)
    seeds = [cfg.seed + k for k in range(cfg.episodes)]
    try:
        with ray_session(options) as workers:
            pool: PoolResult = run_pool(RecordWorker, (base, device, None if policy_path is None else str(policy_path),
                                                       options.kill_episode), seeds, workers, on_result=arrived)
        merge_shards([shards[k] for k in range(cfg.episodes)], root, cfg.dataset_repo_id, staging)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    episodes = [{**r["episodes"][0], "episode_index": k} for k, r in enumerate(pool.results)]
    return {"root": str(root), "repo_id": cfg.dataset_repo_id, "episodes": episodes, "stopped": False,
            "wall_s": time.perf_counter() - t0,
            "ray": {"address": options.address or "local", "workers": pool.workers, "retried": pool.retried,
                    "retry_text": pool.retry_text(), "episodes_wall_s": pool.wall_s}}
