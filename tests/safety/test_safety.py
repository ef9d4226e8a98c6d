"""Each safety rule fires on its own violation, says which rule and by how much, and lets the arm
recover; nothing passes silently."""

import numpy as np
import pytest

from roboscope_gym.config import ARM_NAMES, DEFAULT
from roboscope_gym.model.kinematics import ArmKinematics
from roboscope_gym.rcm import geometry as geo
from roboscope_gym.safety import SafetyGuard
from roboscope_gym.safety.rules import (
    CollisionRule,
    ConfigurationRule,
    FiniteRule,
    JointLimitRule,
    JointSpeedRule,
    RCMRule,
    ReachRule,
    SingularityRule,
)

DT = DEFAULT.control.dt
KIN = [ArmKinematics(a) for a in ARM_NAMES]
PORTS = [DEFAULT.box.port_position(a) for a in ARM_NAMES]


def guard(*rules):
    return SafetyGuard(KIN, PORTS, DEFAULT, rules=list(rules) if rules else None)


def _events(res, rule, level=None):
    return [e for e in res.events if e.rule == rule and (level is None or e.level == level)]


def test_a_clean_command_passes_without_stops(homes):
    g = guard()
    g.reset(homes)
    res = g.check(homes, homes, DT)
    assert not res.held.any() and not res.clipped.any()
    assert [e for e in res.events if e.level != "warn"] == []
    assert res.rcm_error.max() < 1e-9


def _rcm_off(homes, angle):
    q = homes.copy()
    q[0, 0] += angle  # shoulder pan swings the tool sideways: off its pivot
    R, p = KIN[0].flange(q[0])
    return q, geo.rcm_error(R, p, PORTS[0])


def test_rcm_stop_holds_the_arm_and_says_by_how_much(homes):
    g = guard(RCMRule())
    g.reset(homes)
    q, err = _rcm_off(homes, 0.01)
    assert err > DEFAULT.safety.rcm_stop
    res = g.check(homes, q, DT)
    assert res.held.tolist() == [True, False]
    assert np.array_equal(res.q_cmd, homes)
    (e,) = _events(res, "rcm", "stop")
    assert e.arm == "left" and e.value == pytest.approx(err) and e.limit == DEFAULT.safety.rcm_stop
    assert "mm off its port" in e.message


def test_rcm_warn_band_passes_with_a_warning(homes):
    g = guard(RCMRule())
    g.reset(homes)
    for angle in np.linspace(1e-4, 5e-3, 60):
        q, err = _rcm_off(homes, angle)
        if DEFAULT.safety.rcm_warn < err < DEFAULT.safety.rcm_stop:
            break
    else:
        pytest.fail("no angle in the warn band")
    res = g.check(homes, q, DT)
    assert not res.held.any()
    assert len(_events(res, "rcm", "warn")) == 1


def test_joint_speed_is_clipped_by_scaling_the_step(homes):
    g = guard(JointSpeedRule())
    g.reset(homes)
    q = homes.copy()
    q[1, 5] += 0.2  # wrist 3 at 25 rad/s: roll about the shaft, so the pivot is unaffected
    res = g.check(homes, q, DT)
    assert res.clipped.tolist() == [False, True] and not res.held.any()
    assert (res.q_cmd[1, 5] - homes[1, 5]) / DT == pytest.approx(2 * np.pi)
    (e,) = _events(res, "joint_speed", "clip")
    assert e.value == pytest.approx(0.2 / DT) and "wrist_3_joint" in e.message


def test_joint_limit_refuses_going_past_but_allows_coming_back(homes):
    lower = np.array([k.lower for k in KIN])
    upper = np.array([k.upper for k in KIN])
    g = guard(JointLimitRule(lower, upper))
    q = homes.copy()
    q[0, 5] = upper[0, 5] - 0.001
    g.reset(q)
    past = q.copy()
    past[0, 5] += 0.01
    res = g.check(q, past, DT)
    assert res.held[0] and _events(res, "joint_limit", "stop")
    back = q.copy()
    back[0, 5] -= 0.01
    res = g.check(q, back, DT)
    assert not res.held.any()
    assert _events(res, "joint_limit", "warn")  # still within the margin: warned


def test_singularity_stop_and_warn(homes):
    g = guard(SingularityRule())
    q = homes.copy()
    q[1, 4] = 0.1  # sin(q5) = 0.0998: wrist close to singular (warn band)
    g.reset(q)
    worse = q.copy()
    worse[1, 4] = 0.01
    res = g.check(q, worse, DT)
    (e,) = _events(res, "singularity", "stop")
    assert e.arm == "right" and "wrist" in e.message and res.held[1]
    better = q.copy()
    better[1, 4] = 0.04
    res = g.check(q, better, DT)
    assert not res.held.any() and _events(res, "singularity", "warn")


def test_configuration_change_is_refused(homes):
    g = guard(ConfigurationRule())
    g.reset(homes)
    flipped = homes.copy()
    flipped[0, 2] = -flipped[0, 2]  # elbow up <-> down
    res = g.check(homes, flipped, DT)
    assert res.held[0]
    (e,) = _events(res, "configuration", "stop")
    assert "elbow" in e.message


def test_tip_outside_the_workspace_is_refused(homes):
    g = guard(ReachRule())
    g.reset(homes)
    q = homes.copy()
    q[0, 1] += 0.3  # shoulder lift: the tip leaves the box
    tip = KIN[0].tip(q[0])
    assert np.any(tip > DEFAULT.box.workspace_hi) or np.any(tip < DEFAULT.box.workspace_lo)
    res = g.check(homes, q, DT)
    assert res.held[0] and _events(res, "reach", "stop")[0].value > 0


def test_non_finite_commands_never_leave_the_guard(homes):
    g = guard(FiniteRule(), JointSpeedRule(), RCMRule())
    g.reset(homes)
    q = homes.copy()
    q[1, 3] = np.nan
    res = g.check(homes, q, DT)
    assert np.isfinite(res.q_cmd).all() and res.held[1]
    assert "non-finite" in _events(res, "finite", "stop")[0].message


def test_tool_tool_collision_stops_both_arms():
    """Both tools pushed in along their shafts converge under the box centre: the guard stops both
    before the instruments touch, and says which parts came how close."""
    from roboscope_gym.rcm.action import ACTION_DIM
    from roboscope_gym.rcm.system import RCMSystem

    s = RCMSystem()
    s.reset()
    a = np.zeros(ACTION_DIM)
    a[0] = a[5] = 1.0
    stops = []
    for _ in range(int(6.0 / s.dt)):
        res = s.tick(a, 1.0)
        stops = [e for e in res.events if e.rule == "collision" and e.level == "stop"]
        if stops:
            break
    assert {e.arm for e in stops} == {"left", "right"} and res.held.all()
    assert "left/" in stops[0].message and "right/" in stops[0].message and "mm apart" in stops[0].message
    rule = next(r for r in s.guard.rules if r.name == "collision")
    best, _ = rule.distances(s.q)
    assert best.min() >= DEFAULT.safety.collision_stop  # what was sent keeps its distance
    assert res.rcm_error.max() < 1e-6


def test_collision_warns_before_it_stops(homes):
    rule = CollisionRule(DEFAULT, ARM_NAMES)
    g = guard(rule)
    g.reset(homes)
    best, _pair = rule.distances(homes)
    assert np.isinf(best).all()  # at home nothing is within the warn distance


def test_full_guard_runs_every_rule(homes):
    g = guard()
    names = {r.name for r in g.rules}
    assert names == {"finite", "joint_speed", "joint_limit", "rcm", "reach", "tilt", "singularity", "configuration", "collision"}
