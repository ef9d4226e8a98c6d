"""Task rewards, success detection and metrics, driven by hand-made situations."""

import gymnasium as gym
import numpy as np
import pytest

import roboscope_gym  # noqa: F401  (registers the environments)
from roboscope_gym.tasks import REGISTRY, make_task, task_class


def test_make_task_names_the_choices():
    with pytest.raises(ValueError, match="unknown task 'suture'; choose one of"):
        make_task("suture")
    assert set(REGISTRY) >= {"trajectory_tracking", "target_touch", "target_reach", "pattern_trace", "tissue_press"}


def test_target_touch_counts_a_touch_only_within_the_radius():
    env = gym.make("RoboScope/TargetTouch-v1", task_kwargs={"reward_type": "sparse"})
    env.reset(seed=5)
    t = env.unwrapped.task
    assert t.active == 0
    r = t.update(env.unwrapped.view)  # the tool is at home, far from the target
    assert r == 0.0 and t.active == 0 and not t.success(env.unwrapped.view)
    # move the first target under the left tip: the next update counts it
    t.targets[0] = env.unwrapped.tool_tip(0) + np.array([0.0, 0.0, -0.002])
    assert t.update(env.unwrapped.view) == 1.0 and t.active == 1
    with pytest.raises(ValueError, match="reward_type"):
        make_task("target_touch", reward_type="shaped")


def test_target_touch_dense_reward_grows_as_the_tip_nears():
    env = gym.make("RoboScope/TargetTouch-v1")
    env.reset(seed=1)
    u = env.unwrapped
    t = u.task
    far = t.update(u.view)
    t.targets[0] = u.tool_tip(0) + np.array([0.0, 0.0, -0.02])
    near = t.update(u.view)
    assert near > far


def test_target_touch_near_scale_adds_a_magnified_copy_of_the_error_and_changes_nothing_else():
    plain = gym.make("RoboScope/TargetTouch-v1")
    near = gym.make("RoboScope/TargetTouch-v1", task_kwargs={"near_scale": 0.003})
    a, _ = plain.reset(seed=3)
    b, _ = near.reset(seed=3)
    names = near.unwrapped.observation_names["environment_state"]
    assert len(plain.unwrapped.observation_names["environment_state"]) == 14 and len(names) == 17
    assert names[-3:] == ("to_target_near.x", "to_target_near.y", "to_target_near.z")
    np.testing.assert_array_equal(b["environment_state"][:14], a["environment_state"])
    to_target = b["environment_state"][11:14]
    # the target is centimetres off at reset: the magnified copy is saturated at the scale, with its sign
    assert np.abs(to_target).max() > 0.01
    np.testing.assert_allclose(b["environment_state"][14:], 0.003 * np.tanh(to_target / 0.003), rtol=0, atol=1e-15)
    # a millimetre near the target: nearly linear (tanh(1/3) = 0.32), so 1 mm stays about 1 mm
    u = near.unwrapped
    u.task.targets[0] = u.tool_tip(0) + np.array([0.001, 0.0, 0.0])
    s = u.task.observe(u.view)
    assert 0.00095 < s[14] < 0.00097 and abs(s[15]) < 1e-12
    a2, *_ = plain.step(np.zeros(10))
    b2, *_ = near.step(np.zeros(10))
    np.testing.assert_array_equal(b2["agent_pos"], a2["agent_pos"])  # the option is only an observation
    for bad in (0.0, -0.001, 0.2, "3 mm"):
        with pytest.raises(ValueError, match="near_scale"):
            make_task("target_touch", near_scale=bad)


def test_trajectory_tracking_success_needs_a_small_rmse():
    env = gym.make("RoboScope/TrajectoryTracking-v1")
    env.reset(seed=0)
    u = env.unwrapped
    t = u.task
    t.k = len(t.targets)  # at the end of the path
    t.errors = [0.001] * 10
    assert t.done(u.view) and t.success(u.view)
    t.errors = [0.003] * 10
    assert not t.success(u.view)


def test_goal_reward_is_vectorised():
    goals = np.array([[0, 0, 0], [0, 0, 0.002], [0, 0, 0.01], [1, 0, 0]])
    r = task_class("target_reach")().compute_reward(np.zeros((4, 3)), goals, None)
    assert r.tolist() == [0.0, 0.0, -1.0, -1.0]
    # the curriculum knob moves the sparse reward's radius; the dense reward is -distance / 5 cm
    wide = task_class("target_reach")(success_radius=0.012).compute_reward(np.zeros((4, 3)), goals, None)
    assert wide.tolist() == [0.0, 0.0, 0.0, -1.0]
    dense = task_class("target_reach")(reward_type="dense").compute_reward(np.zeros((2, 4, 3)), np.stack([goals, goals]), None)
    assert dense.shape == (2, 4) and np.allclose(dense[0], [0.0, -0.04, -0.2, -20.0])


def test_tissue_press_hold_and_trace():
    env = gym.make("RoboScope/TissuePress-v1", task_kwargs={"n_presses": 1, "arm": 0})
    env.reset(seed=0)
    u = env.unwrapped
    t = u.task
    assert t.depth(u.view) < 0  # the tip starts above the foam
    t.update(u.view)
    assert t.held == 0.0 and len(t.trace) == 1
    t.depths[0] = t.depth(u.view)  # pretend the target is where the tip is: holding counts
    for _ in range(int(1.0 / u.dt)):
        t.update(u.view)
    assert t.done_presses == 1 and t.success(u.view)


def test_pattern_trace_scores_only_contact_in_the_band():
    env = gym.make("RoboScope/PatternTrace-v1", task_kwargs={"arm": 0})
    env.reset(seed=0)
    u = env.unwrapped
    t = u.task
    t.update(u.view)  # the tip is in the air: nothing counts
    assert t.contact_samples == 0 and t.coverage == 0.0 and not t.success(u.view)


def test_pattern_trace_outcome_and_success_rule_share_their_thresholds(monkeypatch):
    """The outcome's words ("circle traced 93 % (95 % needed) ...") and what is missing agree with
    the task's success rule on every state, the thresholds' edges included; and they are one figure
    each (`task.COVERAGE_NEEDED`, `IN_BAND_NEEDED`): moving it moves the rule, the text and the report's note."""
    from roboscope_gym.tasks.pattern_trace import assessment as pa
    from roboscope_gym.tasks.pattern_trace import task as pt

    env = gym.make("RoboScope/PatternTrace-v1", task_kwargs={"arm": 0})
    env.reset(seed=0)
    u = env.unwrapped
    t = u.task

    def state(sectors: int, in_band: int, samples: int = 100):
        t.covered[:] = False
        t.covered[:sectors] = True
        t.in_band_samples, t.contact_samples = in_band, samples
        ok = t.success(u.view)
        return ok, pa.outcome(t.metrics(u.view), {}, ok)

    def agree():
        for sectors in (0, 60, 68, 69, 70, 72):  # 68/72 = 94.4 %, 69/72 = 95.8 %
            for in_band in (0, 80, 89, 90, 91, 100):
                ok, out = state(sectors, in_band)
                cover_short = sectors / pt.SECTORS < pt.COVERAGE_NEEDED
                band_short = in_band / 100 < pt.IN_BAND_NEEDED
                assert ok == (not cover_short and not band_short), (sectors, in_band)
                assert ("not traced far enough" in out.missing) == (cover_short and not ok), (sectors, in_band)
                assert ("outside the band" in out.missing) == (band_short and not ok), (sectors, in_band)
                assert f"({pa._pct(pt.COVERAGE_NEEDED)} needed)" in out.text
                assert f"({pa._pct(pt.IN_BAND_NEEDED)} needed)" in out.text

    agree()
    assert state(69, 90)[0] and not state(68, 90)[0] and not state(69, 89)[0]  # the edges: 95 % and 90 %
    # one figure each: moved, the rule, the outcome's text and the report's note follow it
    monkeypatch.setattr(pt, "COVERAGE_NEEDED", 0.8)
    monkeypatch.setattr(pt, "IN_BAND_NEEDED", 0.5)
    agree()
    assert state(60, 50)[0] and "(80 % needed)" in state(60, 50)[1].text
    assert "80 % of the circle covered with 50 %" in pa.report_section([]).note


def test_peg_transfer_scene_and_drop_detection():
    env = gym.make("RoboScope/PegTransfer-v1", task_kwargs={"n_objects": 2, "round_trip": False})
    env.reset(seed=0)
    u = env.unwrapped
    t = u.task
    assert len(t.legs) == 2 and all(t.on_peg(u.view, k) == t.legs[k][1] for k in range(2))  # on their start pegs
    assert t.in_view(u.view, np.array([0.0, 0.0, 0.01]))  # the board's centre is in the endoscope's view
    assert not t.in_view(u.view, np.array([0.0, -0.5, 0.01]))  # far in front of the box is not
    # lift object 0 off its peg by hand (as if a jaw had it), then let it fall onto the board
    k = 0
    t.was_held[k] = True
    adr = t.qadr[k]
    u.data.qpos[adr : adr + 3] = [0.0, 0.035, 0.02]  # over the board, away from every peg
    for _ in range(50):
        env.step(np.zeros(10))
    assert t.drops == 1 and t.drops_outside_view == 0
    assert not t.success(u.view)
    with pytest.raises(ValueError, match="n_objects"):
        make_task("peg_transfer", n_objects=7)


def test_peg_transfer_counts_the_experts_grasps_and_no_spurious_failure():
    """The expert opens its jaws only to 0.26 rad for a fin and the jaws start closed: the single
    transfer is one grasp by each tool and no failed grasp (the start is not an attempt)."""
    from roboscope_gym.tasks import make_expert

    env = gym.make("RoboScope/PegTransfer-v1", task_kwargs={"n_objects": 1, "round_trip": False})
    obs, _ = env.reset(seed=0)
    u = env.unwrapped
    t, expert = u.task, make_expert("peg_transfer")
    expert.reset(u.view, t)
    for _ in range(400):
        obs, _, term, trunc, _ = env.step(expert(u.view, t, obs))
        if term or trunc:
            break
    assert t.success(u.view)
    assert (t.grasps, t.failed_grasps) == (2, 0)
    # a jaw closing on nothing, from open, is one failed grasp once judged
    u2 = gym.make("RoboScope/PegTransfer-v1", task_kwargs={"n_objects": 1, "round_trip": False}).unwrapped
    u2.reset(seed=0)
    a = np.zeros(10)
    for grasp, steps in ((-1.0, 15), (1.0, 25)):  # open (jaw command -1), then close (+1), in free space
        a[4] = grasp
        for _ in range(steps):
            u2.step(a)
    assert (u2.task.grasps, u2.task.failed_grasps) == (0, 1)


def test_peg_transfer_state_shows_the_grip_points_and_the_target_peg_and_the_expert_holds_its_grasp():
    """The state's relative features are the fins' grip points less the tips and the target peg
    less the object (the target peg is in the state nowhere else); the expert grips where
    `left_to_grip` is about zero, and while a tool holds the object its grasp command is the full
    +1 every step (a function of what the state shows), not a pulse followed by zeros."""
    from roboscope_gym.tasks import make_expert
    from roboscope_gym.tasks.peg_transfer.task import grip_point, peg_top

    env = gym.make("RoboScope/PegTransfer-v1", task_kwargs={"n_objects": 1, "round_trip": False})
    obs, _ = env.reset(seed=0)
    u = env.unwrapped
    t, expert = u.task, make_expert("peg_transfer")
    names = t.state_names()
    at = {n: i for i, n in enumerate(names)}
    assert len(names) == 22 and names[-9:] == [f"{f}.{c}" for f in ("left_to_grip", "right_to_grip", "to_peg")
                                               for c in "xyz"]
    expert.reset(u.view, t)
    held_cmds, grip_gaps = [], []
    for _ in range(400):
        s = obs["environment_state"]
        p, R = t.position(u.view, 0), t.rotation(u.view, 0)
        for arm, f in ((0, "left_to_grip"), (1, "right_to_grip")):
            np.testing.assert_allclose(s[at[f"{f}.x"]:at[f"{f}.x"] + 3], grip_point(p, R, arm) - u.view.tool_tip(arm),
                                       atol=1e-6)
        peg = np.array([*t.pegs[t.legs[0][2]], peg_top()])
        np.testing.assert_allclose(s[at["to_peg.x"]:at["to_peg.x"] + 3], peg - p, atol=1e-6)
        a = expert(u.view, t, obs)
        _, _, touch = t._contacts(u.view)
        if touch[0, 0] and not touch[0, 1] and p[2] > peg_top():  # the left tool carries it alone
            held_cmds.append(a[4])
        if a[4] > 0 and not held_cmds:  # the left jaws closing on the fin, before it is lifted
            grip_gaps.append(float(np.linalg.norm(s[at["left_to_grip.x"]:at["left_to_grip.x"] + 3])))
        obs, _, term, trunc, _ = env.step(a)
        if term or trunc:
            break
    assert t.success(u.view)
    assert len(held_cmds) > 50 and all(c == 1.0 for c in held_cmds), sorted(set(held_cmds))
    assert grip_gaps and max(grip_gaps) < 0.001, grip_gaps


def test_peg_transfer_expert_with_fully_open_jaws_holds_minus_one_until_it_grips():
    """`jaw_opening=1.0` (the demonstrations' option): the jaws open fully and the grasp command is
    the full -1 every step until the first grip, then +1 (no pulse then zeros), and the transfer
    still succeeds with one grasp per tool; an option the expert lacks, or an opening off its
    scale, is a clear error."""
    from roboscope_gym.tasks import make_expert

    env = gym.make("RoboScope/PegTransfer-v1", task_kwargs={"n_objects": 1, "round_trip": False})
    obs, _ = env.reset(seed=0)
    u = env.unwrapped
    t, expert = u.task, make_expert("peg_transfer", jaw_opening=1.0)
    expert.reset(u.view, t)
    left = []
    for _ in range(400):
        a = expert(u.view, t, obs)
        left.append(a[4])
        obs, _, term, trunc, _ = env.step(a)
        if term or trunc:
            break
    assert t.success(u.view) and (t.grasps, t.failed_grasps) == (2, 0)
    first_close = left.index(1.0)
    assert first_close > 50 and set(left[:first_close]) == {-1.0}, sorted(set(left[:first_close]))
    assert expert.grip_steps == 11  # 5 from 0.55, and 6 more for the wider stroke
    with pytest.raises(ValueError, match="takes no option 'opening'; its options: gain, brake, jaw_opening"):
        make_expert("peg_transfer", opening=1.0)
    with pytest.raises(ValueError, match=r"jaw_opening must be in \(0, 1\]"):
        make_expert("peg_transfer", jaw_opening=1.5)


def test_each_tasks_page_names_every_state_element_in_order():
    """A task's README.md (its folder's, the docs site's page quotes it) is the table of its
    observation: it must name what the code names, in order, and every metric."""
    import re

    for name, entry in REGISTRY.items():
        readme = entry.folder / "README.md"
        assert readme.is_file(), f"task {name} has no README.md in {entry.folder}"
        sec = readme.read_text()
        assert f"`{entry.gym_id}`" in sec.splitlines()[0], f"{readme}'s heading does not name {entry.gym_id}"
        names = list(dict.fromkeys(re.sub(r"^obj\d+\.", "obj<k>.", n) for n in make_task(name).state_names()))
        missing = [n for n in names if f"`{n}`" not in sec]
        assert not missing, (entry.gym_id, missing)
        where = [sec.index(f"`{n}`") for n in names]
        assert where == sorted(where), (entry.gym_id, "out of order")
        env = gym.make(entry.gym_id)
        _, info = env.reset(seed=0)
        env.close()
        undocumented = [k for k in info["metrics"] if f"`{k}`" not in sec]
        assert not undocumented, (entry.gym_id, undocumented)


def test_target_touch_expert_is_continuous_in_the_tips_error():
    """The expert's command changes little for a small change of the tip's horizontal error, also
    across the 2 mm where its goal used to switch between a 15 mm hover and the 1.5 mm touch (a
    step a policy cloned from the state blurs, coming down off the target), and a tip off the target
    is held up in proportion to how far off it is."""
    from roboscope_gym.tasks import make_expert

    env = gym.make("RoboScope/TargetTouch-v1")
    env.reset(seed=3)
    u = env.unwrapped
    t, expert = u.task, make_expert("target_touch")
    expert.reset(u.view, t)
    arm, target = t.arm_of(0), t.targets[0].copy()

    class View:  # the env's view with the active tip put where the test says
        at = target

        def tool_tip(self, a):
            return self.at if a == arm else u.view.tool_tip(a)

        def __getattr__(self, name):
            return getattr(u.view, name)

    view, commands = View(), []
    for e in np.arange(0.0, 0.02, 0.0001):  # 0 to 20 mm off the target, 5 mm above it
        view.at = target + np.array([e, 0.0, 0.005])
        commands.append(expert(view, t)[5 * arm : 5 * arm + 3])
    steps = np.abs(np.diff(np.array(commands), axis=0)).max(axis=1)
    assert steps.max() < 0.05, f"the command jumps by {steps.max():.2f} at {np.argmax(steps) * 0.1:.1f} mm"
    assert expert.height(0.0) == pytest.approx(expert.CLEARANCE)
    assert expert.height(0.003) > expert.height(0.001) > expert.CLEARANCE
    assert expert.height(0.5) == expert.HOVER
