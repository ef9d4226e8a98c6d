"""Compiled (numba) kernels of the control tick: the small-vector math that numpy runs slowly.

A 3-vector operation costs ~1 us in numpy and ~10 ns here; the tick does hundreds of them. These
are the only implementations of this math in the package: `geometry`, the controllers, the tool
targets and the guard call them. Each documents its units and frames; all are world frame, m, rad.
Compiled on first use and cached on disk (``cache=True``); set NUMBA_DISABLE_JIT=1 to debug.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# tool-target clip flags
CLIP_WORKSPACE, CLIP_TILT, CLIP_INSERTION = 1, 2, 4
# step status
STEP_FREE, STEP_SPEED, STEP_BOUNDED = 0, 1, 2


@njit(cache=True)
def max_abs(x, n):
    """The largest |x[k]| of the first `n` elements (exact: what ``np.abs(x[:n]).max()`` gives; NaN
    if any of them is NaN), without numpy's per-call overhead of a few us on a 10-vector."""
    m = 0.0
    for k in range(n):
        v = abs(x[k])
        if v > m or v != v:
            m = v
            if v != v:
                return v
    return m


@njit(cache=True)
def lead_gap(target, tip):
    """|target - tip| (m) of two 3-vectors: the tip target's lead over the commanded tip."""
    g0, g1, g2 = target[0] - tip[0], target[1] - tip[1], target[2] - tip[2]
    return math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)


@njit(cache=True)
def rcm_error_vector(R, p, port):
    """Port offset from the shaft axis in the tool's x and y axes (m)."""
    w0, w1, w2 = port[0] - p[0], port[1] - p[1], port[2] - p[2]
    return (R[0, 0] * w0 + R[1, 0] * w1 + R[2, 0] * w2, R[0, 1] * w0 + R[1, 1] * w1 + R[2, 1] * w2)


@njit(cache=True)
def rcm_error(R, p, port):
    """Distance of the port from the shaft axis (m)."""
    ex, ey = rcm_error_vector(R, p, port)
    return math.sqrt(ex * ex + ey * ey)


@njit(cache=True)
def roll_angle(R):
    """Roll of the tool x axis about the shaft, from box x made perpendicular to the shaft (rad)."""
    z0, z1, z2 = R[0, 2], R[1, 2], R[2, 2]
    n = math.sqrt(1.0 - z0 * z0)
    xr0, xr1, xr2 = (1.0 - z0 * z0) / n, -z0 * z1 / n, -z0 * z2 / n
    # y_ref = z x x_ref
    yr0, yr1, yr2 = z1 * xr2 - z2 * xr1, z2 * xr0 - z0 * xr2, z0 * xr1 - z1 * xr0
    x0, x1, x2 = R[0, 0], R[1, 0], R[2, 0]
    return math.atan2(x0 * yr0 + x1 * yr1 + x2 * yr2, x0 * xr0 + x1 * xr1 + x2 * xr2)


@njit(cache=True)
def wrap(a):
    """Angle wrapped to (-pi, pi]."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True)
def singularity_factors(q, a2, a3, d5):
    """(shoulder, elbow, wrist) factors of the UR Jacobian determinant, normalized."""
    q2, q3, q4, q5 = q[1], q[2], q[3], q[4]
    reach = a2 * math.cos(q2) + a3 * math.cos(q2 + q3) + d5 * math.sin(q2 + q3 + q4)
    out = np.empty(3)
    out[0] = reach / (abs(a2) + abs(a3))
    out[1] = math.sin(q3)
    out[2] = math.sin(q5)
    return out


@njit(cache=True)
def tip_basis(axis):
    """Columns: the in, right and up tip directions for a shaft along the unit vector `axis`."""
    a0, a1, a2 = axis[0], axis[1], axis[2]
    r0, r1, r2 = 1.0 - a0 * a0, -a0 * a1, -a0 * a2
    n = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
    r0, r1, r2 = r0 / n, r1 / n, r2 / n
    B = np.empty((3, 3))
    B[0, 0], B[1, 0], B[2, 0] = a0, a1, a2
    B[0, 1], B[1, 1], B[2, 1] = r0, r1, r2
    B[0, 2], B[1, 2], B[2, 2] = r1 * a2 - r2 * a1, r2 * a0 - r0 * a2, r0 * a1 - r1 * a0
    return B


@njit(cache=True)
def constrain_tip(tip, port, lo, hi, margin, max_tilt, min_ins, max_ins):
    """Nearest tip (m) inside the workspace box less `margin`, the tilt cone of the port and the
    insertion range; two passes of the three projections. Returns (tip, clip flags)."""
    x, y, z = tip[0], tip[1], tip[2]
    h0, h1, h2 = port[0], port[1], port[2]
    tan_t, cos_t, sin_t = math.tan(max_tilt), math.cos(max_tilt), math.sin(max_tilt)
    flags = 0
    for _ in range(2):
        cx = min(max(x, lo[0] + margin), hi[0] - margin)
        cy = min(max(y, lo[1] + margin), hi[1] - margin)
        cz = min(max(z, lo[2] + margin), hi[2] - margin)
        if cx != x or cy != y or cz != z:
            flags |= CLIP_WORKSPACE
            x, y, z = cx, cy, cz
        vx, vy, down = x - h0, y - h1, h2 - z
        horiz = math.sqrt(vx * vx + vy * vy)
        if down <= 0.0 or horiz > down * tan_t + 1e-12:
            flags |= CLIP_TILT  # onto the cone's surface, keeping the azimuth
            ux, uy = (vx / horiz, vy / horiz) if horiz > 1e-12 else (0.0, 0.0)
            along = max(horiz * sin_t + down * cos_t, min_ins)
            vx, vy, down = along * ux * sin_t, along * uy * sin_t, along * cos_t
        depth = math.sqrt(vx * vx + vy * vy + down * down)
        if depth < min_ins or depth > max_ins:
            flags |= CLIP_INSERTION
            k = min(max(depth, min_ins), max_ins) / depth
            vx, vy, down = vx * k, vy * k, down * k
        x, y, z = h0 + vx, h1 + vy, h2 - down
    out = np.empty(3)
    out[0], out[1], out[2] = x, y, z
    return out, flags


@njit(cache=True)
def advance_tip(tip, vel, port, cmd, v_max, w_max, dv_max, dt, slow_z, slow_v, lo, hi, margin, max_tilt, min_ins,
                max_ins):
    """Tip target after one period `dt` (s) of the command `cmd` = (in, right, up) in [-1, 1].

    Full command moves the tip at `v_max` m/s along the shaft; across it, at `v_max` or the pivot
    rate `w_max` (rad/s) times the insertion depth, whichever is less: the tool turns about the
    port no faster than `w_max` however shallow it is (the paper's spherical coordinates make
    lateral commands angular rates likewise). The tip velocity `vel` (m/s, world) moves toward the
    commanded one by at most `dv_max` m/s per period, so a key press ramps up and a release ramps
    down. Below the height `slow_z` (m, world) the tip descends no faster than `slow_v` m/s (the
    floor approach: the jaws meet the floor slowly enough for the force rule to act in time).
    Returns (tip, velocity actually realized, clip flags)."""
    v = tip - port
    depth = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    B = tip_basis(v / depth)
    v_lat = min(v_max, w_max * depth)
    want = v_max * B[:, 0] * cmd[0] + v_lat * (B[:, 1] * cmd[1] + B[:, 2] * cmd[2])
    dv = want - vel
    n = math.sqrt(dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2])
    if n > dv_max:
        dv *= dv_max / n
    new_vel = vel + dv
    fastest = max(tip[2] - slow_z, 0.0) / dt + slow_v  # descent allowed this period (m/s)
    if new_vel[2] < -fastest:
        new_vel[2] = -fastest
    moved, flags = constrain_tip(tip + new_vel * dt, port, lo, hi, margin, max_tilt, min_ins, max_ins)
    if flags:
        new_vel = (moved - tip) / dt
    return moved, new_vel, flags


@njit(cache=True)
def _point_rows(Jv, Jw, s):
    """Jv - [s]x Jw: Jacobian of the point at offset s (world axes) from the flange."""
    out = np.empty((3, 6))
    for j in range(6):
        out[0, j] = Jv[0, j] - (s[1] * Jw[2, j] - s[2] * Jw[1, j])
        out[1, j] = Jv[1, j] - (s[2] * Jw[0, j] - s[0] * Jw[2, j])
        out[2, j] = Jv[2, j] - (s[0] * Jw[1, j] - s[1] * Jw[0, j])
    return out


@njit(cache=True)
def closed_loop_task(J, R, p, port, L, tip, roll):
    """Task Jacobian A (6 x 6) and error e (6) of the closed-loop controller at one configuration.

    Rows: RCM (2, tool x and y), tip position (3), roll (1). Each row is minus the derivative of its
    error, so A dq = e is Newton's step. J is the flange Jacobian (world axes, [v; w])."""
    Jv, Jw = J[:3], J[3:]
    w = port - p
    z = R[:, 2]
    A = np.empty((6, 6))
    e = np.empty(6)
    Pw = _point_rows(Jv, Jw, w)  # the port-coincident shaft point
    for j in range(6):
        A[0, j] = R[0, 0] * Pw[0, j] + R[1, 0] * Pw[1, j] + R[2, 0] * Pw[2, j]
        A[1, j] = R[0, 1] * Pw[0, j] + R[1, 1] * Pw[1, j] + R[2, 1] * Pw[2, j]
    e[0], e[1] = rcm_error_vector(R, p, port)
    A[2:5] = _point_rows(Jv, Jw, L * z)
    for k in range(3):
        e[2 + k] = tip[k] - p[k] - L * z[k]
    # roll against box x made perpendicular to the shaft; that reference turns about z as the
    # shaft tilts, at z0 (w . x_ref) / sqrt(1 - z0^2)
    z0 = z[0]
    n2 = 1.0 - z0 * z0
    c0, c1, c2 = z[0] - (z0 / n2) * (1.0 - z0 * z0), z[1] + (z0 / n2) * z0 * z[1], z[2] + (z0 / n2) * z0 * z[2]
    for j in range(6):
        A[5, j] = c0 * Jw[0, j] + c1 * Jw[1, j] + c2 * Jw[2, j]
    e[5] = wrap(roll - roll_angle(R))
    return A, e


@njit(cache=True)
def _bounded_scale(a, b, lo, hi):
    """Largest s in [0, 1] with lo <= a + s b <= hi elementwise (a: the RCM correction, b: the
    tracking step); 0 when no s fits (the caller checks)."""
    s = 1.0
    for i in range(a.shape[0]):
        if a[i] > hi[i]:
            if b[i] > 0.0:
                s = 0.0
        elif a[i] < lo[i]:
            if b[i] < 0.0:
                s = 0.0
        elif b[i] > 0.0:
            s = min(s, (hi[i] - a[i]) / b[i])
        elif b[i] < 0.0:
            s = min(s, (lo[i] - a[i]) / b[i])
    return max(s, 0.0)


@njit(cache=True)
def closed_loop_step(A, e, weights, lam, q, lower, upper, lo, hi, rcm_only=False):
    """One Newton step of the task, damped near singularities, within joint speed limits.

    The step is split into an RCM correction and a tracking part. Undamped (lam = 0) the two are
    the exact solves of A dq = [e_rcm, 0] and A dq = [0, e_task]. Damped, the RCM rows (0-1) keep
    strict priority: they are solved exactly, and the tip and roll rows (2-5, weighted by `weights`)
    by damped least squares in their null space, so the tool stays on its pivot however close the
    arm comes to a singularity. A step outside [lo, hi] (the joint speed and acceleration limits
    of this period, rad) keeps the whole RCM correction and as much of the tracking part as the
    limits allow (the tip lags, the pivot holds).
    `rcm_only` drops the tracking part (a corrective Newton step near a singularity).

    Returns (dq, status): STEP_FREE, STEP_SPEED (tracking scaled down) or STEP_BOUNDED (it would
    cross a joint limit, or no scaling of the tracking part fits [lo, hi], as when an acceleration
    limit forbids stopping at once: the caller solves the bounded QP)."""
    if lam == 0.0:
        E = np.zeros((6, 2))
        E[0, 0], E[1, 0] = e[0], e[1]
        E[2:, 1] = e[2:]
        X = np.linalg.solve(A, E)
        dq_rcm, dq_track = X[:, 0].copy(), X[:, 1].copy()
    else:
        A1, A2 = A[:2], A[2:]
        A1p = A1.T @ np.linalg.inv(A1 @ A1.T)  # 6 x 2 pseudo-inverse of the RCM rows
        dq_rcm = A1p @ e[:2]
        A2n = A2 @ (np.eye(6) - A1p @ A1)
        AtW = A2n.T * weights
        # + A1^T A1 fills the two directions A2n cannot see (those the RCM rows own); it leaves the
        # minimizer unchanged and keeps H well conditioned however small the damping is
        H = AtW @ A2n + A1.T @ A1
        for i in range(6):
            H[i, i] += lam * lam
        dq_track = np.linalg.solve(H, AtW @ (e[2:] - A2 @ dq_rcm))
    if rcm_only:
        dq_track[:] = 0.0
    dq = dq_rcm + dq_track
    inside = True
    for i in range(6):
        qn = q[i] + dq[i]
        if qn < lower[i] or qn > upper[i]:
            return dq, STEP_BOUNDED
        if dq[i] < lo[i] or dq[i] > hi[i]:
            inside = False
    if inside:
        return dq, STEP_FREE
    dq = dq_rcm + _bounded_scale(dq_rcm, dq_track, lo, hi) * dq_track
    for i in range(6):
        if dq[i] < lo[i] - 1e-12 or dq[i] > hi[i] + 1e-12:
            return dq, STEP_BOUNDED
    return dq, STEP_SPEED


# closed_loop_solve parameter vector layout
P_DT, P_A2, P_A3, P_D5, P_MARGIN, P_DAMPING, P_ACCEL, P_CATCH_LIN, P_CATCH_ROLL = range(9)


@njit(cache=True)
def closed_loop_solve(A, e, q, taken, dq_prev, lower, upper, qd_max, weights, params, rcm_only, first):
    """One iteration of the closed-loop controller, limits and damping included.

    `params` holds (dt, a2, a3, d5, singular_margin, damping_max, joint_accel, catch_up_speed,
    catch_up_roll), see P_*. On the `first` iteration of a tick a large tracking error (the arm was
    held or slowed) is cut to what the catch-up speeds close in one period. Near a singularity
    (smallest factor m below the margin) the damping is damping_max (1 - m/margin)^2 and the joint
    speed limit shrinks in proportion to m (10 % at least). The tick's whole step stays within the
    speed limits and within joint_accel of the last tick's step (`dq_prev`); `taken` is what earlier
    iterations of this tick already moved. Returns (dq, status, damping, lo, hi) with the bounds
    used, for the caller's QP when status is STEP_BOUNDED."""
    dt = params[P_DT]
    if first:
        e = e.copy()
        n = math.sqrt(e[2] * e[2] + e[3] * e[3] + e[4] * e[4])
        cap = params[P_CATCH_LIN] * dt
        if n > cap:
            e[2:5] *= cap / n
        cap = params[P_CATCH_ROLL] * dt
        if abs(e[5]) > cap:
            e[5] = cap if e[5] > 0 else -cap
    f = singularity_factors(q, params[P_A2], params[P_A3], params[P_D5])
    m = min(abs(f[0]), abs(f[1]), abs(f[2]))
    lam, slow = 0.0, 1.0
    if m < params[P_MARGIN]:
        r = m / params[P_MARGIN]
        lam = params[P_DAMPING] * (1.0 - r) * (1.0 - r)
        slow = max(0.1, r)
    dv = params[P_ACCEL] * dt * dt
    lo = np.empty(6)
    hi = np.empty(6)
    for i in range(6):
        sm = qd_max[i] * slow * dt
        lo[i] = max(-sm, dq_prev[i] - dv) - taken[i]
        hi[i] = min(sm, dq_prev[i] + dv) - taken[i]
    dq, status = closed_loop_step(A, e, weights, lam, q, lower, upper, lo, hi, rcm_only)
    return dq, status, lam, lo, hi


@njit(cache=True)
def arm_metrics(R, p, port, L, lo, hi, q, a2, a3, d5):
    """What the guard judges a command by: (tip, RCM error, distance outside the workspace
    (<= 0 inside), singularity factors)."""
    tip = np.empty(3)
    out = -1e300
    for k in range(3):
        tip[k] = p[k] + L * R[k, 2]
        out = max(out, lo[k] - tip[k], tip[k] - hi[k])
    return tip, rcm_error(R, p, port), out, singularity_factors(q, a2, a3, d5)


# the guard's per-arm metrics row (`guard_metrics`), what the compiled rules read
M_TIP, M_RCM, M_OUT, M_F, M_TILT, M_DIST, M_G1, M_G2 = 0, 3, 4, 5, 8, 9, 10, 11
M_SIZE = 12
# the per-arm geometry row `guard_metrics` reads: port (3), tip offset, workspace lo (3) and hi (3), DH a2 a3 d5
G_PORT, G_L, G_LO, G_HI, G_DH = 0, 3, 4, 7, 10
G_SIZE = 13


@njit(cache=True)
def tilt_angle(R):
    """Angle (rad) of the shaft (flange z, pointing into the box) from straight down."""
    c = -R[2, 2]
    c = c if c < 1.0 else 1.0  # as min(1, c) and max(-1, c) clamp (a NaN becomes 1)
    c = c if c > -1.0 else -1.0
    return math.acos(c)


@njit(cache=True)
def guard_metrics(R, p, q, G, M, i):
    """Fill row `i` of the metrics `M` (see M_*) for arm `i` at joints `q[i]` with flange pose
    (R, p): `arm_metrics` and the shaft's tilt; the collision columns are left as they are."""
    g = G[i]
    tip, err, out, f = arm_metrics(R, p, g[G_PORT:G_PORT + 3], g[G_L], g[G_LO:G_LO + 3], g[G_HI:G_HI + 3], q[i],
                                   g[G_DH], g[G_DH + 1], g[G_DH + 2])
    row = M[i]
    row[M_TIP], row[M_TIP + 1], row[M_TIP + 2] = tip[0], tip[1], tip[2]
    row[M_RCM], row[M_OUT] = err, out
    row[M_F], row[M_F + 1], row[M_F + 2] = f[0], f[1], f[2]
    row[M_TILT] = tilt_angle(R)
