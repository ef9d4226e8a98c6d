"""The default rules' compiled decisions, each on its own (the kernels `SafetyGuard` and
`MeasuredGuard` run), and Python rules running in their place among the compiled ones."""

import math

import numpy as np
import pytest

from roboscope_gym import kernels
from roboscope_gym.config import ARM_NAMES, DEFAULT, JOINT_SPEED_LIMIT
from roboscope_gym.model.kinematics import ArmKinematics
from roboscope_gym.safety import SafetyGuard, SafetyRule
from roboscope_gym.safety.base import CLIP, NONE, STOP, WARN
from roboscope_gym.safety.measured import (
    H_AT,
    H_DIR,
    H_ON,
    H_SIZE,
    MeasuredGuard,
    MeasuredRule,
    following_check,
    joint_limit_measured_check,
    rcm_measured_check,
    tool_force_check,
)
from roboscope_gym.safety.rules import RCMRule, ReachRule
from roboscope_gym.safety.rules.collision import collision_check, nearest_pairs
from roboscope_gym.safety.rules.configuration import configuration_check, configuration_accept
from roboscope_gym.safety.rules.finite import finite_clip
from roboscope_gym.safety.rules.joint_limit import furthest_past, joint_limit_check
from roboscope_gym.safety.rules.joint_speed import joint_speed_clip
from roboscope_gym.safety.rules.rcm import rcm_check
from roboscope_gym.safety.rules.reach import reach_check
from roboscope_gym.safety.rules.singularity import singularity_accept, singularity_check
from roboscope_gym.safety.rules.tilt import tilt_check

S = DEFAULT.safety
DT = DEFAULT.control.dt
KIN = [ArmKinematics(a) for a in ARM_NAMES]
PORTS = [DEFAULT.box.port_position(a) for a in ARM_NAMES]


def _row(**values):
    row = np.zeros(kernels.M_SIZE)
    row[kernels.M_F : kernels.M_F + 3] = 1.0
    row[kernels.M_DIST], row[kernels.M_G1], row[kernels.M_G2] = np.inf, -1, -1
    for k, v in values.items():
        row[getattr(kernels, "M_" + k.upper())] = v
    return row


def test_rcm_kernel_warns_then_stops_unless_the_command_improves():
    P = np.array([S.rcm_warn, S.rcm_stop])
    assert rcm_check(_row(rcm=0.0), 0.0, True, P)[0] == NONE
    assert rcm_check(_row(rcm=(S.rcm_warn + S.rcm_stop) / 2), 0.0, True, P)[:3] == (WARN, (S.rcm_warn + S.rcm_stop) / 2, S.rcm_warn)
    far = 2 * S.rcm_stop
    assert rcm_check(_row(rcm=far), 0.0, True, P)[:3] == (STOP, far, S.rcm_stop)
    assert rcm_check(_row(rcm=far), 3 * S.rcm_stop, True, P)[0] == WARN  # better than the last: passes, warned
    assert rcm_check(_row(rcm=far), 3 * S.rcm_stop, False, P)[0] == STOP  # nothing accepted yet


def test_reach_and_tilt_kernels_stop_only_what_gets_worse():
    assert reach_check(_row(out=0.01), 0.0, True, np.array([0.001]))[0] == STOP
    assert reach_check(_row(out=0.01), 0.02, True, np.array([0.001]))[0] == NONE
    assert reach_check(_row(out=0.0005), 0.0, True, np.array([0.001]))[0] == NONE
    assert tilt_check(_row(tilt=0.8), 0.1, True, np.array([0.7, 0.0]))[:3] == (STOP, 0.8, 0.7)
    assert tilt_check(_row(tilt=0.8), 0.9, True, np.array([0.7, 0.0]))[0] == NONE
    # tilting fast toward the limit, still under it: its stopping travel would carry it past
    assert tilt_check(_row(tilt=0.69), 0.66, True, np.array([0.7, 1.8]))[0] == STOP
    assert tilt_check(_row(tilt=0.69), 0.688, True, np.array([0.7, 1.8]))[0] == NONE
    R = np.eye(3)
    R[2, 2] = -1.0  # flange z straight down
    assert kernels.tilt_angle(R) == 0.0
    R[2, 2] = math.nan  # as min/max clamping: a NaN reads as straight down
    assert kernels.tilt_angle(R) == 0.0


def test_singularity_kernel_names_the_first_smallest_factor():
    P = np.array([S.singular_warn, S.singular_stop])
    row = _row()
    row[kernels.M_F : kernels.M_F + 3] = [0.5, -0.03, 0.03]
    lv, m, limit, k, _, _ = singularity_check(row, 0.5, True, P)
    assert (lv, m, limit, k) == (WARN, 0.03, S.singular_warn, 1)  # elbow: the first of equals
    row[kernels.M_F + 2] = 0.001
    assert singularity_check(row, 0.03, True, P)[:4] == (STOP, 0.001, S.singular_stop, 2)
    assert singularity_check(row, 0.0005, True, P)[0] == WARN  # less singular than the last: passes
    assert singularity_accept(row, 0.0, False) == 0.001


def test_configuration_kernel_refuses_a_sign_change_after_the_reference():
    row = _row()
    ref = configuration_accept(row, 0.0, False)  # all three positive
    assert ref == 7.0 and configuration_accept(row, 5.0, True) == 5.0  # the first sets it
    assert configuration_check(row, ref, False, np.zeros(0))[0] == NONE  # no reference yet
    row[kernels.M_F + 1] = -0.2
    row[kernels.M_F + 2] = -0.1
    assert configuration_check(row, ref, True, np.zeros(0))[:4] == (STOP, -0.2, 0.0, 6)


def test_collision_kernels_keep_the_nearest_pair_per_arm():
    owner = np.array([0, 0, 1, -1])
    best, pairs = np.zeros(2), np.zeros((2, 2), dtype=np.int64)
    geom = np.array([[0, 3], [1, 2], [0, 2]], dtype=np.int32)
    nearest_pairs(geom, np.array([0.01, 0.004, 0.004]), owner, best, pairs)
    assert best.tolist() == [0.004, 0.004] and pairs.tolist() == [[1, 2], [1, 2]]  # first of equals
    nearest_pairs(geom[:0], np.zeros(0), owner, best, pairs)
    assert np.isinf(best).all() and (pairs == -1).all()
    P = np.array([S.collision_warn, S.collision_stop, 0.0])
    assert collision_check(_row(), 0.0, True, P)[0] == NONE
    near = _row(dist=S.collision_stop / 2, g1=4, g2=9)
    assert collision_check(near, np.inf, True, P) == (STOP, S.collision_stop / 2, S.collision_stop, 4, 9, 0.0)
    assert collision_check(near, S.collision_stop / 4, True, P)[0] == WARN  # moving apart: warned
    # closing fast while still outside the stop distance: its stopping travel would carry it inside
    P[2] = 1.0  # one more command step before it is at rest
    closing = _row(dist=S.collision_stop + 1e-3, g1=4, g2=9)
    assert collision_check(closing, S.collision_stop + 2e-3, True, P)[0] == WARN  # 1 mm a tick: at rest on the stop
    assert collision_check(closing, S.collision_stop + 3e-3, True, P)[0] == STOP  # 2 mm a tick: it would end inside


def test_finite_kernel_holds_an_arm_with_a_bad_element():
    q_prev, q = np.zeros((2, 6)), np.ones((2, 6))
    q[1, 2], q[1, 4] = np.nan, np.inf
    assert finite_clip(q_prev, q, 0, np.zeros(0))[0] == NONE
    assert finite_clip(q_prev, q, 1, np.zeros(0))[:4] == (STOP, 2.0, 0.0, 0b10100)
    assert q[1].tolist() == [0.0] * 6 and q[0].tolist() == [1.0] * 6


def test_joint_speed_kernel_scales_the_whole_step():
    vmax = JOINT_SPEED_LIMIT * S.speed_limit_fraction
    q_prev, q = np.zeros((2, 6)), np.zeros((2, 6))
    q[0, 5], q[0, 0] = 3 * vmax[5] * DT, 0.5 * vmax[0] * DT
    lv, value, limit, k, _, ratio = joint_speed_clip(q_prev, q, 0, DT, vmax)
    assert (lv, k, limit) == (CLIP, 5, vmax[5]) and value == pytest.approx(3 * vmax[5]) and ratio == pytest.approx(3.0)
    assert q[0, 5] == pytest.approx(vmax[5] * DT) and q[0, 0] == pytest.approx(vmax[0] * DT / 6)
    assert joint_speed_clip(q_prev, q, 1, DT, vmax)[0] == NONE
    q[1, 3] = np.nan  # NaN is the finite rule's
    assert joint_speed_clip(q_prev, q, 1, DT, vmax)[0] == NONE


def test_the_joint_limit_kernel_judges_a_command_where_its_stopping_travel_ends():
    """A joint driven fast toward its limit is refused while still inside it: held there, the
    braking ramp and the servo's lag carry it `stopping_steps` command steps further."""
    from roboscope_gym.safety.base import stopping_steps

    lower, upper = np.array([k.lower for k in KIN]), np.array([k.upper for k in KIN])
    steps = stopping_steps(DEFAULT)
    n = round(DEFAULT.control.stop_time / DT)  # the ramp's ticks (6 at 125 Hz)
    assert steps == pytest.approx((n - 1) / 2 + 1.0 / (2 * math.pi * DEFAULT.servo.bandwidth_hz * DT))
    P = np.r_[S.joint_limit_margin, steps, lower.ravel(), upper.ravel()]
    q_prev = np.zeros((2, 6))
    q_prev[0, 5] = upper[0, 5] - 0.03
    q = q_prev.copy()
    q[0, 5] += 0.02  # 10 mrad inside, moving 20 mrad a tick: it would stop ~26 mrad past
    assert joint_limit_check(q_prev, q, 0, P)[0] == STOP
    q[0, 5] = q_prev[0, 5] + 0.005  # slowly: it stops inside, warned
    assert joint_limit_check(q_prev, q, 0, P)[0] == WARN
    q[0, 5] = q_prev[0, 5] - 0.02  # fast, away from the limit: it comes to rest outside the margin
    assert joint_limit_check(q_prev, q, 0, P)[0] == NONE


def test_joint_limit_kernels_refuse_going_further_past():
    lower, upper = np.array([k.lower for k in KIN]), np.array([k.upper for k in KIN])
    P = np.r_[S.joint_limit_margin, 0.0, lower.ravel(), upper.ravel()]  # no stopping travel (tested below)
    q_prev = np.zeros((2, 6))
    q = q_prev.copy()
    q[1, 3] = upper[1, 3] + 0.01
    lv, value, limit, k, _, past = joint_limit_check(q_prev, q, 1, P)
    assert (lv, value, limit, k) == (STOP, q[1, 3], upper[1, 3], 3) and past == pytest.approx(0.01)
    q_prev[1, 3] = upper[1, 3] + 0.02  # coming back from further past: allowed, warned
    assert joint_limit_check(q_prev, q, 1, P)[0] == WARN
    assert joint_limit_check(q_prev, q, 0, P)[0] == NONE
    q[0, 1] = np.nan  # as np.argmax of np.maximum: a NaN wins (and decides nothing)
    assert furthest_past(q, 0, lower[0], upper[0])[1] == 1 and joint_limit_check(q_prev, q, 0, P)[0] == NONE
    assert joint_limit_measured_check(q, 1, np.r_[lower.ravel(), upper.ravel()])[:4] == (STOP, q[1, 3], upper[1, 3], 3)


def test_measured_kernels():
    assert rcm_measured_check(_row(rcm=1.0), np.zeros(1), 0, np.array([0.1, 0.5, 0.05]))[:3] == (STOP, 1.0, 0.5)
    assert rcm_measured_check(_row(rcm=0.2), np.zeros(1), 0, np.array([0.1, 0.5, 0.05]))[:3] == (WARN, 0.2, 0.1)
    q, q_cmd = np.zeros((2, 6)), np.zeros((2, 6))
    q_cmd[0, 2], q_cmd[0, 4] = 0.05, -0.05
    P = np.array([S.following_warn, S.following_stop])
    assert following_check(q, q_cmd, 0, P)[:4] == (WARN, 0.05, S.following_warn, 2)  # the first of equals
    q_cmd[0, 4] = np.inf
    assert following_check(q, q_cmd, 0, P)[:4] == (STOP, np.inf, S.following_stop, 4)
    q_cmd[1, 0] = np.nan  # a NaN state is the env's instability check's
    assert following_check(q, q_cmd, 1, P)[0] == NONE


def test_tool_force_kernel_blocks_holds_and_releases():
    P = np.array([S.force_warn, S.force_limit, S.force_stop, 0.0005])
    hold = np.zeros((1, H_SIZE))
    row = _row()
    row[kernels.M_TIP : kernels.M_TIP + 3] = [0.0, 0.0, 0.1]
    up = np.array([[0.0, 0.0, 1.0]])
    assert tool_force_check(up * S.force_warn, row, hold, 0, P)[0] == WARN and hold[0, H_ON] == 0.0
    assert tool_force_check(up * S.force_limit, row, hold, 0, P)[0] == CLIP
    assert hold[0, H_ON] == 1.0 and hold[0, H_DIR : H_DIR + 3].tolist() == [-0.0, -0.0, -1.0]
    assert hold[0, H_AT : H_AT + 3].tolist() == [0.0, 0.0, 0.1]
    assert tool_force_check(up * 0.0, row, hold, 0, P)[0] == NONE and hold[0, H_ON] == 1.0  # not backed off
    row[kernels.M_TIP + 2] = 0.1 + 0.001
    assert tool_force_check(up * 0.0, row, hold, 0, P)[0] == NONE and hold[0, H_ON] == 0.0
    assert tool_force_check(up * (S.force_stop + 1), row, hold, 0, P)[0] == STOP


class _Seen(SafetyRule):
    """A Python check rule between compiled ones: records what it saw."""

    name = "seen"

    def __init__(self):
        self.seen = []

    def check(self, ctx):
        self.seen.append([e.rule for e in ctx.events])
        ctx.report(self.name, "right", "warn", ctx.arms[1].rcm_error, 0.0, "seen")


class _MyRCM(RCMRule):
    """A compiled rule's subclass with its own Python check: it runs in Python."""

    name = "my_rcm"

    def check(self, ctx):
        ctx.report(self.name, "left", "stop", 0.0, 0.0, "mine")


def test_python_rules_run_in_their_place_among_compiled_ones(homes):
    seen = _Seen()
    g = SafetyGuard(KIN, PORTS, DEFAULT, rules=[RCMRule(), seen, ReachRule(), _MyRCM()])
    g.reset(homes)
    q = homes.copy()
    q[0, 0] += 0.01  # left tool off its pivot
    res = g.check(homes, q, DT, tick=7)
    assert [e.rule for e in res.events] == ["rcm", "seen", "my_rcm"] and seen.seen == [["rcm"]]
    assert all(e.tick == 7 for e in res.events) and res.held.tolist() == [True, False]
    fast = SafetyGuard(KIN, PORTS, DEFAULT, rules=[RCMRule(), ReachRule()])
    fast.reset(homes)
    assert fast.check(homes, q, DT, tick=7).events == res.events[:1]


class _Always(MeasuredRule):
    name = "always"

    def check(self, ctx):
        ctx.report(self.name, "left", "stop", len(ctx.events), 0.0, "always")


def test_a_python_measured_rule_runs_after_the_compiled_ones(homes):
    g = MeasuredGuard(KIN, PORTS, DEFAULT, rules=[*MeasuredGuard(KIN, PORTS, DEFAULT).rules, _Always()])
    g.reset()
    q = homes.copy()
    q[1, 2] += 0.1
    res = g.check(q, homes, np.array([[0.0, 0.0, 12.0], [0.0, 0.0, 0.0]]))
    rules = [e.rule for e in res.events]
    assert rules[-1] == "always" and {"following", "tool_force"} <= set(rules[:-1])
    assert res.events[-1].value == len(rules) - 1  # it saw the compiled rules' events
    assert res.stopped.tolist() == [True, True] and res.blocked[0] is not None and res.blocked[1] is None
