"""A task from outside the package, in one folder: touch a point on the box floor with the left
tool (the tests add it with `roboscope_gym.tasks.register_task(SPEC)` and find it everywhere)."""

from roboscope_gym.tasks.spec import TaskMetric, TaskSpec

SPEC = TaskSpec(
    name="point_touch",
    gym_id="TestTasks/PointTouch-v0",
    task="point_touch.task:PointTouch",
    expert="point_touch.expert:PointTouchExpert",
    events={"touch": TaskMetric("points_touched", "-", "points touched", lower_is_better=False),
            "press": TaskMetric("hard_presses", "-", "touches that pressed the floor with over 1 N")},
    penalties={"hard_presses": 5.0},
    penalty_words={"hard_presses": "hard presses"},
    outcome="point_touch.assessment:outcome",
    scorecard_lines="point_touch.assessment:scorecard_lines",
    report_section="point_touch.assessment:report_section",
    reference=None,
    hash_steps=50,
    versions=(("v0", "2026-12-24", "first registered"),),
)
