"""`roboscope eval --ray` and `roboscope record --ray`: the same results as one process, a killed
worker's episode retried, clear errors without Ray or without a cluster.

One local Ray instance per module (it takes ~6 s to start); under pytest-xdist the module's tests
run in one process (their xdist_group), so one instance serves them all (two local instances side
by side also work)."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from roboscope_gym.cli import app
from roboscope_gym.distributed import PoolResult, RayOptions, RayUnavailable, check_reachable
from roboscope_gym.policies.evaluate import evaluate

pytestmark = [pytest.mark.ray, pytest.mark.xdist_group("ray")]

TASK = "target_touch"  # the fastest expert (the full episode is ~33 s of sim; cut at --episode-time)
EPISODE_S = 1.0
runner = CliRunner()


@pytest.fixture(scope="module")
def ray_instance():
    ray = pytest.importorskip("ray")
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="ERROR",
             object_store_memory=100 * 2**20)
    yield ray
    ray.shutdown()


def _cli(*args: str):
    return runner.invoke(app, list(args), catch_exceptions=False)


def _without_timing(res: dict) -> dict:
    return {k: v for k, v in res.items() if k not in ("steps_per_second", "ray")}


@pytest.mark.slow
def test_ray_eval_is_the_one_process_eval(ray_instance, tmp_path):
    one = evaluate(TASK, "expert", 4, seed=3, episode_time_s=EPISODE_S)
    r = _cli("eval", "-t", TASK, "-n", "4", "--seed", "3", "--episode-time", str(EPISODE_S), "--ray", "--workers", "2",
             "--out", str(tmp_path))
    assert r.exit_code == 0, r.output
    assert "no episode retried" in r.output and "Ray workers" in r.output
    (path,) = tmp_path.glob("eval_*.json")
    res = json.loads(path.read_text())
    assert res["ray"]["workers"] == 2 and res["ray"]["retried"] == []
    assert res.pop("episode_time_from") == "given"  # the command's: where its episode time came from
    assert _without_timing(res) == json.loads(json.dumps(_without_timing(one)))
    # each episode appended as it came back from its worker (in the order they finished)
    (log,) = tmp_path.glob("eval_*.episodes.jsonl")
    rows = [json.loads(x) for x in log.read_text().splitlines()]
    assert sorted(r["seed"] for r in rows if r["kind"] == "episode") == [3, 4, 5, 6] and rows[-1]["kind"] == "summary"
    assert [row["seed"] for row in res["episodes_detail"]] == [3, 4, 5, 6]


@pytest.mark.slow
def test_a_worker_killed_mid_episode_loses_only_that_episode_which_is_retried(ray_instance):
    from roboscope_gym.distributed import evaluate as distributed

    one = evaluate(TASK, "expert", 5, seed=0, episode_time_s=EPISODE_S)
    res = distributed.evaluate(TASK, "expert", 5, seed=0, episode_time_s=EPISODE_S,
                               options=RayOptions(workers=2, kill_episode=2))
    assert res["ray"]["retried"] == [2]
    assert res["ray"]["retry_text"] == "1 episode retried after a worker died (episode 2)"
    assert _without_timing(res) == _without_timing(one)


def _frames(root: Path) -> pa.Table:
    tables = [pq.read_table(p) for p in sorted((root / "data").rglob("*.parquet"))]
    return pa.concat_tables(tables).sort_by("index")


def _episode_table(root: Path) -> list[dict]:
    tables = [pq.read_table(p) for p in sorted((root / "meta" / "episodes").rglob("*.parquet"))]
    return pa.concat_tables(tables, promote_options="default").sort_by("episode_index").to_pylist()


def _same(a, b) -> bool:
    """Equal, NaN equal to NaN, and to null (LeRobot's merge writes the episode table through
    pandas, which stores a per-episode statistic's NaN as null)."""
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    nan = lambda v: v is None or (isinstance(v, float) and math.isnan(v))  # noqa: E731
    return (nan(a) and nan(b)) or a == b


@pytest.mark.slow
def test_ray_record_merges_into_the_one_process_dataset_after_a_killed_worker(ray_instance, tmp_path):
    from roboscope_gym.dataset.writer import open_dataset, read_episode_info

    common = ["record", "-t", TASK, "-d", "expert", "-n", "3", "--seed", "5", "--no-camera",
              "--episode-time", str(EPISODE_S)]
    one, ray = tmp_path / "one", tmp_path / "ray"
    assert _cli(*common, "--root", str(one)).exit_code == 0
    r = _cli(*common, "--root", str(ray), "--ray", "--workers", "2", "--ray-kill-episode", "1")
    assert r.exit_code == 0, r.output
    assert "1 episode retried after a worker died (episode 1)" in " ".join(r.output.split())
    assert not (tmp_path / ".ray.ray-shards").exists()  # the staging folder is gone

    # every frame's every column (state, action, tick commands, safety, indices) is the same
    a, b = _frames(one), _frames(ray)
    assert a.schema == b.schema and a.num_rows == b.num_rows == 3 * 25
    for col in a.column_names:
        x, y = a[col].to_pylist(), b[col].to_pylist()
        assert _same(x, y), col
    # LeRobot's episode table: lengths, tasks, frame ranges and each feature's per-episode statistics
    ea, eb = _episode_table(one), _episode_table(ray)
    assert len(ea) == len(eb) == 3
    for ra, rb in zip(ea, eb, strict=True):
        for key in ("episode_index", "length", "tasks", "dataset_from_index", "dataset_to_index"):
            assert ra[key] == rb[key], key
        for key in (k for k in ra if k.startswith("stats/") and not k.startswith(("stats/index/", "stats/task_index/"))):
            assert _same(ra[key], rb[key]) or np.allclose(np.array(ra[key], float), np.array(rb[key], float),
                                                         equal_nan=True), key
    # our per-episode lines: in episode order with their seeds, the same but for when they were recorded
    la, lb = read_episode_info(one), read_episode_info(ray)
    assert [x["seed"] for x in lb] == [5, 6, 7] and [x["episode_index"] for x in lb] == [0, 1, 2]
    strip = lambda lines: [{k: v for k, v in x.items() if k != "recorded_at"} for x in lines]  # noqa: E731
    assert strip(la) == strip(lb)
    # the dataset's statistics, and it loads with LeRobot's loader
    sa, sb = (json.loads((p / "meta" / "stats.json").read_text()) for p in (one, ray))
    assert sa.keys() == sb.keys()
    for feature in sa:
        for stat in sa[feature]:
            assert np.allclose(np.array(sa[feature][stat], float), np.array(sb[feature][stat], float),
                               rtol=1e-6, atol=1e-9, equal_nan=True), (feature, stat)
    ds, ref = open_dataset(ray), open_dataset(one)
    assert ds.meta.total_episodes == 3 and len(ds) == len(ref) == 75
    for i in (0, 30, 74):
        assert np.array_equal(ds[i]["observation.state"].numpy(), ref[i]["observation.state"].numpy())
        assert np.array_equal(ds[i]["action"].numpy(), ref[i]["action"].numpy())
        assert int(ds[i]["episode_index"]) == int(ref[i]["episode_index"])


def test_without_ray_the_error_says_how_to_install_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    r = _cli("eval", "-t", TASK, "-n", "1", "--ray")
    assert r.exit_code == 2
    out = " ".join(r.output.split())
    assert "pip install 'roboscope-gym[ray]'" in out and "uv sync --extra ray" in out


def test_an_unreachable_cluster_is_an_error_line_not_a_hang(tmp_path):
    r = _cli("eval", "-t", TASK, "-n", "1", "--ray-address", "127.0.0.1:9")
    assert r.exit_code == 2 and "no Ray cluster answers at 127.0.0.1:9" in " ".join(r.output.split())
    r = _cli("record", "-t", TASK, "-d", "expert", "--no-camera", "--root", str(tmp_path / "d"),
             "--ray-address", "not-an-address")
    assert r.exit_code == 2 and "give HOST:PORT" in " ".join(r.output.split())
    assert not (tmp_path / "d").exists()
    with pytest.raises(RayUnavailable, match="no Ray cluster"):
        check_reachable("ray://127.0.0.1:9")


def test_ray_options_are_refused_where_they_do_not_apply(tmp_path):
    r = _cli("eval", "-t", TASK, "-n", "1", "--workers", "2")
    assert r.exit_code == 2 and "--workers is for --ray" in r.output
    r = _cli("record", "-t", TASK, "-d", "terminal", "--root", str(tmp_path / "d"), "--ray")
    assert r.exit_code == 2 and "not a person" in " ".join(r.output.split())
    assert PoolResult(results=[], retried=[3, 1]).retry_text() == \
        "2 episodes retried after a worker died (episodes 1, 3)"
