"""The rig's set-up procedures: the mathematics (exact synthetic data, noise, ill-conditioning), the
procedures on the twin (`SimRigArm`: the sim's truth recovered from noisy touches and wrenches,
refusals), the real arm's wrapper against a fake ur_rtde pair, and the `roboscope rig` commands."""

from __future__ import annotations

import math

import numpy as np
import pytest

from roboscope_gym.rig.calibration import (
    gravity_wrench,
    matrix_to_rotvec,
    payload_from_wrenches,
    pivot_from_touches,
    pose_to_rt,
    rotvec_to_matrix,
    rt_to_pose,
    tcp_from_touches,
)

TRUE_TCP = np.array([0.0005, -0.0003, 0.2978])


def _tilted(rng, n, tilt=(0.3, 0.6)):
    """n flange orientations: the tool axis tilted from straight down toward spread sides, rolled."""
    out = []
    for i in range(n):
        th = rng.uniform(*tilt)
        az = 2 * math.pi * i / n + rng.uniform(-0.3, 0.3)
        axis = np.array([math.sin(az), -math.cos(az), 0.0])
        down = rotvec_to_matrix([math.pi, 0.0, 0.0])  # flange z pointing down
        out.append(rotvec_to_matrix(th * axis) @ down @ rotvec_to_matrix([0.0, 0.0, rng.uniform(-1.0, 1.0)]))
    return np.array(out)


# ---------------------------------------------------------------------------------------------
# The mathematics
# ---------------------------------------------------------------------------------------------


def test_rotation_vectors_round_trip(rng):
    for v in [*rng.normal(0.0, 1.5, (20, 3)), [0.0, 0.0, 0.0], [1e-9, 0.0, 0.0], [0.0, 0.0, math.pi],
              [0.0, math.pi - 1e-6, 0.0], [2.0, -1.0, 0.5]]:
        R = rotvec_to_matrix(v)
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-12) and np.linalg.det(R) == pytest.approx(1.0)
        assert np.allclose(rotvec_to_matrix(matrix_to_rotvec(R)), R, atol=1e-9)
    R, p = pose_to_rt([0.1, 0.2, 0.3, 0.0, 0.0, math.pi / 2])
    assert np.allclose(R @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]) and np.allclose(p, [0.1, 0.2, 0.3])
    assert np.allclose(rt_to_pose(R, p), [0.1, 0.2, 0.3, 0.0, 0.0, math.pi / 2])
    with pytest.raises(ValueError, match="6 numbers"):
        pose_to_rt([1.0, 2.0, 3.0])


def test_tcp_exact_touches(rng):
    c = np.array([0.12, -0.05, 0.01])
    Rs = _tilted(rng, 4)
    ps = c - Rs @ TRUE_TCP
    r = tcp_from_touches(Rs, ps)
    assert np.allclose(r.tcp, TRUE_TCP, atol=1e-12) and np.allclose(r.point, c, atol=1e-12)
    assert r.rms < 1e-12 and r.max < 1e-12 and r.n == 4 and np.all(r.tcp_std < 1e-10)
    assert r.condition > 0.15  # tilts of 17-34 degrees toward four sides


def test_tcp_with_noise_within_its_standard_error(rng):
    """Many noisy touches: the residual RMS estimates the touch noise (sigma sqrt((3n - 6) / n)) and
    the TCP lies within 4 standard errors of the truth on each axis."""
    sigma, n = 0.0002, 30
    c = np.array([0.0, 0.0, 0.0])
    Rs = _tilted(rng, n)
    ps = c - Rs @ TRUE_TCP + rng.normal(0.0, sigma, (n, 3))
    r = tcp_from_touches(Rs, ps)
    expected_rms = sigma * math.sqrt((3 * n - 6) / n)
    assert 0.8 * expected_rms < r.rms < 1.2 * expected_rms
    assert np.all(np.abs(r.tcp - TRUE_TCP) < 4 * r.tcp_std)
    assert np.linalg.norm(r.tcp - TRUE_TCP) < 0.0003


def test_tcp_ill_conditioned_touches():
    """The same orientation every time, or turned about the tool's own axis only: the TCP is
    undetermined (along the axis) and the conditioning says so."""
    R0 = rotvec_to_matrix([math.pi, 0.0, 0.0])
    same = np.array([R0] * 4)
    assert tcp_from_touches(same, np.zeros((4, 3)) - same @ TRUE_TCP).condition < 1e-9
    rolls = np.array([R0 @ rotvec_to_matrix([0.0, 0.0, a]) for a in (0.0, 0.8, 1.6, 2.4)])
    r = tcp_from_touches(rolls, -(rolls @ TRUE_TCP))
    assert r.condition < 1e-9 and r.rms < 1e-9  # a perfect fit that determines nothing along z
    with pytest.raises(ValueError, match="at least 3"):
        tcp_from_touches(same[:2], np.zeros((2, 3)))
    with pytest.raises(ValueError, match="shape"):
        tcp_from_touches(same, np.zeros((3, 3)))


def test_pivot_from_touches(rng):
    Rs = _tilted(rng, 3, tilt=(0.0, 0.2))
    pivot = np.array([-0.05, -0.03, 0.1525])
    offsets = np.array([[0.0003, 0.0, 0.0], [-0.0003, 0.0, 0.0], [0.0, 0.0, 0.0]])
    ps = pivot + offsets - Rs @ TRUE_TCP
    r = pivot_from_touches(Rs, ps, TRUE_TCP)
    assert np.allclose(r.point, pivot, atol=1e-12) and r.n == 3
    assert r.max == pytest.approx(0.0003) and r.rms == pytest.approx(0.0003 * math.sqrt(2 / 3))
    assert np.allclose(r.tips, pivot + offsets)


def test_gravity_wrench_about_tcp_and_flange():
    R = rotvec_to_matrix([0.3, -0.4, 0.2])
    cog = np.array([0.001, -0.002, 0.05])
    w0 = gravity_wrench(R, 0.35, cog)
    wt = gravity_wrench(R, 0.35, cog, tcp=TRUE_TCP)
    assert np.allclose(w0[:3], [0.0, 0.0, -0.35 * 9.81]) and np.allclose(wt[:3], w0[:3])
    assert np.allclose(w0[3:], np.cross(R @ cog, w0[:3]))
    assert np.allclose(wt[3:], w0[3:] - np.cross(R @ TRUE_TCP, w0[:3]))  # the same torque, moved to the tip


def test_payload_exact_with_sensor_offsets(rng):
    m, cog = 0.348, np.array([0.001, -0.002, 0.052])
    bf, bt = np.array([0.3, -0.2, 0.5]), np.array([0.01, 0.02, -0.03])
    Rs = _tilted(rng, 5, tilt=(0.8, 1.5))
    W = []
    for R in Rs:  # offsets constant in the sensor (flange) frame, the torque reported about the TCP
        w = gravity_wrench(R, m, cog) + np.concatenate([R @ bf, R @ bt])
        W.append(np.concatenate([w[:3], w[3:] - np.cross(R @ TRUE_TCP, w[:3])]))
    r = payload_from_wrenches(Rs, W, tcp=TRUE_TCP)
    assert r.mass == pytest.approx(m, abs=1e-12) and np.allclose(r.cog, cog, atol=1e-12)
    assert np.allclose(r.force_bias, bf, atol=1e-12) and np.allclose(r.torque_bias, bt, atol=1e-12)
    assert r.force_rms < 1e-12 and r.torque_rms < 1e-12 and r.condition > 0.2
    # without the offsets in the model the same data do not fit
    r0 = payload_from_wrenches(Rs, W, tcp=TRUE_TCP, bias=False)
    assert r0.force_rms > 0.1


def test_payload_noise_and_ill_conditioning(rng):
    m, cog = 0.348, np.array([0.0, 0.0, 0.052])
    Rs = _tilted(rng, 12, tilt=(0.8, 1.5))
    W = [gravity_wrench(R, m, cog) + np.concatenate([rng.normal(0, 0.05, 3), rng.normal(0, 0.005, 3)]) for R in Rs]
    r = payload_from_wrenches(Rs, W)
    assert abs(r.mass - m) < 4 * r.mass_std < 0.02 and np.all(np.abs(r.cog - cog) < 4 * r.cog_std)
    assert 0.03 < r.force_rms < 0.15 and 0.003 < r.torque_rms < 0.015  # ~ sigma sqrt(3 - 12/n)
    # the tool hanging straight down, only wrist 3 turned: gravity is the same in the flange frame
    down = rotvec_to_matrix([math.pi, 0.0, 0.0])
    Rz = np.array([down @ rotvec_to_matrix([0.0, 0.0, a]) for a in (0.0, 1.0, 2.0, 3.0)])
    r = payload_from_wrenches(Rz, [gravity_wrench(R, m, cog) for R in Rz])
    assert r.condition < 1e-9
    with pytest.raises(ValueError, match="at least 3"):
        payload_from_wrenches(Rs[:2], W[:2])
    assert payload_from_wrenches(Rs[:2], [gravity_wrench(R, m, cog) for R in Rs[:2]], bias=False).mass == pytest.approx(m)
