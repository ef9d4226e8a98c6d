"""Reach (goal-conditioned, for HER): bring the left tool tip to a target point. The task is
`task.TargetReach`, its scripted expert `expert.TargetReachExpert`; `SPEC` registers it
(`roboscope_gym.tasks.spec`)."""

from roboscope_gym.tasks.spec import TaskSpec

SPEC = TaskSpec(
    name="target_reach",
    gym_id="RoboScope/TargetTouchGoal-v1",
    task="roboscope_gym.tasks.target_reach.task:TargetReach",
    expert="roboscope_gym.tasks.target_reach.expert:TargetReachExpert",
    outcome="roboscope_gym.tasks.target_reach.assessment:outcome",
    kind="goal",
    cutoff_time=10.0,
    versions=(
        ('v0', '2026-12-13',
         'first registered'),
        ('v1', '2026-12-15',
         ('a NaN goal counts as a miss in compute_reward; and every task: the physics step 4 ms '
          'with an 8 ms contact time constant, sleeping bodies, octagonal port rims (13 Dec 2026); '
          "a measured safety stop truncates the episode by default (safety_stop='truncate'), the "
          'tip target keeps clear of walls and floor, commands past 41 degrees of tilt refused (15 '
          'Dec 2026)'
          "; the camera images (24 Dec 2026, before the first release: not a new version): the "
          "endoscope's shadow-casting light and the task's markers (the active target, its tool); "
          "state, reward and success unchanged")),
    ),
)
