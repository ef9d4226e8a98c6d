"""A task added from outside the package: one folder (tests/tasks/point_touch: its task, expert,
assessment hooks and spec), registered with `register_task`, and found everywhere a task is used:
`gym.make`, `roboscope eval`, `roboscope record`, `roboscope score reference`, the scorecard, the
report and the simulation's hashes. Nothing else in the repository names it."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from typer.testing import CliRunner

from roboscope_gym.tasks import REGISTRY, make_expert, register_task, resolve_task_name

FOLDER = Path(__file__).parent  # tests/tasks: the point_touch folder beside this module


@pytest.fixture(scope="module")
def point_touch():
    """The folder's task registered for this module's tests, and taken out again after them (the
    registry is the process's: other tests iterate it)."""
    sys.path.insert(0, str(FOLDER))
    try:
        import point_touch

        spec = register_task(point_touch.SPEC)
        yield spec
    finally:
        REGISTRY.pop("point_touch", None)
        gym.registry.pop("TestTasks/PointTouch-v0", None)
        for name in [m for m in sys.modules if m == "point_touch" or m.startswith("point_touch.")]:
            del sys.modules[name]
        sys.path.remove(str(FOLDER))


def _cli(*args: str):
    from roboscope_gym.cli import app

    result = CliRunner().invoke(app, list(args), catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return result


def test_gym_make_runs_the_task_and_its_expert_succeeds(point_touch):
    assert resolve_task_name("PointTouch-v0") == resolve_task_name("TestTasks/PointTouch-v0") == "point_touch"
    env = gym.make("TestTasks/PointTouch-v0")
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=3)
    u = env.unwrapped
    assert u.task_name == "point_touch" and u.observation_names["environment_state"][:3] == ("point.x", "point.y", "point.z")
    expert = make_expert("point_touch")
    expert.reset(u.view, u.task)
    for _ in range(env.unwrapped.max_episode_steps):
        obs, r, term, trunc, info = env.step(expert(u.view, u.task, obs))
        if term or trunc:
            break
    env.close()
    assert term and info["is_success"] and ("touch", 0) in info["task_events"]
    assert set(info["reward_terms"]) == {"distance", "touched"}


def test_its_name_or_id_refuses_a_second_task(point_touch):
    from dataclasses import replace

    assert register_task(point_touch) is point_touch  # the same spec again: nothing changes
    with pytest.raises(ValueError, match="registered already"):
        register_task(replace(point_touch, hash_steps=10))
    with pytest.raises(ValueError, match="is a version of task 'point_touch'"):
        register_task(replace(point_touch, name="point_touch_two", gym_id="TestTasks/PointTouch-v3", versions=()))


def test_eval_record_reference_scorecard_and_report_find_it(point_touch, tmp_path):
    from roboscope_gym.assessment.episode import load_episodes
    from roboscope_gym.assessment.scorecard import YELLOW, WHITE, scorecard
    from roboscope_gym.assessment.scores import load_reference, score_episode

    # roboscope eval: the expert, seeded episodes, the task's metrics
    _cli("eval", "--task", "PointTouch-v0", "--policy", "expert", "--episodes", "2", "--out", str(tmp_path / "eval"))
    results = json.loads(next((tmp_path / "eval").glob("*.json")).read_text())
    assert "point_touch" in json.dumps(results) and results["success_rate"] == 1.0

    # roboscope score reference: from the scripted expert, to a file (the task ships none)
    ref_path = tmp_path / "ref.json"
    _cli("score", "reference", "--task", "point_touch", "--episodes", "3", "--out", str(ref_path))
    ref = load_reference("point_touch", ref_path)
    assert ref.task == "point_touch" and ref.episodes == 3 and 0 < ref.time_s < 10
    assert "points_touched" in ref.bands  # the task's own metric is measured and banded

    # roboscope record: two expert episodes into a LeRobot dataset
    root = tmp_path / "rec"
    _cli("record", "--task", "point_touch", "--device", "expert", "--episodes", "2", "--root", str(root), "--no-camera",
         "--fast", "--no-window", "--trainee", "robot")
    eps = load_episodes(root)
    assert [e.task for e in eps] == ["point_touch"] * 2 and all(e.success for e in eps)

    # the scorecard: the task's own line from its hook; its penalty counted in the raw score
    ep = eps[0]
    card = scorecard(ep, ref)
    assert ("point touched 1   hard presses 0", WHITE) in card.lines()
    assert card.lines()[1] == ("point touched", WHITE)  # its own outcome hook's words, first
    assert card.task_counts == {"points_touched": 1, "hard_presses": 0} and card.passed is not None
    pressed = scorecard(ep, ref, metrics={**score_episode(ep, ref).metrics, "hard_presses": 1.0})
    assert ("point touched 1   hard presses 1", YELLOW) in pressed.lines()
    assert pressed.penalties["hard_presses"] == 5.0 and pressed.raw == pytest.approx(card.raw - 5.0) and pressed.raw > 0

    # roboscope report: the task's group, its penalties' words and its own section
    out = tmp_path / "report.html"
    _cli("report", str(root), "--reference", str(ref_path), "--out", str(out))
    html = out.read_text()
    assert 'data-task="point_touch"' in html and "<h3>Point touches</h3>" in html
    assert html.count('<table class="task-section"') == 1 and ">yes<" in html


def test_the_hashes_fingerprint_it(point_touch):
    from roboscope_gym.bench.hashes import expert_stream, random_stream

    a, b = expert_stream(point_touch.gym_id, 20), expert_stream(point_touch.gym_id, 20)
    assert a == b and a != expert_stream(point_touch.gym_id, 21)  # deterministic, and it fingerprints the run
    assert random_stream(point_touch.gym_id, 10) == random_stream(point_touch.gym_id, 10)
    env = gym.make(point_touch.gym_id)
    assert env.action_space.shape == (10,) and np.isfinite(env.reset(seed=0)[0]["environment_state"]).all()
    env.close()
