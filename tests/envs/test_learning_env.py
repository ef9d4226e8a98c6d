"""The learner's options of the environments: exposed tools, velocities in the state,
reward components in info, the reach task's curriculum knob and dense reward."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import roboscope_gym  # noqa: F401
from roboscope_gym.envs.base import AGENT_POS_NAMES, RoboScopeEnv
from roboscope_gym.rcm.action import ActionError


def test_one_tool_is_the_shared_action_with_the_other_tool_at_rest():
    """An env exposing only the left tool steps exactly as the full env given the same numbers for
    the left tool and zeros for the right one (bit-identical physics)."""
    one = RoboScopeEnv("target_touch", tools="left")
    full = RoboScopeEnv("target_touch")
    assert one.action_space.shape == (5,) and one.action_names[0] == "left.in_out"
    assert one.observation_names["agent_pos"] == AGENT_POS_NAMES[:6] + ("left.jaw",)
    o1, _ = one.reset(seed=3)
    o2, _ = full.reset(seed=3)
    assert np.array_equal(o1["agent_pos"], np.r_[o2["agent_pos"][:6], o2["agent_pos"][12]])
    right0 = full.data.qpos[full.twin._qpos[1]].copy()
    rng = np.random.default_rng(0)
    for _ in range(15):
        a = rng.uniform(-1, 1, 5).astype(np.float32)
        o1, r1, *_ = one.step(a)
        o2, r2, *_ = full.step(np.r_[a, np.zeros(5, np.float32)])
        assert np.array_equal(one.data.qpos, full.data.qpos) and r1 == r2
    assert np.allclose(full.data.qpos[full.twin._qpos[1]], right0, atol=1e-3)  # the right tool held still
    with pytest.raises(ActionError, match=r"exposes only the left tool.*5 numbers"):
        one.step(np.zeros(10))


def test_task_tools_follow_the_task():
    assert RoboScopeEnv("target_reach", tools="task").tool_ids == (0,)
    assert RoboScopeEnv("trajectory_tracking", tools="task", task_kwargs={"arm": 1}).tool_ids == (1,)
    assert RoboScopeEnv("trajectory_tracking", tools="task").tool_ids == (0, 1)  # the tool is drawn per episode
    assert RoboScopeEnv("peg_transfer", tools="task").tool_ids == (0, 1)
    goal = gym.make("RoboScope/TargetTouchGoal-v1", tools="task", velocities=True)
    obs, _ = goal.reset(seed=0)
    assert goal.action_space.shape == (5,) and obs["observation"].shape == (6 + 1 + 6 + 3 + 3,)
    with pytest.raises(ValueError, match="unknown tools 'third'"):
        RoboScopeEnv("target_touch", tools="third")
    with pytest.raises(ValueError, match="velocities must be True or False"):
        RoboScopeEnv("target_touch", velocities="yes")


def test_velocities_are_the_joints_and_the_tips_over_the_step():
    env = RoboScopeEnv("target_touch", velocities=True)
    names = env.observation_names["agent_pos"]
    assert len(names) == 14 + 12 + 6 and names[14] == "left.shoulder_pan_joint.vel" and names[-1] == "right.tip_vel.z"
    obs, info = env.reset(seed=1)
    assert np.all(obs["agent_pos"][14:] == 0.0)  # at rest after a reset
    tips = info["assess"]["tip"]
    a = np.zeros(10, np.float32)
    a[[0, 1, 6]] = (1.0, 0.5, -1.0)
    for _ in range(6):
        obs, _, _, _, info = env.step(a)
        v = (info["assess"]["tip"] - tips) / env.dt
        tips = info["assess"]["tip"]
        assert np.allclose(obs["agent_pos"][26:], v.ravel(), atol=1e-6)
        qd = env.data.qvel[env.twin._dof]
        assert np.allclose(obs["agent_pos"][14:26], qd.ravel(), atol=1e-5)
    assert np.linalg.norm(v[0]) > 0.005  # the left tip moves (m/s)


@pytest.mark.parametrize("task", ["trajectory_tracking", "target_touch", "target_reach", "pattern_trace",
                                  "tissue_press", "peg_transfer"])
def test_reward_is_the_sum_of_its_terms(task):
    env = gym.make(roboscope_gym.tasks.REGISTRY[task].gym_id)
    _, info = env.reset(seed=2)
    assert info["reward_terms"] == {}
    rng = np.random.default_rng(1)
    keys = None
    for _ in range(8):
        _, r, term, trunc, info = env.step(rng.uniform(-1, 1, 10).astype(np.float32))
        terms = info["reward_terms"]
        assert terms and math.isclose(r, sum(terms.values()), rel_tol=0, abs_tol=1e-12)
        keys = keys or list(terms)
        assert list(terms) == keys  # the same components every step
        if term or trunc:
            break


def test_tracking_reward_still_points_at_the_target_far_away():
    from roboscope_gym.tasks.trajectory_tracking.task import TrajectoryTracking

    env = RoboScopeEnv("trajectory_tracking", task_kwargs={"arm": 0, "shape": "cone"})
    env.reset(seed=0)
    task = env.task
    rewards = {}
    for err in (0.059, 0.060):
        task.k, task.errors = 0, []
        task.targets = np.array([env.tool_tip(0) + [err, 0.0, 0.0]] * 3)
        rewards[err] = task.update(env.view)
    assert rewards[0.059] - rewards[0.060] == pytest.approx(0.001 / 0.02, rel=1e-6)  # the linear term
    old = TrajectoryTracking(arm=0, shape="cone", reward_type="tanh")
    assert old.reward_type == "tanh"
    with pytest.raises(ValueError, match="reward_type must be one of"):
        TrajectoryTracking(reward_type="sparse")


def test_reach_success_radius_is_the_curriculum_knob():
    env = gym.make("RoboScope/TargetTouchGoal-v1", task_kwargs={"success_radius": 0.05})
    _, info = env.reset(seed=0)
    task = env.unwrapped.task
    d = float(np.linalg.norm(env.unwrapped.tool_tip(0) - task.goal))
    _, r, term, _, info = env.step(np.zeros(10, np.float32))
    assert (d <= 0.05) == term == info["is_success"] and r == (0.0 if term else -1.0)
    assert env.unwrapped.model.geom("goal").size[0] == pytest.approx(0.05)  # the marker shows the radius
    with pytest.raises(ValueError, match="success_radius must be"):
        gym.make("RoboScope/TargetTouchGoal-v1", task_kwargs={"success_radius": 0.0})


def test_an_unpickled_env_views_itself():
    """EzPickle rebuilds an env as a second object and takes its attributes: the task's view used
    to read that other object, whose clock never moved (async vector envs' workers; the assistance's
    forecast copy). The view is the env's own after unpickling."""
    import pickle

    env = pickle.loads(pickle.dumps(RoboScopeEnv("peg_transfer")))
    assert env.view._env is env
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.zeros(10, np.float32))
    assert env.view.time == pytest.approx(5 * env.dt)
