"""Tissue press: press a foam block to target depths with the tool tip and hold each. The task is
`task.TissuePress`, its scripted expert `expert.TissuePressExpert`; `SPEC` registers it
(`roboscope_gym.tasks.spec`)."""

from roboscope_gym.tasks.spec import TaskMetric, TaskSpec, Tolerance

SPEC = TaskSpec(
    name="tissue_press",
    gym_id="RoboScope/TissuePress-v1",
    task="roboscope_gym.tasks.tissue_press.task:TissuePress",
    expert="roboscope_gym.tasks.tissue_press.expert:TissuePressExpert",
    outcome="roboscope_gym.tasks.tissue_press.assessment:outcome",
    events={"press": TaskMetric("presses", "-", "presses held at their depth", lower_is_better=False)},
    # the press depths, drawn per scene (3-8 mm), set the force on the foam: the scripted expert's own
    # runs on 16 seeds beyond its reference's (100-115) peak up to 7.8 N, hold over 5 N up to 2.3 s and
    # warn of force up to 8 times; on 80 more (1000-1079, `roboscope bench tolerance`) up to 7.8 N,
    # 3.24 s over 5 N with one tool (the reference's 8 runs reach 1.04 s with the right tool, 1.63 s
    # with the left: 1.5 s of tolerance judged 3 of 20 of the expert's own runs worse) and 11 warnings
    # (the reference's 90th percentile 4.6): the over-5-N time and the warnings are widened to cover
    # them with a margin; a trainee is judged beyond that
    tolerances={
        "force_tissue_peak_N": Tolerance(2.0, 0.25, "the press depth, drawn per scene, sets the force: the "
                                         "expert's own presses differ by 2 N"),
        "force_tissue_over_s": Tolerance(2.5, reason="a deep press holds the foam over 5 N while it is held: the "
                                         "expert's own deepest presses up to 3.2 s"),
        "safety_warnings": Tolerance(8.0, 0.25, "a deep press warns of force by itself: the expert's own runs up "
                                     "to 12 times (the force judged at every physics step)"),
    },
    cutoff_time=60.0,
    versions=(
        ('v0', '2026-12-13',
         'first registered'),
        ('v1', '2026-12-15',
         ('Every task: the physics step 4 ms with an 8 ms contact time constant, sleeping bodies, '
          'octagonal port rims (13 Dec 2026); a measured safety stop truncates the episode by '
          "default (safety_stop='truncate'), the tip target keeps clear of walls and floor, "
          'commands past 41 degrees of tilt refused (15 Dec 2026)'
          "; the camera images (24 Dec 2026, before the first release: not a new version): the "
          "endoscope's shadow-casting light and the task's markers (the active target, its tool); "
          "state, reward and success unchanged")),
    ),
)
