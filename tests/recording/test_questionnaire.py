"""The questionnaires at a session's end: the on-site window's form driven by pygame key events
(SDL's dummy driver), the terminal's prompts fed their input, each response stored with the
dataset as it comes (skipped recorded as skipped), and `roboscope record`'s path end to end, with
LeRobot still loading the dataset beside the questionnaires' file."""

from __future__ import annotations

import json

import pytest

from roboscope_gym.assessment.questionnaires import SUS, TLX
from roboscope_gym.dataset.durability import EPISODE_META, QUESTIONNAIRES, read_questionnaires
from roboscope_gym.recording.questionnaire import ask_and_store, ask_in_terminal
from roboscope_gym.teleop import window as win


@pytest.fixture
def pygame_dummy(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    import pygame

    yield pygame
    pygame.display.quit()
    win._open_windows = win._event_claims = 0


def _keys(pygame, *names):
    for n in names:
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.key.key_code(n), mod=0))


def test_the_window_form_takes_digits_and_enter_and_scores_brookes_sus(pygame_dummy):
    pg = pygame_dummy
    with win.OnsiteWindow(size=(960, 720)) as w:
        # a digit answers a Likert item and moves on; Enter on the last (all answered) ends the form
        _keys(pg, "4", "2", "4", "1", "5", "2", "3", "3", "4", "1", "return")
        answers = w.ask_questionnaire(SUS.form(), idle_timeout_s=5)
        assert answers == {"1": 4, "2": 2, "3": 4, "4": 1, "5": 5, "6": 2, "7": 3, "8": 3, "9": 4, "10": 1}
        assert SUS.score(answers) == {"sus": 77.5}
        assert w.form_lines[0] == SUS.title and any("I found the system very cumbersome" in t for t in w.form_lines)


def test_the_window_form_needs_every_item_and_esc_skips(pygame_dummy):
    pg = pygame_dummy
    with win.OnsiteWindow(size=(960, 720)) as w:
        # Enter on an unanswered item does not end the form: it says which; then Esc skips it all
        _keys(pg, "3", "return")
        with pytest.raises(TimeoutError):
            w.ask_questionnaire(SUS.form(), idle_timeout_s=0.3)
        assert any("item 2 is not answered" in t for t in w.form_lines)
        # every item but the first answered, Enter on the last: the form goes back to the first, not done
        _keys(pg, "down", "2", "2", "2", "2", "2", "2", "2", "2", "2", "return", "4", "return")
        answers = w.ask_questionnaire(SUS.form(), idle_timeout_s=5)
        assert answers == {"1": 4, **{str(k): 2 for k in range(2, 11)}}
        # one Esc only asks (the form opens right after the Esc that ended the session): answering goes on
        _keys(pg, "3", "escape")
        with pytest.raises(TimeoutError):
            w.ask_questionnaire(SUS.form(), idle_timeout_s=0.3)
        assert any("Esc again to skip" in t for t in w.form_lines), w.form_lines
        _keys(pg, "escape", "down", "escape")  # not in a row: still not skipped
        with pytest.raises(TimeoutError):
            w.ask_questionnaire(SUS.form(), idle_timeout_s=0.3)
        _keys(pg, "3", "escape", "escape")
        assert w.ask_questionnaire(SUS.form(), idle_timeout_s=5) is None
        pg.event.post(pg.event.Event(pg.QUIT))
        assert w.ask_questionnaire(TLX.form(), idle_timeout_s=5) is None and w.quit_requested


def test_the_window_form_sets_the_tlx_scales_with_arrows_in_steps_of_5(pygame_dummy):
    pg = pygame_dummy
    with win.OnsiteWindow(size=(960, 720)) as w:
        # mental: Right from unanswered is the middle (50), then +5 +5 = 60; down; physical: digit 2 = 20;
        # temporal 50 - 5 = 45; performance 0 (digit 0), Left at 0 stays 0; effort 90; frustration 100 (9, Right x2)
        _keys(pg, "right", "right", "right", "down", "2", "down", "left", "left", "down", "0", "left", "down", "9",
              "down", "9", "right", "right", "right", "return")
        answers = w.ask_questionnaire(TLX.form(), idle_timeout_s=5)
    assert answers == {"mental": 60, "physical": 20, "temporal": 45, "performance": 0, "effort": 90,
                       "frustration": 100}
    assert TLX.score(answers)["raw_tlx"] == pytest.approx(315 / 6)


def test_the_terminal_asks_again_after_an_answer_off_the_scale_and_s_skips():
    fed = iter(["3", "6", "three", "3", *["3"] * 8])
    said: list[str] = []
    answers = ask_in_terminal(SUS, lambda prompt: next(fed), said.append)
    assert answers == {str(k): 3 for k in range(1, 11)} and SUS.score(answers) == {"sus": 50.0}
    errors = [s for s in said if "item 2" in s]
    assert len(errors) == 2 and "not on the scale" in errors[0] and "not a number" in errors[1]
    assert "1 (strongly disagree) to 5 (strongly agree)" in errors[0]
    fed = iter(["50", "s"])
    assert ask_in_terminal(TLX, lambda prompt: next(fed), said.append) is None

    def eof(prompt):
        raise EOFError
    assert ask_in_terminal(TLX, eof, said.append) is None


def _dataset(root, n):
    (root / "meta").mkdir(parents=True)
    (root / "meta" / "info.json").write_text("{}")
    (root / EPISODE_META).write_text("".join(json.dumps({"episode_index": k, "seed": k}) + "\n" for k in range(n)))
    return root


def test_each_response_is_stored_as_it_comes_and_a_skip_is_stored_as_skipped(tmp_path):
    root = _dataset(tmp_path / "ds", 3)
    sheets = {"sus": {str(k): 3 for k in range(1, 11)}, "tlx": None}
    stored = ask_and_store(("sus", "tlx"), lambda ins: sheets[ins.id], root, trainee="ana", episodes=[1, 2],
                           mode="onsite", task="peg_transfer", print_fn=lambda t: None)
    records, problems = read_questionnaires(root)
    assert records == stored and not problems
    assert [(r["instrument"], r["status"], r["score"]) for r in records] == [
        ("sus", "answered", {"sus": 50.0}), ("tlx", "skipped", None)]
    assert records[1]["answers"] is None and records[0]["episodes"] == [1, 2] and records[0]["trainee"] == "ana"
    assert records[0]["version"] == SUS.version and records[0]["answered_at"]
    said = []
    assert ask_and_store(("sus",), lambda ins: pytest.fail("asked"), root, trainee="ana", episodes=[], mode="onsite",
                         print_fn=said.append) == []
    assert "not asked" in said[0] and len(read_questionnaires(root)[0]) == 2


@pytest.mark.parametrize("window", [True, False])
def test_record_asks_at_the_end_and_lerobot_still_loads_the_dataset(tmp_path, monkeypatch, pygame_dummy, window):
    """`cli.record.record` with questionnaires: in the window after the last attempt (its real form,
    keys posted when it opens), or on the terminal without one; the file is there and LeRobot's
    loader ignores it."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from roboscope_gym.cli.record import record
    from roboscope_gym.dataset.video import video_backend
    from roboscope_gym.recording.settings import SessionConfig

    pg = pygame_dummy
    ask = win.OnsiteWindow.ask_questionnaire
    opened = []

    def answering(self, form, idle_timeout_s=None):
        opened.append(form["id"])
        _keys(pg, *(["3"] * 10 + ["return"] if form["id"] == "sus" else ["escape", "escape"]))
        return ask(self, form, idle_timeout_s=5)

    monkeypatch.setattr(win.OnsiteWindow, "ask_questionnaire", answering)
    fed = iter(["3"] * 10)
    root = tmp_path / "ds"
    cfg = SessionConfig(task="trajectory_tracking", root=root, episodes=2, device="expert", realtime=False,
                        episode_time_s=0.2, trainee="ana", questionnaires=("sus", "tlx"))
    summary = record(cfg, window=window, questionnaire_input=lambda prompt: next(fed, "s"))
    assert opened == (["sus", "tlx"] if window else [])
    records, problems = read_questionnaires(root)
    assert not problems and records == summary["questionnaires"]
    assert [(r["instrument"], r["status"]) for r in records] == [("sus", "answered"), ("tlx", "skipped")]
    assert records[0]["score"] == {"sus": 50.0} and records[0]["episodes"] == [0, 1]
    assert (root / QUESTIONNAIRES).is_file()
    ds = LeRobotDataset(f"local/{root.name}", root=root, video_backend=video_backend())
    assert ds.num_episodes == 2 and len(ds[0]) > 0


@pytest.mark.parametrize("args, said", [
    (["--questionnaire", "sus,nasa"], "unknown questionnaire 'nasa'"),
    (["--questionnaire", ","], "--questionnaire needs a name"),
    (["--questionnaire", "sus", "--device", "expert"], "--questionnaire asks a person"),
])
def test_record_refuses_a_bad_questionnaire_option_before_anything_is_written(tmp_path, args, said):
    from typer.testing import CliRunner

    from roboscope_gym.cli import app

    r = CliRunner().invoke(app, ["record", "--task", "trajectory_tracking", "--root", str(tmp_path / "ds"), *args])
    assert r.exit_code == 2 and said in r.output, r.output
    assert not (tmp_path / "ds").exists()
