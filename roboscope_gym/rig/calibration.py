"""The set-up procedures' mathematics (numpy only): the tool centre point from touches of one point
(the 4-point method), a port's pivot from touches of it, and the payload from the wrist's wrench in
several orientations. Every function takes the flange poses the robot reports, (R, p) in one frame
(the arm's base frame on the real arm), and returns its result with the figures that say how far
to trust it: residuals and a conditioning figure. Judging them (refusing a calibration) is the
procedures' business (`roboscope_gym.rig.procedures`).

Units: m, rad, kg, N, N m. Orientations as 3 x 3 rotation matrices (flange axes in the base frame)
or, where the UR controller speaks, rotation vectors (axis times angle, rad).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: standard gravity (m/s^2)
G = 9.81


# ---------------------------------------------------------------------------------------------
# Rotation vectors (the UR controller's poses: x, y, z, rx, ry, rz)
# ---------------------------------------------------------------------------------------------


def skew(v) -> np.ndarray:
    """[v]x: skew(v) @ w == cross(v, w)."""
    x, y, z = np.asarray(v, dtype=float)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def rotvec_to_matrix(v) -> np.ndarray:
    """The rotation matrix of a rotation vector (Rodrigues)."""
    v = np.asarray(v, dtype=float)
    theta = float(np.linalg.norm(v))
    if theta < 1e-12:
        return np.eye(3) + skew(v)
    K = skew(v / theta)
    return np.eye(3) + math.sin(theta) * K + (1.0 - math.cos(theta)) * (K @ K)


def matrix_to_rotvec(R) -> np.ndarray:
    """The rotation vector of a rotation matrix, angle in [0, pi]."""
    R = np.asarray(R, dtype=float)
    c = float(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))
    theta = math.acos(c)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if theta < 1e-6:
        return w / 2.0
    if math.pi - theta < 1e-4:  # near pi: the axis from the symmetric part
        B = (R + np.eye(3)) / 2.0
        k = int(np.argmax(np.diag(B)))
        axis = B[:, k] / math.sqrt(max(B[k, k], 1e-300))
        if axis @ w < 0:
            axis = -axis
        return theta * axis / np.linalg.norm(axis)
    return theta * w / (2.0 * math.sin(theta))


def pose_to_rt(pose6) -> tuple[np.ndarray, np.ndarray]:
    """(R, p) of a UR pose [x, y, z, rx, ry, rz]."""
    pose6 = np.asarray(pose6, dtype=float)
    if pose6.shape != (6,):
        raise ValueError(f"a pose is 6 numbers [x, y, z, rx, ry, rz], got {pose6.tolist()}")
    return rotvec_to_matrix(pose6[3:]), pose6[:3].copy()


def rt_to_pose(R, p) -> list[float]:
    """The UR pose [x, y, z, rx, ry, rz] of (R, p)."""
    return [float(x) for x in np.concatenate([np.asarray(p, dtype=float), matrix_to_rotvec(R)])]


def _stack(Rs, ps=None) -> tuple[np.ndarray, np.ndarray | None]:
    Rs = np.asarray(Rs, dtype=float)
    if Rs.ndim != 3 or Rs.shape[1:] != (3, 3):
        raise ValueError(f"Rs must be (n, 3, 3) rotation matrices, got shape {Rs.shape}")
    if ps is None:
        return Rs, None
    ps = np.asarray(ps, dtype=float)
    if ps.shape != (len(Rs), 3):
        raise ValueError(f"ps must be ({len(Rs)}, 3) positions, got shape {ps.shape}")
    return Rs, ps


# ---------------------------------------------------------------------------------------------
# TCP: the 4-point method
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TcpResult:
    """The tool centre point found from n touches of one point."""

    tcp: np.ndarray  # (3,) flange -> tip, flange frame, m
    point: np.ndarray  # (3,) the touched point, in the frame of the poses, m
    rms: float  # m, RMS over the touches of |R_i tcp + p_i - point|
    max: float  # m, the largest of them
    #: the system's conditioning (rad): the smallest singular value of the stacked centred
    #: rotations [R_i - mean(R)] over sqrt(n): the RMS angle by which the touches' orientations
    #: differ, seen from the worst direction. Near 0 the touches were made from too alike angles
    #: (or turned about one axis only) and the tcp is undetermined along some direction.
    condition: float
    residuals: np.ndarray  # (n,) m, |R_i tcp + p_i - point| per touch
    #: (3,) m, the tcp's standard error per flange axis, from the residuals (0 when exact)
    tcp_std: np.ndarray

    @property
    def n(self) -> int:
        return len(self.residuals)


def _centred_condition(Rs: np.ndarray) -> tuple[float, np.ndarray]:
    """(sigma_min / sqrt(n), the centred stack (3n x 3))."""
    C = (Rs - Rs.mean(axis=0)).reshape(-1, 3)
    s = np.linalg.svd(C, compute_uv=False)
    return float(s[-1] / math.sqrt(len(Rs))), C


def tcp_from_touches(Rs, ps) -> TcpResult:
    """The TCP t (flange frame) and the touched point c from n >= 3 flange poses (R_i, p_i) whose
    tool tip touched one fixed point: least squares of R_i t + p_i = c, i.e. the stacked system
    [R_i, -I] [t; c] = -p_i. Poses in any one frame (the robot's base frame); c comes out in it."""
    Rs, ps = _stack(Rs, ps)
    n = len(Rs)
    if n < 3:
        raise ValueError(f"the TCP needs touches from at least 3 orientations (4 or more to check it), got {n}")
    A = np.concatenate([Rs, np.broadcast_to(-np.eye(3), (n, 3, 3))], axis=2).reshape(-1, 6)
    x, *_ = np.linalg.lstsq(A, -ps.reshape(-1), rcond=None)
    t, c = x[:3], x[3:]
    r = np.einsum("nij,j->ni", Rs, t) + ps - c
    res = np.linalg.norm(r, axis=1)
    condition, C = _centred_condition(Rs)
    dof = 3 * n - 6
    std: np.ndarray = np.zeros(3)
    if dof > 0 and condition > 1e-9:
        sigma2 = float((r * r).sum()) / dof
        std = np.sqrt(sigma2 * np.diag(np.linalg.inv(C.T @ C)))
    return TcpResult(tcp=t, point=c, rms=float(np.sqrt(np.mean(res * res))), max=float(res.max()),
                     condition=condition, residuals=res, tcp_std=std)


# ---------------------------------------------------------------------------------------------
# A port's pivot
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PivotResult:
    """A point (a port's pivot) from n touches with a calibrated tool."""

    point: np.ndarray  # (3,) m, the mean tip position, in the frame of the poses
    tips: np.ndarray  # (n, 3) m, each touch's tip position
    rms: float  # m, RMS distance of the touches' tips from their mean (the spread)
    max: float  # m, the largest of those distances

    @property
    def n(self) -> int:
        return len(self.tips)


def pivot_from_touches(Rs, ps, tcp) -> PivotResult:
    """The tips R_i tcp + p_i of n >= 1 touches of one point with the tool `tcp` (flange frame),
    their mean and spread."""
    Rs, ps = _stack(Rs, ps)
    if len(Rs) < 1:
        raise ValueError("a pivot needs at least one touch")
    tips = np.einsum("nij,j->ni", Rs, np.asarray(tcp, dtype=float)) + ps
    point = tips.mean(axis=0)
    d = np.linalg.norm(tips - point, axis=1)
    return PivotResult(point=point, tips=tips, rms=float(np.sqrt(np.mean(d * d))), max=float(d.max()))


# ---------------------------------------------------------------------------------------------
# Payload: mass and centre of gravity from the wrist's wrench
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PayloadResult:
    """The payload's mass and centre of gravity from n static wrenches."""

    mass: float  # kg
    cog: np.ndarray  # (3,) m from the tool flange, flange frame
    force_rms: float  # N, RMS over the poses of the force residual's magnitude
    force_max: float  # N
    torque_rms: float  # N m, likewise for the torque about the flange
    torque_max: float  # N m
    #: the conditioning (dimensionless, ~rad): the smallest singular value of the torque rows'
    #: design (the gravity direction in the flange frame, centred when offsets are fitted) over
    #: sqrt(n). Near 0 the orientations were too alike (e.g. only wrist 3 turned with the tool
    #: hanging straight down): the cog is undetermined along some direction.
    condition: float
    mass_std: float  # kg, standard error from the residuals
    cog_std: np.ndarray  # (3,) m
    #: the sensor's offsets (flange frame) when fitted, else zeros
    force_bias: np.ndarray
    torque_bias: np.ndarray
    n: int


def payload_from_wrenches(Rs, wrenches, g: float = G, tcp=(0.0, 0.0, 0.0), bias: bool = True) -> PayloadResult:
    """Mass m and cog c (flange frame) of the load on the flange from n static wrenches read in n
    flange orientations R_i (base frame; the base stands upright, gravity is -z in it).

    `wrenches` (n, 6): [force (N), torque (N m)] in base axes, the torque about the TCP `tcp`
    (flange frame; what the UR controller reports with that TCP set; zeros: about the flange),
    with no payload declared to the controller. The wrench is the load's weight on the flange:
    in the flange frame F_i = m g_i (+ b_F), tau_i = c x F_i (+ b_tau), g_i = R_i^T (0, 0, -g).
    With `bias` the sensor's constant offsets b_F, b_tau (flange frame) are fitted too (a wrist
    sensor's or an estimate's offsets); that needs >= 3 orientations whose gravity directions are
    not all alike, without it >= 2. Forces and torques are two separate least-squares problems
    (m, b_F) and (m c, b_tau)."""
    Rs, _ = _stack(Rs)
    W = np.asarray(wrenches, dtype=float)
    n = len(Rs)
    if W.shape != (n, 6):
        raise ValueError(f"wrenches must be ({n}, 6) [fx, fy, fz, tx, ty, tz], got shape {W.shape}")
    need = 3 if bias else 2
    if n < need:
        raise ValueError(f"the payload needs at least {need} orientations, got {n}")
    t = np.asarray(tcp, dtype=float)
    Rt = np.transpose(Rs, (0, 2, 1))
    F = np.einsum("nij,nj->ni", Rt, W[:, :3])  # flange frame
    tau = np.einsum("nij,nj->ni", Rt, W[:, 3:]) + np.cross(t, F)  # about the flange origin
    u = Rt @ np.array([0.0, 0.0, -1.0])  # (n, 3) unit gravity directions, flange frame
    gu = g * u
    # forces: F_i = m g u_i (+ b_F)
    Af: np.ndarray = np.zeros((n, 3, 4 if bias else 1))
    Af[:, :, 0] = gu
    if bias:
        Af[:, :, 1:] = np.eye(3)
    Af = Af.reshape(3 * n, -1)
    xf, *_ = np.linalg.lstsq(Af, F.reshape(-1), rcond=None)
    m = float(xf[0])
    # torques: tau_i = -[g u_i]x h (+ b_tau), h = m c
    At: np.ndarray = np.zeros((n, 3, 6 if bias else 3))
    At[:, :, :3] = -np.stack([skew(v) for v in gu])
    if bias:
        At[:, :, 3:] = np.eye(3)
    At = At.reshape(3 * n, -1)
    xt, *_ = np.linalg.lstsq(At, tau.reshape(-1), rcond=None)
    h = xt[:3]
    cog = h / m if abs(m) > 1e-9 else np.full(3, np.nan)
    rf = (Af @ xf - F.reshape(-1)).reshape(n, 3)
    rt = (At @ xt - tau.reshape(-1)).reshape(n, 3)
    nf, nt = np.linalg.norm(rf, axis=1), np.linalg.norm(rt, axis=1)
    # conditioning: the torque rows' design in units of g (the force rows' is never worse)
    D = -np.stack([skew(v) for v in (u - u.mean(axis=0) if bias else u)]).reshape(-1, 3)
    condition = float(np.linalg.svd(D, compute_uv=False)[-1] / math.sqrt(n))
    mass_std = 0.0
    cog_std: np.ndarray = np.zeros(3)
    dof_f, dof_t = 3 * n - Af.shape[1], 3 * n - At.shape[1]
    if condition > 1e-9 and abs(m) > 1e-9:
        if dof_f > 0:
            cov = float((rf * rf).sum()) / dof_f * np.linalg.inv(Af.T @ Af)
            mass_std = float(math.sqrt(cov[0, 0]))
        if dof_t > 0:
            cov = float((rt * rt).sum()) / dof_t * np.linalg.inv(At.T @ At)
            cog_std = np.sqrt(np.diag(cov)[:3]) / abs(m)
    return PayloadResult(
        mass=m, cog=cog, force_rms=float(np.sqrt(np.mean(nf * nf))), force_max=float(nf.max()),
        torque_rms=float(np.sqrt(np.mean(nt * nt))), torque_max=float(nt.max()), condition=condition,
        mass_std=mass_std, cog_std=cog_std,
        force_bias=xf[1:4].copy() if bias else np.zeros(3), torque_bias=xt[3:6].copy() if bias else np.zeros(3), n=n)


def gravity_wrench(R, mass: float, cog, tcp=(0.0, 0.0, 0.0), g: float = G) -> np.ndarray:
    """The wrench (6,) a load of `mass` at `cog` (flange frame) puts on the flange in orientation
    R (base frame, upright): its weight (0, 0, -m g) and that weight's torque about the TCP `tcp`
    (flange frame), both in base axes. What `payload_from_wrenches` inverts."""
    R = np.asarray(R, dtype=float)
    F = np.array([0.0, 0.0, -mass * g])
    r = R @ (np.asarray(cog, dtype=float) - np.asarray(tcp, dtype=float))
    return np.concatenate([F, np.cross(r, F)])
