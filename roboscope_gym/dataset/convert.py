"""A recorded dataset's actions in another action mode (`RoboScopeEnv(action_mode=...)`).

Every recording stores the tools' commanded targets in port coordinates at each frame's
observation (``tool.target``) and after its step (``tool.next_target``), besides the rate action it
was recorded with (``action``). From them, with nothing simulated again:

- ``absolute``: ``action[t] = tool.next_target[t]``, the targets the step ended on;
- ``delta`` with horizon H >= 1: ``action[t] = tool.next_target[t] - tool.target[r]``, where
  ``r = (t // H) * H`` is the frame at whose observation the reference was taken (what an env with
  ``action_mode="delta", delta_horizon=H`` measures its actions from: the reference moves to the
  targets at every H-th step after reset); H = 0: relative to the episode's first frame
  (``tool.target[0]``, the targets at reset), as an env with ``delta_horizon=0`` that nobody
  calls `set_action_reference` on.

The new dataset is written with LeRobot's dataset tools (`lerobot.datasets.dataset_tools.
modify_features`: the parquet data with its chunking, the videos copied as they are, the episode
table), in two passes (LeRobot adds no feature that exists, so ``action`` is first renamed): the
rate action is kept as ``tool.rate_action`` (a name LeRobot's policies do not take as an input or
an output), the new one is ``action`` with the port coordinates' names, and the statistics are
computed again (`recompute_stats`). Our per-episode metadata (``meta/roboscope_episodes.jsonl``:
the seeds) is copied, and ``meta/roboscope_actions.json`` says the mode and the horizon. The
per-episode statistics in LeRobot's episode table are the source's (LeRobot's tools copy them);
``meta/stats.json``, which training normalises with, is recomputed.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from roboscope_gym.dataset import durability
from roboscope_gym.dataset.durability import ACTIONS_META, EPISODE_META, RecordingError
from roboscope_gym.dataset.writer import TOOL_FEATURES, check_destination, open_dataset
from roboscope_gym.rcm.action import ACTION_DIM, ACTION_MODES, TARGET_NAMES

#: where a converted dataset keeps the rate action it was recorded with
RATE_FEATURE = "tool.rate_action"


def action_mode_of(root: Path) -> dict:
    """{"action_mode": ..., "delta_horizon": ...} of the dataset at `root` (a recording: "rate")."""
    p = Path(root) / ACTIONS_META
    if not p.exists():
        return {"action_mode": "rate", "delta_horizon": 0}
    return json.loads(p.read_text(encoding="utf-8"))


def converted_actions(target: np.ndarray, next_target: np.ndarray, to: str, horizon: int = 1) -> np.ndarray:
    """(T, 10) one episode's actions in mode `to` ("absolute" or "delta") from its ``tool.target``
    and ``tool.next_target`` columns (T, 10 each); see the module docstring."""
    target, next_target = np.asarray(target, np.float64), np.asarray(next_target, np.float64)
    if to == "absolute":
        return next_target.copy()
    if to != "delta":
        raise ValueError(f"unknown action mode {to!r} to convert to; choose absolute or delta (a recording's actions "
                         "are already rates)")
    if horizon < 0:
        raise ValueError(f"the delta horizon is a number of steps >= 0, got {horizon}")
    t = np.arange(len(target))
    ref = np.zeros_like(t) if horizon == 0 else (t // horizon) * horizon
    return next_target - target[ref]


def convert_actions(src: Path, to: str, out: Path, horizon: int = 1) -> dict:
    """Write the dataset at `src` (a recording, rate actions) to `out` with its actions in mode `to`
    (see the module docstring); returns a summary. `out` must not exist."""
    # deferred: LeRobot's dataset tools import torch and LeRobot (~9 s)
    from lerobot.datasets.dataset_tools import modify_features, recompute_stats

    src, out = Path(src), Path(out)
    if to not in ACTION_MODES or to == "rate":
        raise ValueError(f"unknown action mode {to!r} to convert to; choose one of "
                         f"{[m for m in ACTION_MODES if m != 'rate']}")
    if to == "delta" and (not isinstance(horizon, int) or horizon < 0):
        raise ValueError(f"--horizon must be a whole number of steps >= 0, got {horizon!r}")
    was = action_mode_of(src)["action_mode"]
    if was != "rate":
        raise RecordingError(f"{src} holds {was} actions already (converted); convert the recording it came from")
    check_destination(out)
    ds = open_dataset(src)
    missing = [f for f in TOOL_FEATURES if f not in ds.meta.features]
    if missing:
        raise RecordingError(f"{src} has no {', '.join(missing)}: it was recorded before the tool targets were stored "
                             "with every frame, and its actions cannot be converted; record it again")
    columns = ds.hf_dataset.with_format("numpy").select_columns(["episode_index", *TOOL_FEATURES[::2], "action"])[:]
    episodes = np.asarray(columns["episode_index"])
    per: dict[int, np.ndarray] = {}
    rate: dict[int, np.ndarray] = {}
    for e in np.unique(episodes):
        rows = np.flatnonzero(episodes == e)  # frames of an episode are stored in order
        per[int(e)] = converted_actions(np.stack(columns["tool.target"][rows]),
                                        np.stack(columns["tool.next_target"][rows]), to, horizon).astype(np.float32)
        rate[int(e)] = np.stack(columns["action"][rows]).astype(np.float32)
    rate_info = dict(ds.meta.features["action"])
    action_info = {"dtype": "float32", "shape": (ACTION_DIM,), "names": list(TARGET_NAMES)}
    tmp = out.parent / f".{out.name}.converting"
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        with durability.offline(src):
            first = modify_features(ds, add_features={RATE_FEATURE: (_in_file_order(src, rate), rate_info)},
                                    remove_features=["action"], output_dir=tmp, repo_id=f"local/{out.name}")
            new = modify_features(first, add_features={"action": (_in_file_order(tmp, per), action_info)},
                                  output_dir=out, repo_id=f"local/{out.name}")
            recompute_stats(new)
        shutil.copy(src / EPISODE_META, out / EPISODE_META)
        (out / ACTIONS_META).write_text(json.dumps({"action_mode": to, "delta_horizon": horizon if to == "delta" else 0,
                                                    "source": src.name}, indent=1) + "\n", encoding="utf-8")
    except BaseException:
        shutil.rmtree(out, ignore_errors=True)
        raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return {"source": str(src), "out": str(out), "action_mode": to, "delta_horizon": horizon if to == "delta" else 0,
            "episodes": len(per), "frames": int(sum(len(v) for v in per.values()))}


def _in_file_order(root: Path, per_episode: dict[int, np.ndarray]) -> np.ndarray:
    """`per_episode`'s rows (episode -> frames x n) in the order LeRobot's `modify_features` walks
    the dataset's frames (its data files sorted by name, each file's rows in order), matched by
    each row's episode and frame index, which are read from the files."""
    import pyarrow.parquet as pq  # deferred: pyarrow, as LeRobot's tools are

    rows = []
    for path in sorted((Path(root) / "data").glob("*/*.parquet")):
        t = pq.read_table(path, columns=["episode_index", "frame_index"])
        for e, i in zip(t["episode_index"].to_numpy(), t["frame_index"].to_numpy(), strict=True):
            rows.append(per_episode[int(e)][int(i)])
    return np.stack(rows)
