"""Pattern trace: the FLS pattern cut as tracing, a 5 cm circle between two lines on gauze. The task is
`task.PatternTrace`, its scripted expert `expert.PatternTraceExpert`; `SPEC` registers it
(`roboscope_gym.tasks.spec`)."""

from roboscope_gym.tasks.spec import TaskMetric, TaskSpec

SPEC = TaskSpec(
    name="pattern_trace",
    gym_id="RoboScope/PatternTrace-v1",
    task="roboscope_gym.tasks.pattern_trace.task:PatternTrace",
    expert="roboscope_gym.tasks.pattern_trace.expert:PatternTraceExpert",
    outcome="roboscope_gym.tasks.pattern_trace.assessment:outcome",
    events={"band_exit": TaskMetric("band_exits", "-", "times the tip left the pattern's band while in contact")},
    penalties={"band_exits": 2.0},  # s per exit from the band while in contact (ours: docs/assessment.md)
    penalty_words={"band_exits": "band exits", "band_deviation": "off the band"},
    advice={"band_exits": "slow down on the curve", "band_deviation": "keep the tip between the lines"},
    extra_penalties="roboscope_gym.tasks.pattern_trace.assessment:extra_penalties",
    report_section="roboscope_gym.tasks.pattern_trace.assessment:report_section",
    fls_hand=(300.0, 98.0),
    cutoff_time=300.0,
    versions=(
        ('v0', '2026-12-13',
         'first registered'),
        ('v1', '2026-12-15',
         ("a reward term 'approach' = -0.1 x the tip's distance to the circle on the gauze / 5 cm "
          'while not in light contact; and every task: the physics step 4 ms with an 8 ms contact '
          'time constant, sleeping bodies, octagonal port rims (13 Dec 2026); a measured safety '
          "stop truncates the episode by default (safety_stop='truncate'), the tip target keeps "
          'clear of walls and floor, commands past 41 degrees of tilt refused (15 Dec 2026)'
          "; the camera images (24 Dec 2026, before the first release: not a new version): the "
          "endoscope's shadow-casting light and the task's markers (the active target, its tool); "
          "state, reward and success unchanged")),
    ),
)
