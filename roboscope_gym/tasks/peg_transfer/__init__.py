"""Peg transfer (FLS): six objects across the board and back, with a mid-air hand-off. The task is
`task.PegTransfer`, its scripted expert `expert.PegTransferExpert`; `SPEC` registers it
(`roboscope_gym.tasks.spec`)."""

from roboscope_gym.tasks.spec import TaskMetric, TaskSpec, Tolerance

SPEC = TaskSpec(
    name="peg_transfer",
    gym_id="RoboScope/PegTransfer-v1",
    task="roboscope_gym.tasks.peg_transfer.task:PegTransfer",
    expert="roboscope_gym.tasks.peg_transfer.expert:PegTransferExpert",
    outcome="roboscope_gym.tasks.peg_transfer.assessment:outcome",
    events={
        "drop": TaskMetric("drops", "-", "objects dropped (not on a peg)", source="FLS-guide"),
        "drop_outside_view": TaskMetric("drops_outside_view", "-", "drops outside the endoscope's view (an FLS error)",
                                        source="FLS-guide"),
        "place": TaskMetric("placements", "-", "objects placed on their target peg", lower_is_better=False),
    },
    # s per unit (ours, docs/assessment.md): a drop costs about what picking it up again takes; a drop
    # outside the view is an FLS error (no pass); a jaw closure that caught nothing
    penalties={"drops": 10.0, "drops_outside_view": 30.0, "failed_grasps": 2.0},
    penalty_words={"drops": "drops", "drops_outside_view": "drops outside the view", "failed_grasps": "failed grasps"},
    fail_on=("drops_outside_view",),
    # a drop is an error FLS counts one by one: no leeway around the reference's none (ours)
    tolerances={"drops": Tolerance(0.0, reason="every drop is an error FLS counts"),
                "drops_outside_view": Tolerance(0.0, reason="a drop outside the view fails the attempt (FLS)")},
    fail_words={"drops_outside_view": "drop outside the view"},
    advice={"drops": "hold the object closed until it is on its peg",
            "drops_outside_view": "keep the object in the endoscope's view",
            "failed_grasps": "close the jaws around the object"},
    fls_hand=(300.0, 48.0),
    scorecard_lines="roboscope_gym.tasks.peg_transfer.assessment:scorecard_lines",
    report_section="roboscope_gym.tasks.peg_transfer.assessment:report_section",
    hash_steps=1500,
    cutoff_time=300.0,
    versions=(
        ('v0', '2026-12-13',
         'first registered'),
        ('v1', '2026-12-15',
         ("an object counts as held or on the board by any contact (13 Dec); a reward term 'reach' "
          "= -0.01 x the taker's tip-to-object distance / 10 cm; and every task: the physics step 4"
          ' ms with an 8 ms contact time constant, sleeping bodies, octagonal port rims (13 Dec '
          "2026); a measured safety stop truncates the episode by default (safety_stop='truncate'),"
          ' the tip target keeps clear of walls and floor, commands past 41 degrees of tilt refused'
          ' (15 Dec 2026)'
          "; the camera images (24 Dec 2026, before the first release: not a new version): the "
          "endoscope's shadow-casting light and the task's markers (the active target, its tool); "
          "state, reward and success unchanged; environment_state of 7n + 15 (25 Dec 2026, before the "
          "first release: not a new version): each tool's fin grip point less its tip and the target "
          "peg less the object appended, for the current transfer; the physics, reward and success "
          "unchanged")),
    ),
)
