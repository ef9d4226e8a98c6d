"""Trajectory tracking: the paper's truncated cone and pyramid, followed with the tool tip. The task is
`task.TrajectoryTracking`, its scripted expert `expert.TrajectoryTrackingExpert`; `SPEC` registers
it (`roboscope_gym.tasks.spec`)."""

from roboscope_gym.tasks.spec import TaskSpec

SPEC = TaskSpec(
    name="trajectory_tracking",
    gym_id="RoboScope/TrajectoryTracking-v1",
    task="roboscope_gym.tasks.trajectory_tracking.task:TrajectoryTracking",
    expert="roboscope_gym.tasks.trajectory_tracking.expert:TrajectoryTrackingExpert",
    outcome="roboscope_gym.tasks.trajectory_tracking.assessment:outcome",
    cutoff_time=60.0,
    versions=(
        ('v0', '2026-12-13',
         'first registered: reward 1 - tanh(error / 5 mm) per step'),
        ('v1', '2026-12-15',
         ('the default reward is dense: (1 - error / 2 cm) + exp(-error / 1.5 mm) (the old one is '
          "reward_type='tanh'); and every task: the physics step 4 ms with an 8 ms contact time "
          'constant, sleeping bodies, octagonal port rims (13 Dec 2026); a measured safety stop '
          "truncates the episode by default (safety_stop='truncate'), the tip target keeps clear of"
          ' walls and floor, commands past 41 degrees of tilt refused (15 Dec 2026)'
          "; the camera images (24 Dec 2026, before the first release: not a new version): the "
          "endoscope's shadow-casting light and the task's markers (the active target, its tool); "
          "state, reward and success unchanged")),
    ),
)
