"""The trainee's scorecard: its figures against the assessment library's, the change since the
trainee's last attempt, the countdown in the overlay, and the card drawn in the pygame window."""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
from dataclasses import replace

from roboscope_gym.assessment import findings as F
from roboscope_gym.assessment import scorecard as SC
from roboscope_gym.assessment.episode import Episode, load_episodes
from roboscope_gym.assessment.metrics import episode_metrics, onsets
from roboscope_gym.assessment.scores import load_reference, raw_score, score_episode
from roboscope_gym.assessment.synthetic import sample_subject, synthetic_device
from roboscope_gym.teleop.devices.policy import expert_device
from roboscope_gym.dataset.writer import EpisodeInfo, read_episode_info
from roboscope_gym.recording.session import SessionConfig, make_env, record_session
from roboscope_gym.serialize import jsonable
from roboscope_gym.teleop.window import overlay_lines

pytestmark = pytest.mark.xdist_group("scorecard")

TASK = "target_reach"  # the scripted expert finishes it in about 2 s (cut-off 10 s): real scores
SMALL = (96, 128)


class CardSpy:
    """A window that keeps what the recorder showed: each frame's overlay (with the number of
    scorecards shown before it, i.e. the episode) and each episode's scorecard."""

    def __init__(self):
        self.quit_requested = False
        self.overlays: list[tuple[int, dict]] = []
        self.cards: list = []

    def show(self, images, overlay):
        self.overlays.append((len(self.cards), overlay))

    def show_scorecard(self, images, card):
        if not self.cards or self.cards[-1] is not card:
            self.cards.append(card)


@pytest.fixture(scope="module")
def history(tmp_path_factory):
    """One dataset: trainee t1 twice, then t2 once, then t1 again (each a session, --resume), each a
    synthetic trainee of expert level (a stand-in for a person: the trainee's own attempts); then one
    of t1's driven by the scripted expert (not the trainee's own)."""
    root = tmp_path_factory.mktemp("card") / "trainees"
    cfg0 = SessionConfig(task=TASK, root=root, device="synthetic", realtime=False, image_size=SMALL, scorecard_s=0.05)
    env = make_env(cfg0)
    spy = CardSpy()
    subject = sample_subject("expert", 3)
    for trainee, n, resume, device in (("t1", 2, False, synthetic_device(env, subject)),
                                       ("t2", 1, True, synthetic_device(env, subject)),
                                       ("t1", 1, True, synthetic_device(env, subject)),
                                       ("t1", 1, True, expert_device(env))):
        cfg = SessionConfig(task=TASK, root=root, episodes=n, device=device.name, realtime=False, image_size=SMALL,
                            trainee=trainee, resume=resume, scorecard_s=0.05)
        record_session(cfg, device, env=env, window=spy)
    env.close()
    assert len(spy.cards) == 5
    return root, spy


def _warnings(ep: Episode, rules) -> int:
    """Warning events as the card counts them, computed here from the loaded levels."""
    total = 0
    for k in range(2):
        active = np.zeros(len(next(iter(ep.safety.values()))), bool)
        for r in rules:
            if r in ep.safety:
                active |= ep.safety[r][:, k] >= 1
        total += onsets(active)
    return total


def test_scorecard_figures_equal_the_librarys_on_the_saved_episodes(history):
    root, spy = history
    ref = load_reference(TASK)
    eps = load_episodes(root)
    lines = {m["episode_index"]: m for m in read_episode_info(root)}
    assert [e.index for e in eps] == [0, 1, 2, 3, 4]
    for ep, card in zip(eps, spy.cards):
        s = score_episode(ep, ref)
        m = episode_metrics(ep)
        assert card.trainee == ep.trainee and card.success == ep.success
        assert card.time_s == pytest.approx(ep.duration_s) and card.cutoff_s == s.cutoff_s
        assert card.raw == pytest.approx(s.raw) and card.normalised == pytest.approx(s.normalised)
        assert card.passed == s.passed and card.proficiency_time_s == pytest.approx(s.proficiency_time_s)
        assert card.penalties == pytest.approx(s.penalties) and card.failing_errors == s.failing_errors
        # the reach task adds no event count and no line of its own; no grasping in it
        assert card.task_counts == {} and card.task_lines == [] and "failed_grasps" not in m
        assert card.safety_stops == m["safety_stops"]
        assert card.force_warnings == _warnings(ep, ("tool_force",))
        assert card.rcm_warnings == _warnings(ep, ("rcm_measured", "rcm"))
        # what the metadata line keeps is the card's figures
        assert lines[ep.index]["assessment"] == jsonable(card.assessment())
        assert card.reference == ref.source
    assert any(c.success and c.raw > 0 for c in spy.cards)  # real scores, not a row of zeros
    for card, ep in zip(spy.cards, eps):
        text = [t for t, _ in card.lines()]
        # the task's own result first, then the score with what 100 means (changed: the raw seconds are
        # the report's; the card says what the score is against)
        assert text[1] == card.outcome.text == score_episode(ep, ref).outcome.text
        if card.success:
            assert text[2] == (f"score {card.normalised:.1f}   (100 = the reference: {ref.source})   "
                               f"{'PASSED' if card.passed else 'not passed'}")
        assert f"time {SC.clock(card.time_s, True)} of 0:10   target 0:03.4" in text  # 1.25 x 2.76 s


def test_change_since_the_last_attempt_counts_only_the_same_trainee(history):
    root, spy = history
    c0, c1, c2, c3, c4 = spy.cards
    assert all(c.success for c in spy.cards)
    s = [score_episode(e, load_reference(TASK)) for e in load_episodes(root)]
    assert c0.previous_index is None and ("first attempt", SC.WHITE) in c0.lines()
    assert c1.previous_index == 0
    assert c1.normalised_delta == pytest.approx(s[1].normalised - s[0].normalised)
    assert c1.raw_delta == pytest.approx(s[1].raw - s[0].raw)
    assert c1.time_delta_s == pytest.approx(s[1].time_s - s[0].time_s)
    # t2's first episode: t1's two earlier ones do not count
    assert c2.trainee == "t2" and c2.previous_index is None
    assert "first attempt" in [t for t, _ in c2.lines()]
    # t1's third attempt is compared with t1's second (episode 1), not with t2's (episode 2)
    assert c3.trainee == "t1" and c3.previous_index == 1
    assert c3.normalised_delta == pytest.approx(s[3].normalised - s[1].normalised)
    assert c3.time_delta_s == pytest.approx(s[3].time_s - s[1].time_s)
    delta_line = next(t for t, _ in c3.lines() if t.startswith("vs your last finished attempt (#2)"))
    assert f"score {c3.normalised_delta:+.1f}" in delta_line and f"time {c3.time_delta_s:+.1f} s" in delta_line
    # t1's attempt 4 was driven by the scripted expert: labelled, no deltas, not in the streak
    assert c4.not_own == ["driven by the scripted expert"] and c4.number == 4
    assert "not counted as yours: driven by the scripted expert" in [t for t, _ in c4.lines()]
    assert c4.previous_index is None and c4.normalised_delta is None and c4.work_on() == []
    assert c4.proficiency == c3.proficiency  # the expert's pass does not count toward t1's streak
    assert c3.proficiency == F.proficiency_progress([bool(c.passed) for c in (c0, c1, c3)])
    assert read_episode_info(root)[4]["assessment"]["not_own"] == ["driven by the scripted expert"]


def test_countdown_in_the_overlay_shows_the_time_left(history):
    _, spy = history
    ref = load_reference(TASK)
    # episode 0's frames, in order (not the countdown's, shown while the dataset opens: no clock there)
    first = [o for k, o in spy.overlays if k == 0 and "countdown" in o]
    assert len(first) == round(spy.cards[0].time_s * 25)
    assert first[0]["countdown"] == "0:10 left of 0:10   target 0:03"  # 10 s cut-off, 1.25 x 2.76 s
    for i, o in enumerate(first):  # frame i+1 is drawn at (i + 1) / 25 s
        assert o["countdown"] == SC.countdown((i + 1) / 25, 10.0, ref.proficiency_time_s)
    assert (first[0]["countdown"], SC.WHITE) in overlay_lines(first[0])
    assert SC.countdown(0.0, 300.0, 134.0) == "5:00 left of 5:00   target 2:14"
    assert SC.countdown(216.5, 300.0) == "1:24 left of 5:00"  # 83.5 s left: shown rounded up
    assert SC.countdown(300.0, 300.0) == "0:00 left of 5:00"


# --- the library on synthetic episodes --------------------------------------------------------------


def synthetic(n: int, success=True, trainee="t", safety=None, task=TASK, end_reason=None,
              task_metrics=None) -> Episode:
    t = np.arange(n) / 25
    tip = np.zeros((n, 2, 3))
    tip[:, 0, 0], tip[:, 1, 0] = 0.02 * t, -0.02 * t
    return Episode(source="synthetic", index=0, task=task, trainee=trainee, fps=25.0, ticks_per_step=5, tip=tip,
                   axis=np.tile([0.0, 0.0, -1.0], (n, 2, 1)), jaw=np.zeros((n, 2)), rcm_error=np.zeros((n, 2)),
                   force_port=np.zeros((n, 2)), force_tissue=np.zeros((n, 2)), action=np.zeros((n, 10)),
                   success=success, end_reason=end_reason or ("done" if success else "time"), safety=safety or {},
                   task_metrics=task_metrics or {})


def test_deltas_and_the_previous_attempt_on_synthetic_episodes():
    ref = load_reference(TASK)
    a, b = SC.scorecard(synthetic(75), ref), synthetic(50)  # 3 s, then 2 s
    lines = [
        {"episode_index": 0, "trainee": "t", "task": TASK, "success": True, "assessment": jsonable(a.assessment())},
        {"episode_index": 1, "trainee": "other", "task": TASK, "success": True, "duration_s": 1.0},
        {"episode_index": 2, "trainee": "t", "task": "tissue_press", "success": True, "duration_s": 1.0},
    ]
    prev = SC.previous_attempt(lines, "t", TASK, before=3)
    assert prev["episode_index"] == 0
    assert SC.previous_attempt(lines, "t", TASK, before=0) is None
    assert SC.previous_attempt(lines, "nobody", TASK) is None
    assert SC.attempt_history(lines, "t", TASK) == [lines[0]]
    card = SC.scorecard(b, ref, SC.attempt_history(lines, "t", TASK, before=3))
    assert card.raw - a.raw == pytest.approx(1.0) == card.raw_delta  # one second faster: one more point
    assert card.normalised_delta == pytest.approx(card.normalised - a.normalised) and card.normalised_delta > 0
    assert card.time_delta_s == pytest.approx(-1.0)
    assert ("vs your last finished attempt (#1): score " + f"{card.normalised_delta:+.1f}   time -1.0 s",
            SC.GREEN) in card.lines()
    # a line from before the scorecard existed: the time from duration_s, no score to compare
    old = SC.scorecard(b, ref, {"episode_index": 0, "trainee": "t", "task": TASK, "success": True, "duration_s": 2.5})
    assert old.normalised_delta is None and old.time_delta_s == pytest.approx(-0.5)
    assert "vs your last finished attempt (#1): time -0.5 s" in [t for t, _ in old.lines()]


def _line(k, ep_card, **kw):
    """A metadata line of an earlier attempt of trainee t, as the recorder stores it."""
    return {"episode_index": k, "trainee": "t", "task": "target_touch", "device": "keyboard", "mode": "onsite",
            "success": ep_card.success, "end_reason": ep_card.end_reason, "duration_s": ep_card.time_s,
            "assessment": jsonable(ep_card.assessment()), **kw}


def _touch(n, touched, success, end_reason):
    """A target_touch attempt: both tips on straight lines for n frames, `touched` targets."""
    return synthetic(n, success=success, end_reason=end_reason, task="target_touch",
                     task_metrics={"targets_touched": float(touched)})


def test_a_failed_attempt_gets_its_outcome_first_no_partial_credit_and_what_to_work_on():
    """The card after a TargetTouch that ran out of time with 1 of 4 targets: the task's own result
    first, the score's 0 explained, no line of drops (not this task's), two things to work on."""
    ref = load_reference("target_touch")
    ep = _touch(1500, 1, False, "time")
    rcm = np.zeros((1500 * 5, 2), np.uint8)
    rcm[100:120, 0] = rcm[900:930, 0] = 1  # two RCM warnings of the left shaft (20 s of penalty)
    ep.safety = {"rcm_measured": rcm}
    card = SC.scorecard(ep, ref)
    text = [t for t, _ in card.lines()]
    assert text[0] == "target_touch: time is up   (attempt 1)"
    assert text[1] == "targets 1 of 4: 3 targets not touched" and card.lines()[1][1] == SC.RED
    assert text[2] == "score 0: only a finished task scores (FLS), no partial credit   not passed"
    assert not any("drops" in t for t in text)
    work = [t for t in text if t.startswith(("work on: ", "and: "))]
    assert len(work) == 2 and work == ["work on: " + card.work_on()[0].line(), "and: " + card.work_on()[1].line()]
    assert card.findings[0].kind == "outcome" and [f.kind for f in card.work_on()] == ["penalty", "band"]
    assert work[0] == "work on: RCM warnings cost 20 s of penalty: let the tool pivot at the port; do not push the " \
                      "shaft sideways"
    assert work[1].startswith("and: your right tool travelled 3.9x the reference's path")
    assert card.assessment()["outcome"] == "targets 1 of 4" and card.assessment()["completion"] == 0.25


def test_a_passed_attempt_says_what_100_means():
    ref = load_reference("target_touch")
    ep = _touch(800, 4, True, "done")
    ep.tip[:, :, 0] *= 0.4 / (0.02 * 32)  # about the expert's path
    card = SC.scorecard(ep, ref)
    text = [t for t, _ in card.lines()]
    assert text[1] == "targets 4 of 4" and card.passed
    assert text[2] == f"score {card.normalised:.1f}   (100 = the reference: scripted experts)   PASSED"


def test_no_deltas_against_an_unfinished_attempt_nor_for_one():
    """An attempt abandoned with Esc after 14.5 s is no yardstick for the next one's time (it read
    "time -14.5 s"), and an unfinished attempt's 0 says nothing against a finished one."""
    ref = load_reference("target_touch")
    done = SC.scorecard(_touch(900, 4, True, "done"), ref)
    esc = SC.scorecard(_touch(360, 0, False, "stop"), ref)
    lines = [_line(0, done), _line(1, esc)]
    after = SC.scorecard(_touch(850, 4, True, "done"), ref, lines)
    assert after.previous_index == 0 and after.time_delta_s == pytest.approx(-2.0)  # against #1, not the Esc
    delta = next(t for t, _ in after.lines() if t.startswith("vs your last"))
    assert delta.startswith("vs your last finished attempt (#1): score ")
    assert "earlier: #1 " in [t for t, _ in after.lines() if t.startswith("earlier")][0]
    assert "#2 Esc" in [t for t, _ in after.lines() if t.startswith("earlier")][0]
    unfinished = SC.scorecard(_touch(400, 2, False, "time"), ref, lines)
    assert unfinished.previous_index is None and unfinished.time_delta_s is None
    assert not any(t.startswith("vs your last") for t, _ in unfinished.lines())
    # only unfinished attempts before: no delta at all
    only_esc = SC.scorecard(_touch(850, 4, True, "done"), ref, [_line(1, esc)])
    assert only_esc.previous_index is None and not any(t.startswith("vs your") for t, _ in only_esc.lines())


def test_the_streak_and_the_history_count_the_trainees_own_attempts():
    ref = load_reference("target_touch")
    passed = SC.scorecard(_touch(800, 4, True, "done"), ref)
    assert passed.passed
    failed = SC.scorecard(_touch(1500, 1, False, "time"), ref)
    lines = [_line(0, passed), _line(1, failed), _line(2, passed), _line(3, passed, device="expert")]
    card = SC.scorecard(_touch(800, 4, True, "done"), ref, lines)
    # own: pass, fail, pass, (expert's pass not counted), this pass -> 2 in a row
    assert card.proficiency == F.proficiency_progress([True, False, True, True])
    assert (card.proficiency.text(), SC.WHITE) in card.lines()
    hist = next(t for t, _ in card.lines() if t.startswith("earlier: "))
    assert hist.startswith("earlier: #1 ") and "#2 time up" in hist and hist.endswith("pass (not yours)")
    assert card.number == 5 and card.previous_index == 2  # the last finished own one, not the expert's


def test_an_attempt_under_a_supervisors_takeover_is_not_counted():
    ref = load_reference("target_touch")
    ep = _touch(800, 4, True, "done")
    ep.interventions = [{"kind": "takeover", "t_s": 12.0}]
    card = SC.scorecard(ep, ref)
    assert ("not counted as yours: the supervisor took over at 12.0 s", SC.YELLOW) in card.lines()
    assert card.proficiency == F.proficiency_progress([]) and card.work_on() == []


def test_an_interrupted_attempts_card_says_so_and_is_not_counted_in_the_streak_nor_the_history():
    """An e-stop paused the attempt (the recorder's interventions, with their frames): the card itself
    says it is interrupted and not counted (the window and the remote pages draw its lines), its
    assessment has no pass, and neither its card's streak nor the next attempt's counts it."""
    ref = load_reference("target_touch")
    passed = SC.scorecard(_touch(800, 4, True, "done"), ref)
    ep = _touch(800, 4, True, "done")  # a finished attempt the expert's time would pass
    ep.interventions = [{"kind": "estop", "by": "supervisor", "t_s": 8.6, "duration_s": 17.0, "frames": [215, 640]},
                        {"kind": "takeover", "by": "supervisor", "t_s": 9.0, "duration_s": 2.0, "frames": [225, 275]}]
    card = SC.scorecard(ep, ref, [_line(0, passed)])
    assert card.interrupted and not card.counted and card.paused_s == pytest.approx(17.0)  # overlaps once
    lines = card.lines()
    assert lines[1] == ("interrupted: emergency stop by the supervisor (17.0 s), takeover by the supervisor (2.0 s). "
                        "The clock was paused for 17.0 s; not counted as a pass or a fail", SC.YELLOW)
    score = next((t, c) for t, c in lines if t.startswith("score "))
    assert score[0].endswith("   not counted") and score[1] == SC.YELLOW
    assert not any("PASSED" in t or "not passed" in t for t, _ in lines)
    a = card.assessment()
    assert a["passed"] is None and a["counted"] is False and a["passed_if_counted"] is True and a["paused_s"] == 17.0
    assert card.proficiency == F.proficiency_progress([True])  # the pass before; this one not counted
    after = SC.scorecard(_touch(800, 4, True, "done"), ref, [_line(0, passed), _line(1, card,
                                                                                     interventions=ep.interventions)])
    assert after.proficiency == F.proficiency_progress([True, True])  # the interrupted one left out
    assert after.previous_index == 0  # compared with the last counted attempt
    hist = next(t for t, _ in after.lines() if t.startswith("earlier: "))
    second = hist.split("   ")[-1]
    assert second.startswith("#2 ") and second.endswith(" (not yours)") and "pass" not in second, hist
    # an unfinished interrupted attempt: its 0 is not a fail either
    esc = _touch(360, 0, False, "stop")
    esc.interventions = ep.interventions[:1]
    text = [t for t, _ in SC.scorecard(esc, ref).lines()]
    assert "score 0: only a finished task scores (FLS), no partial credit   not counted" in text
    # not interrupted: no such line, and its assessment has no "counted"
    assert not passed.interrupted and "counted" not in passed.assessment()
    assert not any(t.startswith("interrupted") for t, _ in passed.lines())


def test_warnings_are_events_per_tool_and_rcm_rules_count_together():
    n, ticks = 20, 5
    force = np.zeros((n * ticks, 2), np.uint8)
    force[3:9, 0] = 1  # one warning, then worse (a clip) in the same event
    force[6:9, 0] = 2
    force[30:31, 0] = 1  # a second event on the left
    force[40:45, 1] = 1  # one on the right
    rcm_m, rcm_c = np.zeros_like(force), np.zeros_like(force)
    rcm_m[10:20, 0] = 1
    rcm_c[15:25, 0] = 1  # overlaps the measured one: the same event
    rcm_c[50:52, 1] = 1
    ep = synthetic(n, safety={"tool_force": force, "rcm_measured": rcm_m, "rcm": rcm_c})
    card = SC.scorecard(ep, load_reference(TASK))
    assert card.force_warnings == 3 and card.rcm_warnings == 2
    assert ("force warnings 3   RCM warnings 2", SC.YELLOW) in card.lines()
    assert not any(t.startswith("drops") for t, _ in card.lines())  # the reach task has no drops to show


def test_without_a_reference_the_card_says_so_instead_of_the_score(tmp_path, monkeypatch):
    from roboscope_gym.assessment import scores
    from roboscope_gym.recording.session import _reference

    from roboscope_gym.tasks import REGISTRY

    assert _reference("peg_transfer") is not None
    # a task whose reference is not made yet
    monkeypatch.setitem(REGISTRY, "peg_transfer", replace(REGISTRY["peg_transfer"], reference="not_made_yet.json"))
    assert _reference("peg_transfer") is None
    ep = synthetic(50)
    card = SC.scorecard(ep, None)
    text = [t for t, _ in card.lines()]
    assert SC.NO_REFERENCE in text and not any(t.startswith("score") for t in text)
    assert text[1] == card.outcome.text  # the task's own result first, reference or not
    assert "time 0:02.0 of 0:10" in text  # no target without a reference
    a = card.assessment()
    assert a["normalised"] is None and a["passed"] is None and a["reference"] is None
    assert a["raw"] == pytest.approx(raw_score(ep)[0]) and a["time_s"] == pytest.approx(2.0)
    assert SC.countdown(1.0, 10.0, None) == "0:09 left of 0:10"


def test_the_terminal_line_has_the_score_and_pass_or_fail():
    from roboscope_gym.cli.record import episode_line

    base = dict(episode_index=3, seed=3, trainee="t", device="expert", task=TASK, success=True, duration_s=2.0,
                frames=50, control_rate_hz=125.0, end_reason="done", metrics={})
    passed = EpisodeInfo(**base, assessment={"raw": 8.0, "normalised": 98.04, "passed": True})
    failed = EpisodeInfo(**base, assessment={"raw": 7.0, "normalised": 85.8, "passed": False})
    none = EpisodeInfo(**base, assessment={"raw": 8.0, "normalised": None, "passed": None})
    assert "score 98.0 (raw 8.0 s), [green]passed[/]" in episode_line(1, 2, passed)
    assert "score 85.8 (raw 7.0 s), [red]not passed[/]" in episode_line(1, 2, failed)
    assert "no expert reference for this task yet" in episode_line(1, 2, none)
    assert "score" not in episode_line(1, 2, EpisodeInfo(**base))
    # the task's figures in words and units, as the window shows them (it printed {"path_length_m": 4.3e-07})
    words = episode_line(1, 2, EpisodeInfo(**(base | {"metrics": {"targets_touched": 2.0, "path_length_m": 0.25}})))
    assert words.endswith("; targets touched 2, path length 0.25 m"), words
    assert "path_length_m" not in words


# --- the card in the window ---------------------------------------------------------------------------


def test_the_window_shows_the_scorecard_and_the_right_arrow_dismisses_it(tmp_path, monkeypatch):
    """Real time, the pygame keyboard and window (dummy video driver): after a 0.6 s episode the
    window shows the card over the last image; its drawn lines are `Scorecard.lines()`; the
    Right arrow ends it before its 4 s are up. The screenshot is saved (and copied to
    $ROBOSCOPE_ARTEFACTS when set)."""
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    import pygame

    from roboscope_gym.teleop import window as win
    from roboscope_gym.teleop.devices.keyboard import PygameKeyboard

    view = win.OnsiteWindow(size=(640, 480))
    view.open()
    shot = tmp_path / "scorecard.png"
    seen = {"calls": 0, "times": []}
    draw = view.show_scorecard

    def show_scorecard(images, card):
        draw(images, card)
        seen["calls"] += 1
        seen["times"].append(time.perf_counter())
        if seen["calls"] == 3:
            seen["card"], seen["drawn"] = card, list(view.scorecard_lines)
            surface = pygame.display.get_surface()
            seen["pixels"] = pygame.surfarray.array3d(surface)
            pygame.image.save(surface, str(shot))
            pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_RIGHT, mod=0))

    view.show_scorecard = show_scorecard
    try:
        root = tmp_path / "live"
        cfg = SessionConfig(task=TASK, root=root, episodes=1, device="keyboard", realtime=True, episode_time_s=0.6,
                            image_size=SMALL, trainee="t9", scorecard_s=4.0)
        env = make_env(cfg)
        out = record_session(cfg, PygameKeyboard(window=view), env=env, window=view)
        env.close()
    finally:
        view.close()
        win._open_windows = win._event_claims = 0
    assert out["episodes"][0]["end_reason"] == "time" and not out["stopped"]
    card = seen["card"]
    assert seen["drawn"] == [t for t, _ in card.lines()]
    assert card.raw == 0.0 and card.passed is False and card.previous_index is None  # nothing was done
    assert out["episodes"][0]["assessment"] == card.assessment()
    # dismissed at once, not after 4 s (a frame or two after the key)
    assert seen["calls"] <= 5 and seen["times"][-1] - seen["times"][0] < 2.0
    px = seen["pixels"].reshape(-1, 3).astype(int)
    assert px.std() > 5  # the endoscope image under the panel
    assert np.count_nonzero(np.all(np.abs(px - SC.RED) <= 2, axis=1)) > 50  # "not passed" in red
    assert shot.stat().st_size > 1000
    if os.environ.get("ROBOSCOPE_ARTEFACTS"):
        dest = Path(os.environ["ROBOSCOPE_ARTEFACTS"])
        dest.mkdir(parents=True, exist_ok=True)
        shutil.copy(shot, dest / "scorecard.png")
    json.dumps(card.assessment())  # strict JSON as stored


def test_a_scoring_failure_saves_the_episode_without_its_card(tmp_path, monkeypatch):
    from roboscope_gym.recording import session as sess

    def broken(*a, **k):
        raise RuntimeError("a bug in the scorer")

    monkeypatch.setattr(sess, "scorecard", broken)
    root = tmp_path / "unscored"
    cfg = SessionConfig(task=TASK, root=root, device="expert", realtime=False, image_size=SMALL, episode_time_s=0.2,
                        scorecard_s=0.05)
    env = make_env(cfg)
    spy = CardSpy()
    with pytest.warns(RuntimeWarning, match="not scored"):
        out = record_session(cfg, expert_device(env), env=env, window=spy)
    env.close()
    assert len(out["episodes"]) == 1 and out["episodes"][0]["assessment"] is None and spy.cards == []
    assert read_episode_info(root)[0]["assessment"] is None
