"""`roboscope datasets make` (the standard demonstration datasets, deterministic, with a card) and
`roboscope datasets merge` (recordings into one, with their metadata)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from roboscope_gym.cli import app
from roboscope_gym.dataset.durability import read_episode_info
from roboscope_gym.recording.standard import RECIPE_META, Recipe
from roboscope_gym.dataset.writer import RecordingError, open_dataset

pytestmark = pytest.mark.xdist_group("datasets_make")  # the module's two makes are shared

#: two short episodes of the reach with DART (its standard noise): enough to show the frames repeat
ARGS = ["TargetTouch-v1", "--episodes", "2", "--episode-time", "1.2"]


def _make(out: Path, *extra: str):
    return CliRunner().invoke(app, ["datasets", "make", *ARGS, *extra, "--out", str(out)])


@pytest.fixture(scope="module")
def made(tmp_path_factory) -> tuple[Path, Path]:
    base = tmp_path_factory.mktemp("make")
    for name in ("a", "b"):
        res = _make(base / name)
        assert res.exit_code == 0, res.output
    return base / "a", base / "b"


def _data(root: Path):
    files = sorted((root / "data").rglob("*.parquet"))
    assert files
    return [pq.read_table(f) for f in files]


def _same_frames(a: Path, b: Path) -> None:
    ta, tb = _data(a), _data(b)
    assert len(ta) == len(tb)
    for x, y in zip(ta, tb, strict=True):
        assert x.schema == y.schema and x.num_rows == y.num_rows
        for c in x.column_names:  # every column of every frame, value for value (the safety values' NaN too)
            np.testing.assert_array_equal(np.asarray(x[c].to_pylist(), float), np.asarray(y[c].to_pylist(), float),
                                          err_msg=c)


def test_make_writes_the_same_frames_twice_and_a_card_that_says_how(made):
    a, b = made
    _same_frames(a, b)
    assert (a / "meta" / "stats.json").read_text() == (b / "meta" / "stats.json").read_text()
    card = (a / "README.md").read_text()
    assert card == (b / "README.md").read_text()  # nothing in it differs between two makes: no date, no path
    assert str(a) not in card and "/tmp" not in card
    assert "uv run roboscope datasets make TargetTouch-v1 --episodes 2 --episode-time 1.2" in card
    assert "noise of 0.3" in card and "seeds 0 to 1" in card and "license: apache-2.0" in card
    recipe = json.loads((a / RECIPE_META).read_text())
    assert recipe["recipe"]["dart"] == 0.3 and recipe["episodes"] == 2
    # the labels say DART; the actions the expert's, executed with noise
    info = read_episode_info(a)
    assert [i["seed"] for i in info] == [0, 1] and info[0]["labels"]["dart_sigma"] == 0.3
    ds = open_dataset(a)
    assert ds.meta.total_episodes == 2 and ds.meta.total_frames == 60
    rows = ds.hf_dataset.with_format("numpy")[:]
    executed = np.stack(rows["tick_commands"])[:, 0, :10]
    assert np.abs(executed - np.stack(rows["action"])).max() > 0.05


def test_make_is_the_recorders_expert_with_dart(made, tmp_path):
    """The standard TargetTouch dataset is what `roboscope record --device expert --dart 0.3
    --no-camera` records (the README's CPU recipe and the shipped checkpoint's recording)."""
    a, _ = made
    rec = tmp_path / "rec"
    res = CliRunner().invoke(app, ["record", "--task", "TargetTouch-v1", "--device", "expert", "--episodes", "2",
                                   "--episode-time", "1.2", "--no-camera", "--dart", "0.3", "--root", str(rec)])
    assert res.exit_code == 0, res.output
    _same_frames(a, rec)


def test_make_refuses_a_folder_in_use_and_names_its_default(made, tmp_path):
    a, _ = made
    before = sorted(p.relative_to(a) for p in a.rglob("*"))
    res = _make(a)
    assert res.exit_code != 0 and "not empty" in res.output
    assert sorted(p.relative_to(a) for p in a.rglob("*")) == before  # nothing written, nothing removed
    res = CliRunner().invoke(app, ["datasets", "make", "TargetTouch-v1", "--task-kwargs", '{"colour": 1}'])
    assert res.exit_code != 0 and "colour" in res.output
    assert Recipe("TargetTouch-v1", 50, dart=0.3).name() == "targettouch_expert_dart03_state_50ep"
    assert Recipe("PegTransfer-v1", 100, cameras=("endoscope",),
                  task_kwargs={"n_objects": 1, "round_trip": False}).name() == \
        "pegtransfer_expert_n_objects1_round_tripf_endoscope_100ep"
    assert Recipe("PegTransfer-v1", 10).command().endswith("PegTransfer-v1 --episodes 10")


def test_merge_keeps_every_episode_with_its_seed_and_labels(made, tmp_path):
    a, b = made
    other = tmp_path / "seeded"
    assert _make(other, "--seed", "5", "--dart", "0").exit_code == 0
    out = tmp_path / "merged"
    kept = {p: p.read_bytes() for p in a.rglob("*") if p.is_file()}
    res = CliRunner().invoke(app, ["datasets", "merge", str(a), str(other), "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "4 episode(s), 120 frames" in " ".join(res.output.split())
    assert not (tmp_path / ".merged.merging").exists()
    info = read_episode_info(out)
    assert [(i["episode_index"], i["seed"]) for i in info] == [(0, 0), (1, 1), (2, 5), (3, 6)]
    assert "dart_sigma" in info[0]["labels"] and "dart_sigma" not in (info[2].get("labels") or {})
    ds = open_dataset(out)
    rows = ds.hf_dataset.with_format("numpy")[:]
    assert sorted(set(rows["episode_index"].tolist())) == [0, 1, 2, 3]
    src = open_dataset(other).hf_dataset.with_format("numpy")[:]
    np.testing.assert_array_equal(np.stack(rows["action"])[60:], np.stack(src["action"]))
    np.testing.assert_array_equal(np.stack(rows["tick_commands"])[60:], np.stack(src["tick_commands"]))
    allx = np.concatenate([np.stack(open_dataset(p).hf_dataset.with_format("numpy")[:]["action"]) for p in (a, other)])
    assert np.allclose(ds.meta.stats["action"]["mean"], allx.mean(axis=0), atol=1e-6)  # statistics of all four
    # the sources are read only; a second merge into the same folder is refused, and so is a mix
    assert {p: p.read_bytes() for p in a.rglob("*") if p.is_file()} == kept
    res = CliRunner().invoke(app, ["datasets", "merge", str(a), str(b), "--out", str(out)])
    assert res.exit_code != 0 and "exists" in res.output
    res = CliRunner().invoke(app, ["datasets", "merge", str(a), str(tmp_path / "nothing"), "--out",
                                   str(tmp_path / "m2")])
    assert res.exit_code != 0 and "not a LeRobot dataset" in res.output and not (tmp_path / "m2").exists()


def test_merge_refuses_recordings_of_different_features(made, tmp_path):
    from roboscope_gym.dataset.merge import merge_datasets

    a, _ = made
    cam = tmp_path / "cam"
    assert _make(cam, "--camera", "endoscope", "--episodes", "1").exit_code == 0
    with pytest.raises(RecordingError, match=r"different features.*observation\.images\.endoscope"):
        merge_datasets([a, cam], tmp_path / "m", "local/m", tmp_path / "staging")
    assert not (tmp_path / "m").exists()
