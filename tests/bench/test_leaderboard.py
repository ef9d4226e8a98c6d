"""`roboscope benchmark` (roboscope_gym/bench/leaderboard.py): the held-out seed block, the shipped
checkpoints' size, a clear error for a bad checkpoint, a tiny run that writes the table and resumes,
and the docs page generated from the committed results."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from roboscope_gym.bench import leaderboard
from roboscope_gym.cli import app

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted(p for p in (ROOT / "policies" / "checkpoints").iterdir() if p.is_dir())
#: the most a shipped checkpoint may weigh (issue 28: a clone stays small)
MAX_CHECKPOINT_BYTES = 5 * 1024 * 1024
#: the documents that note seed ranges the checkpoints were selected or evaluated on
SEED_NOTES = [ROOT / "policies" / "README.md", ROOT / "docs" / "learning.md"]

runner = CliRunner()


def _block() -> tuple[int, int]:
    return leaderboard.BENCHMARK_SEED, leaderboard.BENCHMARK_SEED + leaderboard.MAX_EPISODES - 1


def _noted_ranges(text: str) -> list[tuple[int, int]]:
    """Seed ranges written out in prose: "seeds 2 000 000-2 000 019", "seeds 1 000 000 to 1 000 049",
    "seeds from 1 010 000" (taken as that seed and the 999 after it)."""
    num = r"\d{1,3}(?:[ ,_]\d{3})*"
    out = [(int(re.sub(r"\D", "", a)), int(re.sub(r"\D", "", b)))
           for a, b in re.findall(rf"seeds? ({num})\s*(?:-|–|to)\s*({num})", text)]
    out += [(int(re.sub(r"\D", "", a)), int(re.sub(r"\D", "", a)) + 999)
            for a in re.findall(rf"seeds? from ({num})", text)]
    return out


def test_every_shipped_checkpoint_records_its_evaluation_seeds():
    """The seed reader finds each shipped checkpoint's evaluation range (an empty reading would make
    the disjointness test below pass for nothing)."""
    assert SHIPPED, "no shipped checkpoint found under policies/checkpoints"
    for folder in SHIPPED:
        whats = {w for _, _, w in leaderboard.recorded_seeds(folder)}
        assert "evaluation" in whats, f"{folder.name}: no evaluation seeds read from its files"
    sac = {w: (a, b) for a, b, w in leaderboard.recorded_seeds(ROOT / "policies/checkpoints/sac_her_target_reach")}
    assert sac["evaluation"] == (1_010_000, 1_010_049)
    assert sac["learning curve"] == (1_000_000, 1_000_019)


def test_the_seed_block_is_disjoint_from_every_recorded_seed():
    """No benchmark episode reuses a seed a shipped checkpoint was trained, selected or evaluated on
    (its files' seeds, and the ranges policies/README.md and docs/learning.md note)."""
    lo, hi = _block()
    ranges = [(a, b, f"{f.name}: {w}") for f in SHIPPED for a, b, w in leaderboard.recorded_seeds(f)]
    noted = [(a, b, p.name) for p in SEED_NOTES for a, b in _noted_ranges(p.read_text())]
    assert any(a == 2_000_000 for a, _, _ in noted), "the README's selection seeds were not read"
    clash = [w for a, b, w in ranges + noted if a <= hi and lo <= b]
    assert not clash, f"the benchmark's seeds {lo}..{hi} overlap: {clash}"


@pytest.mark.parametrize("folder", SHIPPED, ids=[p.name for p in SHIPPED])
def test_shipped_checkpoints_stay_small(folder):
    size = sum(f.stat().st_size for f in folder.rglob("*") if f.is_file())
    assert size <= MAX_CHECKPOINT_BYTES, f"{folder.name} is {size / 2**20:.1f} MB; a shipped checkpoint stays <= 5 MB"


def test_a_bad_checkpoint_path_is_a_clear_error(tmp_path):
    missing = tmp_path / "nope"
    r = runner.invoke(app, ["benchmark", "--no-shipped", "--checkpoint", str(missing), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2, r.output
    assert "does not exist" in r.output and "nope" in r.output
    empty = tmp_path / "empty"
    empty.mkdir()
    r = runner.invoke(app, ["benchmark", "--no-shipped", "--checkpoint", str(empty), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "is no checkpoint" in r.output, r.output
    r = runner.invoke(app, ["benchmark", "--no-shipped", "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "no checkpoint to benchmark" in r.output, r.output
    assert not (tmp_path / "o").exists(), "nothing is written before the checkpoints are checked"


def test_every_shipped_checkpoint_becomes_a_row_with_its_task():
    rows = leaderboard.entries(leaderboard.discover(ROOT / "policies" / "checkpoints"))
    learned = {r.method: (r.task, r.task_kwargs, r.kind) for r in rows if r.kind != "reference"}
    expected = {"act_target_touch_25demos": ("target_touch", {}, "lerobot"),
                "sac_her_target_reach": ("target_reach", {}, "sb3"),
                "sac_trajectory_tracking": ("trajectory_tracking", {"arm": 0}, "sb3")}
    for name, what in expected.items():  # a checkpoint added later is a row too, not a failure here
        assert learned.get(name) == what, name
    for task in {t for t, _, _ in learned.values()}:
        refs = sorted(r.method for r in rows if r.task == task and r.kind == "reference")
        assert refs == sorted(leaderboard.REFERENCES), task


@pytest.mark.slow
def test_a_tiny_run_writes_the_table_and_resumes(tmp_path):
    """Two short episodes of one checkpoint and the zero-action reference: the JSON and Markdown
    tables, one JSON line per episode; a rerun after a lost episode runs only that one."""
    out = tmp_path / "bench"
    args = ["benchmark", "--no-shipped", "--checkpoint", str(ROOT / "policies/checkpoints/sac_her_target_reach"),
            "--episodes", "2", "--episode-time", "0.4", "--references", "zero", "--out", str(out)]
    r = runner.invoke(app, args)
    assert r.exit_code == 0, r.output
    doc = json.loads((out / "leaderboard.json").read_text())
    assert [row["method"] for row in doc["rows"]] == ["sac_her_target_reach", "zero"]
    for row in doc["rows"]:
        assert row["episodes"] == 2 and row["seeds"] == [leaderboard.BENCHMARK_SEED, leaderboard.BENCHMARK_SEED + 1]
        assert row["mean_time_s"] <= 0.4 + 1e-9
        assert 0 <= row["success_ci95"][0] <= row["success_rate"] <= row["success_ci95"][1] <= 1
    md = (out / "leaderboard.md").read_text()
    assert "| **sac_her_target_reach** (SB3) | " in md and "| zero | 0/2: 0 % (0–66 %) |" in md
    assert "cut off at 0.4 s" in md
    log = out / "episodes" / "target_reach__zero.jsonl"
    lines = log.read_text().splitlines()
    assert [json.loads(x)["kind"] for x in lines] == ["start", "episode", "episode"]
    log.write_text("\n".join(lines[:2]) + "\n" + lines[2][:10])  # killed while writing the second episode
    r = runner.invoke(app, args)
    assert r.exit_code == 0, r.output
    again = {row["method"]: row for row in json.loads((out / "leaderboard.json").read_text())["rows"]}
    assert again["zero"]["episodes_resumed"] == 1 and again["zero"]["episodes"] == 2
    assert again["sac_her_target_reach"]["episodes_resumed"] == 2
    assert again["zero"]["mean_time_s"] == doc["rows"][1]["mean_time_s"]


def test_the_docs_page_is_made_from_the_committed_results():
    sys.path.insert(0, str(ROOT / "docs" / "hooks"))
    import docs_leaderboard

    doc = json.loads(docs_leaderboard.JSON.read_text())
    page = docs_leaderboard.page()
    for row in doc["rows"]:
        assert f"| {leaderboard.cells(row)[0]} | " in page
        assert " | ".join(leaderboard.cells(row)) in page
    assert "OTHER tasks" in page and "Not comparable" in page
    assert f"{leaderboard.BENCHMARK_SEED:,}".replace(",", " ") in page
    assert "cannot be read" in docs_leaderboard.page(ROOT / "no-such-file.json")


def test_a_checkpoint_runs_in_the_action_mode_eval_reads_for_it(monkeypatch, tmp_path):
    """The benchmark makes each checkpoint's agent through `roboscope eval`'s `make_agent`, which
    runs a checkpoint in the mode it was trained on (`resolve_action_mode`: tested in
    tests/policies), and its episode files' header names that mode, so a resumed row whose
    checkpoint now says another mode is run again."""
    from roboscope_gym.policies import evaluate

    calls = []
    monkeypatch.setattr(evaluate, "resolve_action_mode",
                        lambda policy, *a, **k: {"action_mode": "absolute", "delta_horizon": None})
    monkeypatch.setattr(evaluate, "make_agent", lambda *a: calls.append(a) or (None, None, lambda: None))
    entry = leaderboard.Entry("target_touch", {}, "ckpt", "some/ckpt", "lerobot")
    leaderboard._agent(entry, 1)
    assert calls == [("target_touch", "some/ckpt", {}, 1)]  # no mode of its own: eval's
    assert leaderboard._header(entry, 5_000_000, None)["action_mode"] == "absolute"
    ref = leaderboard.Entry("target_touch", {}, "zero", "zero", "reference")
    assert leaderboard._header(ref, 5_000_000, None)["action_mode"] == "rate"
    # episodes run in rate mode are not resumed into a row that now runs in absolute mode
    now = leaderboard._header(entry, 5_000_000, None)
    f = tmp_path / "row.jsonl"
    f.write_text(json.dumps(now | {"action_mode": "rate"}) + "\n" + json.dumps({"kind": "episode", "seed": 5_000_000})
                 + "\n")
    assert leaderboard.read_done(f, now) == {}
    f.write_text(json.dumps(now) + "\n" + json.dumps({"kind": "episode", "seed": 5_000_000}) + "\n")
    assert set(leaderboard.read_done(f, now)) == {5_000_000}


def test_episodes_of_other_code_or_other_weights_are_not_resumed(tmp_path, monkeypatch):
    """The episode file's header carries a fingerprint of the package's code (and the libraries'
    versions) and of the checkpoint's files: episodes run before the expert, a task or the weights
    changed are run again, not mixed into the row."""
    ckpt = tmp_path / "ckpt"
    ckpt.mkdir()
    for f in ("config.json", "roboscope.json"):
        (ckpt / f).write_bytes((ROOT / "policies/checkpoints/act_target_touch_dart50" / f).read_bytes())
    entry = leaderboard.Entry("target_touch", {}, "ckpt", str(ckpt), "lerobot")
    before = leaderboard._header(entry, 5_000_000, None)
    assert len(before["code"]) == 16 and before["files"] == leaderboard.files_fingerprint(ckpt)
    row = tmp_path / "row.jsonl"
    row.write_text(json.dumps(before) + "\n" + json.dumps({"kind": "episode", "seed": 5_000_000}) + "\n")
    assert set(leaderboard.read_done(row, before)) == {5_000_000}
    (ckpt / "model.safetensors").write_bytes(b"retrained")  # the same folder, other weights
    assert leaderboard.read_done(row, leaderboard._header(entry, 5_000_000, None)) == {}
    (ckpt / "model.safetensors").unlink()
    monkeypatch.setattr(leaderboard, "code_fingerprint", lambda: "0" * 16)  # the code changed
    assert leaderboard.read_done(row, leaderboard._header(entry, 5_000_000, None)) == {}
    monkeypatch.undo()
    assert set(leaderboard.read_done(row, leaderboard._header(entry, 5_000_000, None))) == {5_000_000}
    ref = leaderboard.Entry("target_touch", {}, "expert", "expert", "reference")
    assert leaderboard._header(ref, 5_000_000, None)["files"] is None


def _hook():
    """The docs' leaderboard hook (docs/hooks/docs_leaderboard.py), imported as the build does."""
    sys.path.insert(0, str(ROOT / "docs" / "hooks"))
    import docs_leaderboard

    return docs_leaderboard


def _run_by_the_tables_protocol(doc: dict, command: str, commit: str, rows: list[dict]) -> dict:
    """A `roboscope benchmark` result of `rows` with the committed table's seeds, episodes and cut-off."""
    return {k: doc[k] for k in ("episodes", "seeds", "benchmark_seed", "episode_time_s")} | {
        "command": command, "commit": commit, "date": "2026-12-25", "wall_s": 600.0,
        "load_average": [2.0, 2.0, 2.0], "rows": rows}


def _page_of(docs_leaderboard, doc: dict) -> str:
    """The leaderboard page the docs build renders from `doc`."""
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "lb.json"
        f.write_text(json.dumps(doc))
        return docs_leaderboard.page(f)


def test_a_tasks_rows_run_again_replace_its_old_ones_and_the_page_says_so():
    docs_leaderboard = _hook()
    doc = json.loads(docs_leaderboard.JSON.read_text())
    task = doc["rows"][0]["task"]
    rerun = _run_by_the_tables_protocol(doc, "roboscope benchmark --no-shipped --checkpoint X", "abc", [
        dict(doc["rows"][0], method="new_policy"), dict(doc["rows"][0], method="expert", successes=49)])
    out = docs_leaderboard.update_rows(doc, rerun, task, "the expert changed")
    assert [r["method"] for r in out["rows"] if r["task"] == task] == ["new_policy", "expert"]
    others = [r for r in doc["rows"] if r["task"] != task]
    assert [r for r in out["rows"] if r["task"] != task] == others  # the other tasks' rows as they were
    assert out["updates"][-1]["methods"] == ["new_policy", "expert"] and out["updates"][-1]["commit"] == "abc"
    page = _page_of(docs_leaderboard, out)
    assert f"The {task} rows (new_policy, expert) were run again" in page and "the expert changed" in page
    with pytest.raises(ValueError, match="protocol differs"):
        docs_leaderboard.update_rows(doc, rerun | {"episodes": 10}, task, "x")
    with pytest.raises(ValueError, match="has no nowhere row"):
        docs_leaderboard.update_rows(doc, rerun, "nowhere", "x")


def test_a_checkpoint_shipped_later_is_added_beside_its_tasks_rows_and_the_page_says_so():
    docs_leaderboard = _hook()
    doc = json.loads(docs_leaderboard.JSON.read_text())
    first = doc["rows"][0]
    task_rows = [r for r in doc["rows"] if r["task"] == first["task"] and r["task_kwargs"] == first["task_kwargs"]]
    run = _run_by_the_tables_protocol(doc, "roboscope benchmark --no-shipped --checkpoint Y --references ''", "def",
                                      [dict(first, method="later_policy", successes=48)])
    out = docs_leaderboard.add_rows(doc, run, "shipped after the table")
    at = [r["method"] for r in out["rows"]].index("later_policy")
    assert at == doc["rows"].index(task_rows[-1]) + 1  # right after its task's rows
    assert [r for r in out["rows"] if r["method"] != "later_policy"] == doc["rows"]  # nothing else moved or changed
    page = _page_of(docs_leaderboard, out)
    assert f"The {first['task']} rows (later_policy) were added" in page and "shipped after the table" in page
    with pytest.raises(ValueError, match="already has"):
        docs_leaderboard.add_rows(doc, run | {"rows": [first]}, "x")
    with pytest.raises(ValueError, match="protocol differs"):
        docs_leaderboard.add_rows(doc, run | {"episode_time_s": 1.0}, "x")
