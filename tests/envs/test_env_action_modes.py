"""The action modes (rate, absolute, delta) of the same 10-D action, and the tool_state observation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from roboscope_gym.config import DEFAULT
from roboscope_gym.envs.base import RoboScopeEnv, tool_state_names
from roboscope_gym.rcm import geometry as geo
from roboscope_gym.rcm.action import TARGET_NAMES, ActionError
from roboscope_gym.rcm.system import RCMSystem

TASK = "target_touch"


@pytest.fixture(scope="module")
def absolute():
    env = RoboScopeEnv(TASK, action_mode="absolute", tool_obs=True)
    yield env
    env.close()


def test_port_coordinates_invert():
    port = np.array([0.05, -0.02, 0.3])
    for tip in ([0.09, 0.01, 0.22], [0.05, -0.02, 0.1], [-0.03, 0.04, 0.2]):
        d, px, py = geo.port_coords(np.array(tip), port)
        assert np.allclose(geo.port_tip(d, px, py, port), tip, atol=1e-12)
    assert geo.port_coords(port + [0.0, 0.0, -0.06], port) == pytest.approx((0.06, 0.0, 0.0))


def test_each_mode_has_its_bounds_and_names(absolute):
    rate = RoboScopeEnv(TASK)
    assert rate.action_mode == "rate" and np.all(rate.action_space.low == -1) and np.all(rate.action_space.high == 1)
    c = DEFAULT.control
    lo, hi = absolute.action_space.low, absolute.action_space.high
    assert absolute.action_names == TARGET_NAMES
    assert lo[0] == pytest.approx(c.min_insertion) and hi[0] == pytest.approx(c.max_insertion)
    assert hi[1] == pytest.approx(c.max_tilt) and lo[2] == pytest.approx(-c.max_tilt)
    assert (lo[4], hi[4]) == (0.0, 1.0) and lo[3] < -math.pi and hi[3] > math.pi
    delta = RoboScopeEnv(TASK, action_mode="delta", tools="left")
    assert np.allclose(delta.action_space.high, (hi - lo)[:5]) and np.allclose(delta.action_space.low, (lo - hi)[:5])
    for bad, what in ((dict(action_mode="joint"), "action_mode"), (dict(delta_horizon=3), "delta_horizon"),
                      (dict(action_mode="delta", delta_horizon=-1), "delta_horizon"), (dict(tool_obs=1), "tool_obs")):
        with pytest.raises(ValueError, match=what):
            RoboScopeEnv(TASK, **bad)


def test_an_absolute_goal_is_reached_within_the_rate_modes_speed_and_the_ports_limits(absolute):
    env = absolute
    env.reset(seed=0)
    start = env.tool_targets()
    assert np.allclose(env.observation()["tool_state"][5:10], start[:5])
    # holding the targets holds still
    for _ in range(3):
        _, _, _, _, info = env.step(start)
    assert np.abs(info["tool_target"] - start).max() < 1e-12
    goal = start.copy()
    goal[0] += 0.02  # 2 cm deeper: at 3 cm/s that takes 0.67 s, 17 steps
    goal[4] = 1.0  # open the jaws: 0.5 s for the full stroke
    depths = []
    for _ in range(20):
        _, _, _, _, info = env.step(goal)
        depths.append(info["tool_target"][0])
    steps = np.diff([start[0], *depths])
    assert steps.max() <= DEFAULT.command.linear * env.dt + 1e-9  # never faster than a full rate command
    assert depths[-1] == pytest.approx(goal[0], abs=1e-9) and info["tool_target"][4] == 1.0
    assert np.abs(info["tool_pose"][:3] - goal[:3]).max() < 5e-4  # the tip followed (m, rad; tens of um behind)
    # a goal outside the tilt cone is kept on it: the target's own limit, with its event
    far = info["tool_target"].copy()
    far[1] = far[2] = DEFAULT.control.max_tilt  # each angle at the cone's half angle: outside the circle
    rules = set()
    for _ in range(60):
        _, _, _, _, info = env.step(far)
        rules |= {e.rule for e in info["safety_events"]}
    tip = geo.port_tip(*info["tool_target"][:3], env.runtime.system.ports[0])
    v = tip - env.runtime.system.ports[0]
    assert math.atan2(math.hypot(v[0], v[1]), -v[2]) <= DEFAULT.control.max_tilt + 1e-9
    assert "reach" in rules


def test_absolute_actions_out_of_bounds_are_clipped_with_an_event_and_nan_is_refused(absolute):
    env = absolute
    env.reset(seed=0)
    a = env.tool_targets()
    a[0] = 1.0  # deeper than the insertion range
    _, _, _, _, info = env.step(a)
    clip = [e for e in info["safety_events"] if e.rule == "action"]
    assert clip and "left.depth" in clip[0].message and clip[0].limit == pytest.approx(DEFAULT.control.max_insertion)
    a[3] = np.nan
    with pytest.raises(ActionError, match="left.roll"):
        env.step(a)
    with pytest.raises(ActionError, match="shape"):
        env.step(a[:5])


def test_delta_actions_are_relative_to_the_reference_the_caller_sets():
    env = RoboScopeEnv(TASK, action_mode="delta")
    env.reset(seed=0)
    ref0 = env.tool_targets()
    d = np.zeros(10)
    d[0] = 0.004  # 4 mm deeper than the reference: 4 steps at 3 cm/s (1.2 mm each)
    for _ in range(6):
        _, _, _, _, info = env.step(d)
    assert np.allclose(info["action_reference"], ref0)
    assert info["tool_target"][0] == pytest.approx(ref0[0] + 0.004, abs=1e-9)  # the same delta: no further
    ref1 = env.set_action_reference()
    assert ref1[0] == pytest.approx(ref0[0] + 0.004, abs=1e-9)
    for _ in range(6):
        _, _, _, _, info = env.step(d)
    assert info["tool_target"][0] == pytest.approx(ref0[0] + 0.008, abs=1e-9)  # from the new reference
    with pytest.raises(ValueError, match="10 finite numbers"):
        env.set_action_reference([0.0] * 3)
    # with a horizon the reference moves by itself every N steps
    env = RoboScopeEnv(TASK, action_mode="delta", delta_horizon=2)
    env.reset(seed=0)
    ref0 = env.tool_targets()
    d = np.zeros(10)
    d[0] = 0.001
    for _ in range(4):
        _, _, _, _, info = env.step(d)
    assert info["tool_target"][0] == pytest.approx(ref0[0] + 0.002, abs=1e-9)  # two horizons of 1 mm


def test_a_rate_action_during_a_seek_is_refused():
    s = RCMSystem()
    s.reset()
    s.seek(s.target_coords(), 5)
    with pytest.raises(ValueError, match="seek"):
        s.tick(np.ones(10) * 0.5)
    s.seek(None)
    s.tick(np.ones(10) * 0.5)  # rates again


def test_tool_state_is_named_and_the_default_observation_is_unchanged(absolute):
    default = RoboScopeEnv(TASK)
    obs, _ = default.reset(seed=0)
    assert set(obs) == {"agent_pos", "environment_state"} and "tool_state" not in default.observation_names
    obs, info = absolute.reset(seed=0)
    names = absolute.observation_names["tool_state"]
    assert names == tool_state_names() and len(names) == obs["tool_state"].shape[0] == 26
    assert absolute.observation_space["tool_state"].shape == (26,)
    s = dict(zip(names, obs["tool_state"], strict=True))
    assert s["left.pose.depth"] == pytest.approx(s["left.target.depth"], abs=1e-6)
    assert s["right.target_from_tip.z"] == pytest.approx(0.0, abs=1e-6)
    one = RoboScopeEnv(TASK, tool_obs=True, tools="right")
    assert one.observation_names["tool_state"] == tool_state_names((1,))
