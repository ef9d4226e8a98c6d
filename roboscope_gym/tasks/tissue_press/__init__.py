"""Tissue press: press a foam block to target depths with the tool tip and hold each. The task is
`task.TissuePress`, its scripted expert `expert.TissuePressExpert`; `SPEC` registers it
(`roboscope_gym.tasks.spec`)."""

from roboscope_gym.tasks.spec import TaskMetric, TaskSpec

SPEC = TaskSpec(
    name="tissue_press",
    gym_id="RoboScope/TissuePress-v1",
    task="roboscope_gym.tasks.tissue_press.task:TissuePress",
    expert="roboscope_gym.tasks.tissue_press.expert:TissuePressExpert",
    events={"press": TaskMetric("presses", "-", "presses held at their depth", lower_is_better=False)},
    versions=(
        ('v0', '2026-12-13',
         'first registered'),
        ('v1', '2026-12-15',
         'Every task: the physics step 4 ms with an 8 ms contact time constant, sleeping bodies, '
         'octagonal port rims (13 Dec 2026); a measured safety stop truncates the episode by '
         "default (safety_stop='truncate'), the tip target keeps clear of walls and floor, "
         'commands past 41 degrees of tilt refused (15 Dec 2026)'),
    ),
)
