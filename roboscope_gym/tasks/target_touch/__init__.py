"""Target touch: touch a sequence of targets on the box floor with the tool tips, gently. The task is
`task.TargetTouch`, its scripted expert `expert.TargetTouchExpert`; `SPEC` registers it
(`roboscope_gym.tasks.spec`)."""

from roboscope_gym.tasks.spec import TaskMetric, TaskSpec, Tolerance

SPEC = TaskSpec(
    name="target_touch",
    gym_id="RoboScope/TargetTouch-v1",
    task="roboscope_gym.tasks.target_touch.task:TargetTouch",
    expert="roboscope_gym.tasks.target_touch.expert:TargetTouchExpert",
    outcome="roboscope_gym.tasks.target_touch.assessment:outcome",
    events={"touch": TaskMetric("touches", "-", "targets touched", lower_is_better=False)},
    # measured: the scripted expert's own runs on 16 seeds beyond its reference's (100-115) range from
    # 0.0 to 1.0 in economy of motion with the scene (a tool that goes out and back without a pause
    # is one movement that returns where it began): here it does not tell skill, so any value is in
    tolerances={"economy_of_motion": Tolerance(1.0, reason="the expert's own runs range 0-1 with the scene "
                                               "(16 seeds measured): it does not tell skill in this task")},
    cutoff_time=60.0,
    versions=(
        ('v0', '2026-12-13',
         'first registered: environment_state of 11'),
        ('v1', '2026-12-15',
         ('targets at most 2 cm past the centre line (13 Dec); environment_state of 14: the active '
          'target from the active tip appended; and every task: the physics step 4 ms with an 8 ms '
          'contact time constant, sleeping bodies, octagonal port rims (13 Dec 2026); a measured '
          "safety stop truncates the episode by default (safety_stop='truncate'), the tip target "
          'keeps clear of walls and floor, commands past 41 degrees of tilt refused (15 Dec 2026)'
          "; the camera images (24 Dec 2026, before the first release: not a new version): the "
          "endoscope's shadow-casting light and the task's markers (the active target, its tool); "
          "state, reward and success unchanged")),
    ),
)
