"""What an attempt's figures mean (`assessment.findings`): bands with a stated tolerance, verdicts of
unfinished attempts, findings ranked and in words, the tasks' own outcomes, who drove, FLS's
proficiency streak."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from testing_helpers import synthetic

from roboscope_gym.assessment import findings as F
from roboscope_gym.assessment.episode import not_own, not_own_of_line
from roboscope_gym.assessment.metrics import episode_metrics
from roboscope_gym.assessment.scores import PROFICIENCY_MARGIN, expert_episodes, load_reference, score_episode
from roboscope_gym.tasks import REGISTRY
from roboscope_gym.tasks.spec import Outcome, TaskSpec, Tolerance

PACKAGE_TASKS = [n for n, s in REGISTRY.items() if s.task.startswith("roboscope_gym.tasks.")]


def test_a_few_micrometres_of_rcm_error_are_in_the_band():
    """The shipped references are 8 runs of a deterministic expert: their RCM errors' 10th-90th
    percentiles are about a micrometre apart. A difference of 4 um is not a finding."""
    ref = load_reference("target_touch")
    lo, hi = ref.bands["rcm_error_rms_m.left"]
    assert hi - lo < 1e-6  # the population alone: under a micrometre wide
    value = ref.medians["rcm_error_rms_m.left"] + 4e-6
    band = F.judged_band("rcm_error_rms_m.left", ref, "target_touch")
    assert F.verdict("rcm_error_rms_m.left", value, band, True, "target_touch") == "in"
    # the tolerance is stated, with its reason, and tied to the guard's warning
    tol = F.tolerance("rcm_error_rms_m.left", "target_touch")
    assert tol.absolute == pytest.approx(F.RCM_WARN_M / 5) and "RCM warning" in tol.reason
    assert F.verdict("rcm_error_rms_m.left", hi + 0.2e-3, band, True, "target_touch") == "worse"


def test_every_tolerance_says_why_and_the_time_band_ends_at_the_proficiency_time():
    for name, tol in F.TOLERANCES.items():
        assert tol.reason and tol.absolute >= 0 and tol.relative >= 0, name
    assert PROFICIENCY_MARGIN == pytest.approx(1 + F.TIME_MARGIN)
    ref = load_reference("target_touch")
    band = F.judged_band("completion_time_s", ref, "target_touch")
    assert band.hi == pytest.approx(ref.proficiency_time_s)


def test_a_task_overrides_a_tolerance_in_its_spec():
    assert F.tolerance("drops", "peg_transfer").absolute == 0.0  # every drop counts (its spec)
    assert F.tolerance("placements", "peg_transfer") == F.TASK_COUNT_TOLERANCE  # a count of its own
    assert F.tolerance("economy_of_motion.right", "target_touch").absolute == 1.0
    assert F.tolerance("economy_of_motion.right", "peg_transfer") == F.TOLERANCES["economy_of_motion"]
    with pytest.raises(ValueError, match="must be a roboscope_gym.tasks.spec.Tolerance"):
        replace(REGISTRY["peg_transfer"], tolerances={"drops": 0.0})
    with pytest.raises(ValueError, match="give its reason"):
        Tolerance(1.0)


def test_the_scripted_experts_own_runs_beyond_its_reference_are_in_every_band():
    """The expert on seeds its reference did not see (100, 103 and 108 put its economy of motion
    at 0.26-0.32 and 0.002, its reference's 10th-90th percentiles 0.80-1.0 and 0.29-0.99) is
    judged no worse than itself: no metric outside its band, no finding."""
    ref = load_reference("target_touch")
    for ep in expert_episodes("target_touch", (100, 103, 108)):
        s = score_episode(ep, ref)
        assert s.success and s.passed
        worse = {k: v for k, v in s.against_band.items() if v[3] == "worse"}
        assert worse == {}, (ep.seed, worse)
        assert s.findings == [], (ep.seed, [f.line() for f in s.findings])


def _barely_moved(task="target_touch", n=250):
    """An attempt that barely moved (2 mm/s for 10 s) and ran out of time: nothing touched."""
    return synthetic(task, n=n, speed=0.002, success=False, end_reason="time", task_metrics={"targets_touched": 1.0})


def test_an_unfinished_attempt_is_not_better_for_what_it_did_not_do():
    ref = load_reference("target_touch")
    ep = _barely_moved()
    m = episode_metrics(ep)
    s = score_episode(ep, ref, m)
    v = {k: x[3] for k, x in s.against_band.items()}
    # a path and a depth far under the expert's: not "better" when the task was not done
    assert m["path_length_m.left"] < ref.bands["path_length_m.left"][0] / 10
    for name in ("path_length_m.left", "path_length_m.right", "depth_m.left", "submovements.left",
                 "completion_time_s"):
        assert v[name] == "unfinished", name
    # judged as usual where doing less is not what made it so: a finished attempt of that path is better
    finished = F.judge(m, ref, "target_touch", finished=True)
    assert finished["path_length_m.left"][3] == "better"
    assert v["rcm_error_rms_m.left"] == "in"


def test_findings_rank_the_unfinished_task_first_and_say_it_in_words():
    ref = load_reference("target_touch")
    s = score_episode(_barely_moved(), ref)
    first = s.findings[0]
    assert first.kind == "outcome" and first.text.startswith("targets 1 of 4, time ran out")
    assert "3 targets not touched" in first.text and first.points == 100.0
    assert s.outcome.text == "targets 1 of 4" and s.outcome.fraction == 0.25
    # no finding repeats what the outcome says (the touches), none is "better"
    assert not [f for f in s.findings if f.metric == "touches"]


def test_a_long_path_is_a_finding_in_words_with_its_ratio():
    """A finished attempt whose left tool travelled 3x the reference's path."""
    ref = load_reference("target_touch")
    median = ref.medians["path_length_m.left"]
    n = 700
    ep = synthetic("target_touch", n=n, speed=3 * median / (n / 25), task_metrics={"targets_touched": 4.0})
    ep.tip[:, 1] = ep.tip[0, 1]  # the right tool still
    s = score_episode(ep, ref)
    path = next(f for f in s.findings if f.metric.startswith("path_length_m"))
    assert path.kind == "band" and path.text.startswith("your left tool travelled 3.0x the reference's path")
    assert path.advice == "plan each move" and path.severity > 1
    assert F.work_on(s.findings)[0].kind != "outcome"


def test_penalties_cost_points_of_the_reference_score():
    ref = load_reference("target_touch")
    found = F.findings("target_touch", {}, {}, ref, success=True, end_reason="done", time_s=30.0,
                       penalties={"rcm_warnings": 20.0}, failing_errors=[],
                       outcome=Outcome("targets 4 of 4", 1.0))
    (f,) = found
    assert f.kind == "penalty" and f.points == pytest.approx(20.0 / ref.raw_score * 100)
    assert f.text == f"RCM warnings cost 20 s of penalty, {f.points:.0f} points" and "pivot" in f.advice


@pytest.mark.parametrize("task", PACKAGE_TASKS)
def test_every_task_declares_its_outcome_in_its_own_words(task):
    spec = REGISTRY[task]
    assert spec.outcome is not None, f"{task}'s spec declares no outcome"
    nothing = F.outcome_of(task, {}, {}, False)
    assert isinstance(nothing, Outcome) and nothing.fraction == 0.0 and nothing.missing


def test_the_outcomes_of_the_tasks():
    assert F.outcome_of("target_touch", {"targets_touched": 1.0}, {}, False).text == "targets 1 of 4"
    assert F.outcome_of("target_touch", {"targets_touched": 2.0}, {"n_targets": 2}, True).text == "targets 2 of 2"
    pressed = F.outcome_of("target_touch", {"targets_touched": 4.0, "peak_floor_force_N": 2.6}, {}, False)
    assert pressed.fraction == 1.0 and pressed.missing == "the floor force peaked at 2.6 N, over the 2 N limit"
    peg = F.outcome_of("peg_transfer", {"transfers_done": 9.0, "transfers_total": 12.0}, {}, False)
    assert peg.text == "transfers 9 of 12" and peg.fraction == 0.75 and peg.missing == "3 transfers not done"
    press = F.outcome_of("tissue_press", {"presses_done": 2.0}, {}, False)
    assert press.text == "presses held 2 of 3" and press.missing == "1 press not held at depth"
    trace = F.outcome_of("pattern_trace", {"coverage": 0.5, "in_band_fraction": 0.95}, {}, False)
    assert trace.text.startswith("circle traced 50 % (95 % needed)") and trace.fraction == pytest.approx(0.5 / 0.95)
    track = F.outcome_of("trajectory_tracking", {"path_done": 1.0, "tracking_rmse_m": 0.002}, {}, False)
    assert track.missing == "the tracking error over 1.5 mm RMS"
    reach = F.outcome_of("target_reach", {"distance_m": 0.0052}, {}, False)
    assert reach.text == "5.2 mm from the target at the end (within 3 mm needed)"


def test_a_task_without_an_outcome_hook_says_finished_or_not():
    spec = TaskSpec(name="elsewhere_task", gym_id="Other/Elsewhere-v0", task="x.y:Z")
    assert spec.outcome is None
    assert F.outcome_of("not_registered", {}, {}, True).text == "task finished"


def test_who_drove_an_attempt():
    assert not_own("keyboard") == [] and not_own("synthetic") == [] and not_own("") == []
    assert not_own("expert") == ["driven by the scripted expert"]
    assert not_own("policy") == ["driven by a trained policy"]
    assert not_own("keyboard", {"policy": "act", "frames_by_mode": {"off": 10, "shared": 3}}) == [
        "with learned assistance (act)"]
    assert not_own("keyboard", {"frames_by_mode": {"off": 10}}) == []  # assistance offered, never on
    assert not_own("keyboard", interventions=[{"kind": "takeover", "t_s": 3.04}, {"kind": "estop", "t_s": 5}]) == [
        "the supervisor took over at 3.0 s", "emergency stop by the supervisor at 5.0 s"]
    assert not_own("keyboard", hardware_stop={"reason": "fault"}) == ["ended by the real arms' stop (fault)"]
    # a metadata line: the field is optional (older recordings have none), and checked where present
    line = {"episode_index": 3, "device": "keyboard", "mode": "remote"}
    assert not_own_of_line(line) == []
    assert not_own_of_line({**line, "interventions": [{"kind": "estop", "t_s": 1.0}]}) == [
        "emergency stop by the supervisor at 1.0 s"]
    with pytest.raises(ValueError, match="episode 3: 'interventions' must be a list"):
        not_own_of_line({**line, "interventions": {"kind": "estop"}})


def test_proficiency_follows_fls_two_in_a_row_then_ten_more():
    p = F.proficiency_progress
    assert p([]) == F.Proficiency(run=0, in_a_row=False, more=0, proficient=False)
    assert p([True, False, True]).in_a_row is False and p([True, False, True]).run == 1
    two = p([False, True, True])
    assert two.in_a_row and two.more == 0 and not two.proficient
    assert two.text() == "proficiency (FLS): 2 in a row done, 0 of 10 more passes"
    # the ten more need not be in a row
    mixed = [True, True] + [True, False] * 9 + [True]
    assert p(mixed).more == 10 and p(mixed).proficient
    assert p([True, True] + [True] * 9).more == 9 and not p([True, True] + [True] * 9).proficient
    assert p([True] * 12).short() == "proficient"
    assert p([False]).text() == "proficiency (FLS): 0 of 2 passes in a row, then 10 more"


def test_focus_areas_rank_what_came_up_most_and_cost_most():
    out = F.Finding("outcome", "success", "targets 1 of 4, time ran out", "finish the task first", points=100.0)
    path = F.Finding("band", "path_length_m.left", "your left tool travelled 3.0x", "plan each move", severity=4.0)
    path_r = F.Finding("band", "path_length_m.right", "your right tool travelled 2.0x", "plan each move", severity=2.0)
    idle = F.Finding("band", "idle_time_s.left", "your left tool stood still 30 s", "plan", severity=9.0)
    focus = F.focus_areas([[path, idle], [out, path_r], [path]])
    assert [f.finding.metric for f in focus] == ["success", "path_length_m.left", "idle_time_s.left"]
    assert focus[1].seen == 3 and focus[1].line().endswith("(in 3 of the last 3 attempts)")
    assert np.isclose(focus[0].finding.points, 100.0)


def test_the_docs_state_every_tolerance_with_its_reason():
    from pathlib import Path

    text = (Path(__file__).parents[2] / "docs" / "assessment.md").read_text()
    rows = {line.split("|")[1].strip(" `"): line for line in text.splitlines() if line.startswith("| `")}
    for name, tol in F.TOLERANCES.items():
        assert name in rows, f"docs/assessment.md has no tolerance row for {name}"
        assert rows[name].rstrip(" |").endswith(tol.reason), name
        assert f"| {100 * tol.relative:g} % |" in rows[name], name
        assert ("| yes |" in rows[name]) == (name in F.EXTENSIVE), name
