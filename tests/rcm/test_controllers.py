"""Both controllers against exact kinematics."""

import math

import numpy as np
import pytest

from roboscope_gym import kernels
from roboscope_gym.config import DEFAULT, JOINT_SPEED_LIMIT
from roboscope_gym.model.kinematics import ArmKinematics, singularity_factors
from roboscope_gym.model.placement import home_configuration
from roboscope_gym.rcm import geometry as geo
from roboscope_gym.rcm.controllers import controller_names, make_controller

DT = DEFAULT.control.dt


def _setup(name, arm="left"):
    kin = ArmKinematics(arm)
    port = DEFAULT.box.port_position(arm)
    q0 = home_configuration(arm)
    R, _ = kin.flange(q0)
    roll = geo.roll_angle(R)
    ctl = make_controller(name, kin, port)
    q = ctl.reset(q0, roll)
    return kin, port, ctl, q, roll


def _circle(kin, q, centre_offset, radius, speed, seconds):
    tip0 = kin.tip(q)
    centre = tip0 + centre_offset
    start = centre + np.array([radius, 0, 0])
    out = []
    n_in = int(np.linalg.norm(start - tip0) / (speed * DT)) + 1
    for k in range(n_in):
        out.append(tip0 + (start - tip0) * (k + 1) / n_in)
    for k in range(int(seconds / DT)):
        a = speed * k * DT / radius
        out.append(centre + radius * np.array([math.cos(a), math.sin(a), 0.0]))
    return np.array(out), n_in


def _run(ctl, kin, port, targets, roll):
    rcm, track, qs = [], [], []
    for t in targets:
        q = ctl.step(t, roll, DT)
        R, p = kin.flange(q)
        rcm.append(geo.rcm_error(R, p, port))
        track.append(np.linalg.norm(kin.tip(q) - t))
        qs.append(q)
    return np.array(rcm), np.array(track), np.array(qs)


def test_registry():
    assert set(controller_names()) >= {"paper", "closed_loop"}
    with pytest.raises(ValueError, match="unknown controller 'pid'; choose one of"):
        make_controller("pid", ArmKinematics("left"), np.zeros(3))


@pytest.mark.parametrize("arm", ["left", "right"])
def test_closed_loop_tracks_exactly_on_the_pivot(arm):
    kin, port, ctl, q, roll = _setup("closed_loop", arm)
    sign = 1 if arm == "left" else -1
    targets, n_in = _circle(kin, q, np.array([sign * 0.02, 0.02, -0.05]), 0.02, 0.01, 6.0)
    rcm, track, qs = _run(ctl, kin, port, targets, roll)
    assert rcm.max() < 5e-7  # < 0.5 um
    assert track[n_in:].max() < 5e-7
    speeds = np.abs(np.diff(qs, axis=0)) / DT
    assert (speeds <= JOINT_SPEED_LIMIT * DEFAULT.control.speed_fraction + 1e-9).all()


def test_task_jacobian_matches_finite_differences(rng):
    kin, _port, ctl, q, roll = _setup("closed_loop")
    tip = kin.tip(q) + np.array([0.003, -0.002, -0.01])
    for _ in range(5):
        qr = q + rng.normal(0, 0.05, 6)
        A, _ = ctl.task(qr, tip, roll + 0.1)
        h = 1e-7
        Afd = np.empty((6, 6))
        for j in range(6):
            dq = np.zeros(6)
            dq[j] = h
            Afd[:, j] = -(ctl.task(qr + dq, tip, roll + 0.1)[1] - ctl.task(qr - dq, tip, roll + 0.1)[1]) / (2 * h)
        assert np.abs(A - Afd).max() < 1e-6


def test_paper_controller_is_exact_in_its_targets_and_drifts_open_loop():
    kin, port, ctl, q, roll = _setup("paper")
    R, p = kin.flange(q)
    r, pitch, _y = geo.rpy_zyx(R)
    assert abs(pitch) < 1e-9  # wrist 3 turned to zero pitch at start
    theta, _phi, _ = geo.flange_spherical(p, port)
    assert geo.wrap(r - (theta + math.pi / 2)) == pytest.approx(0.0, abs=1e-9)
    # eqs. (1)-(3) put the tool exactly through the port for any tip target
    for d in ([0.01, 0, 0], [0, 0.02, -0.03], [-0.01, 0.01, -0.02]):
        Rt, pt = ctl.target_pose(kin.tip(q) + np.array(d), roll + 0.3)
        assert geo.rcm_error(Rt, pt, port) < 1e-10
        assert np.linalg.norm(pt + kin.tip_offset * Rt[:, 2] - (kin.tip(q) + d)) < 1e-10
    # but q_dot = J^-1 v integrated open loop drifts: slower motion, smaller drift
    drift = []
    for speed in (0.02, 0.005):
        ctl.reset(home_configuration("left"), roll)
        targets, _ = _circle(kin, ctl.q, np.array([0.02, 0.02, -0.05]), 0.02, speed, 0.5 * 2 * math.pi * 0.02 / speed)
        rcm, _, _ = _run(ctl, kin, port, targets, roll)
        drift.append(rcm.max())
    assert drift[0] > drift[1] > 1e-7


def test_near_singularity_the_pivot_holds_and_the_tip_slows():
    """Drive the tip where the elbow stretches (shallow and far from the arm): damping and the
    speed limit slow the tip, the RCM stays exact."""
    kin, port, ctl, q, roll = _setup("closed_loop")
    tip0 = kin.tip(q)
    goal = tip0 + np.array([-0.06, 0.0, 0.02])  # toward the arm side, shallower
    targets = [tip0 + (goal - tip0) * min(1.0, k / 400) for k in range(700)]
    rcm, _track, qs = _run(ctl, kin, port, targets, roll)
    f = np.array([np.abs(singularity_factors(x)).min() for x in qs])
    assert f.min() < DEFAULT.control.singular_margin  # it did get close
    assert rcm.max() < 1e-6
    speeds = np.abs(np.diff(qs, axis=0)) / DT
    assert (speeds <= JOINT_SPEED_LIMIT + 1e-9).all()


def test_joint_limit_uses_the_bounded_qp():
    """Wrist 3 near its limit while roll keeps turning: the QP holds the joint at its bound and keeps
    the tool on the pivot."""
    kin, port, ctl, q, roll = _setup("closed_loop")
    q = q.copy()
    q[5] = kin.upper[5] - 0.01
    R, _ = kin.flange(q)
    roll = geo.roll_angle(R)
    ctl.reset(q, roll)
    tip = kin.tip(q)
    for k in range(40):
        roll += 0.01  # the roll target pushes wrist 3 past +2 pi
        qn = ctl.step(tip, roll, DT)
        assert qn[5] <= kin.upper[5] + 1e-9
        R, p = kin.flange(qn)
        assert geo.rcm_error(R, p, port) < 1e-4
    assert ctl.qp_solves > 0


def test_split_step_keeps_rcm_correction_when_speed_limited():
    A = np.eye(6)
    e = np.array([1e-4, -1e-4, 1.0, 0.0, 0.0, 0.0])
    lim = np.full(6, 0.01)
    dq, status = kernels.closed_loop_step(A, e, np.ones(4), 0.0, np.zeros(6), -10 * np.ones(6), 10 * np.ones(6), -lim, lim)
    assert status == kernels.STEP_SPEED
    assert dq[:2] == pytest.approx(e[:2])  # the RCM correction is whole
    assert dq[2] == pytest.approx(0.01)  # the tracking part is cut to the speed limit
