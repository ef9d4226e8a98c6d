"""Notes on saved episodes (`durability.append_note`, `read_notes`): appended, never rewriting what
a save wrote, surviving a line cut off by a kill, refused for an episode that is not saved."""

from __future__ import annotations

import json
import os

import pytest

from roboscope_gym.dataset.durability import (
    EPISODE_META,
    NOTES,
    QUESTIONNAIRES,
    RecordingError,
    append_note,
    append_questionnaire,
    read_notes,
    read_questionnaires,
)


def _dataset(root, n):
    (root / "meta").mkdir(parents=True)
    (root / "meta" / "info.json").write_text("{}")
    (root / EPISODE_META).write_text("".join(json.dumps({"episode_index": k, "seed": k}) + "\n" for k in range(n)))
    return root


def test_notes_are_appended_per_episode_and_the_saved_lines_are_never_rewritten(tmp_path):
    root = _dataset(tmp_path / "ds", 2)
    meta = root / EPISODE_META
    before, stat = meta.read_bytes(), meta.stat()
    append_note(root, {"episode_index": 1, "text": "good economy of motion", "by": "instructor"})
    append_note(root, {"episode_index": 0, "text": "dropped the second peg", "by": "supervisor"})
    append_note(root, {"episode_index": 1, "text": "ünïcode kept", "by": "instructor"})
    assert meta.read_bytes() == before and meta.stat().st_mtime_ns == stat.st_mtime_ns and meta.stat().st_ino == stat.st_ino
    notes = read_notes(root)
    assert [n["text"] for n in notes[1]] == ["good economy of motion", "ünïcode kept"]
    assert [n["by"] for n in notes[0]] == ["supervisor"]
    ino = (root / NOTES).stat().st_ino
    append_note(root, {"episode_index": 0, "text": "third"})
    assert (root / NOTES).stat().st_ino == ino  # appended to, not replaced
    assert len((root / NOTES).read_text(encoding="utf-8").splitlines()) == 4


def test_a_line_cut_off_by_a_kill_is_skipped_and_the_next_note_starts_a_line_of_its_own(tmp_path):
    root = _dataset(tmp_path / "ds", 1)
    append_note(root, {"episode_index": 0, "text": "kept"})
    with open(root / NOTES, "a", encoding="utf-8") as f:  # what a kill mid-write leaves
        f.write('{"episode_index": 0, "text": "cut of')
    assert [n["text"] for n in read_notes(root)[0]] == ["kept"]
    append_note(root, {"episode_index": 0, "text": "after the kill"})
    assert [n["text"] for n in read_notes(root)[0]] == ["kept", "after the kill"]


@pytest.mark.parametrize("note, why", [
    ({"episode_index": 2, "text": "x"}, "episode 2 is not saved"),
    ({"episode_index": -1, "text": "x"}, "episode_index"),
    ({"episode_index": True, "text": "x"}, "episode_index"),
    ({"episode_index": 0, "text": "  "}, "needs its text"),
    ({"text": "x"}, "episode_index"),
])
def test_a_note_without_a_saved_episode_or_text_is_refused_and_nothing_is_written(tmp_path, note, why):
    root = _dataset(tmp_path / "ds", 2)
    with pytest.raises(RecordingError, match=why):
        append_note(root, note)
    assert not (root / NOTES).exists()


def test_notes_need_a_dataset_and_none_is_no_notes(tmp_path):
    with pytest.raises(RecordingError, match="not a LeRobot dataset"):
        append_note(tmp_path, {"episode_index": 0, "text": "x"})
    assert read_notes(tmp_path) == {}
    assert not os.listdir(tmp_path)


# --- questionnaire responses (`append_questionnaire`, `read_questionnaires`) ----------------------

def _response(**kw):
    return {"instrument": "sus", "version": "brooke-1996", "status": "answered", "answers": {"1": 3},
            "score": {"sus": 50.0}, "trainee": "ana", "episodes": [0, 1], "answered_at": "2026-01-01T10:00:00", **kw}


def test_questionnaires_are_appended_durably_and_a_cut_off_line_is_reported_and_skipped(tmp_path):
    root = _dataset(tmp_path / "ds", 2)
    meta = root / EPISODE_META
    before = meta.read_bytes()
    append_questionnaire(root, _response())
    with open(root / QUESTIONNAIRES, "a", encoding="utf-8") as f:  # what a kill mid-write leaves
        f.write('{"instrument": "tlx", "answ')
    records, problems = read_questionnaires(root)
    assert [r["instrument"] for r in records] == ["sus"]
    assert len(problems) == 1 and "line 2" in problems[0] and "skipped" in problems[0]
    size = (root / QUESTIONNAIRES).stat().st_size
    append_questionnaire(root, _response(instrument="tlx", status="skipped", answers=None, score=None))
    assert (root / QUESTIONNAIRES).stat().st_size > size  # the damaged line is kept, the new one after it
    records, problems = read_questionnaires(root)
    assert [(r["instrument"], r["status"]) for r in records] == [("sus", "answered"), ("tlx", "skipped")]
    assert len(problems) == 1 and meta.read_bytes() == before


@pytest.mark.parametrize("record, why", [
    (_response(episodes=[0, 5]), r"episode\(s\) \[5\] are not saved"),
    (_response(status="maybe"), "answered or skipped"),
    ({"instrument": "sus"}, "needs version"),
])
def test_a_bad_questionnaire_record_is_refused_and_nothing_is_written(tmp_path, record, why):
    root = _dataset(tmp_path / "ds", 2)
    with pytest.raises(RecordingError, match=why):
        append_questionnaire(root, record)
    assert not (root / QUESTIONNAIRES).exists()
    assert read_questionnaires(root) == ([], [])
