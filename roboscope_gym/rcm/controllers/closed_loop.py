"""The default controller: closed-loop RCM and tip control, damped near singularities, within
joint position and speed limits.

Each tick solves the 6 x 6 task "RCM (2 rows) + tip position (3) + roll (1)" for a joint step by
Newton's method on the *position* errors at the commanded joints, so nothing drifts: the error left
after a tick is the Newton residual, not an integral of linearization errors as in an open-loop
q_dot = J^-1 v scheme. A second Newton step runs when the residual exceeds `newton_tol`.

- Task rows, world frame, tool axes x_t, y_t, z (flange frame), flange p, port h, w = h - p:
  RCM   e = [x_t . w, y_t . w],   row = x_t^T J_v - (x_t x w)^T J_w
  tip   e = tip_target - (p + L z),   rows = J_v - [L z]x J_w
  roll  e = wrap(roll_target - roll), row = (z - z0 / sqrt(1 - z0^2) x_ref)^T J_w
  (all exact: each row is minus the derivative of its error, so A dq = e is Newton's step)
- Weighted damped least squares: dq = (A^T W A + l^2 I)^-1 A^T W e, W ranks the RCM rows first, l grows
  from 0 as the smallest UR singularity factor (`kinematics.singularity_factors`) falls below
  `singular_margin`; away from singularities the solve is exact and the weights do not matter.
- Limits: if the step would cross a joint position limit, a bounded QP (DAQP) solves the same
  weighted problem with the joint bounds; if it only exceeds a speed limit, the whole step is
  scaled down (time scaling: the tip lags its target, the tool stays on the pivot).
"""

from __future__ import annotations

import math

import numpy as np

from roboscope_gym.config import JOINT_SPEED_LIMIT
from roboscope_gym.model.kinematics import singularity_factors
from roboscope_gym.rcm.controllers.base import ArmController, register
from roboscope_gym.rcm.geometry import wrap


_X = np.array([1.0, 0.0, 0.0])


def _skew(v: np.ndarray) -> np.ndarray:
    x, y, z = float(v[0]), float(v[1]), float(v[2])
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """3-vector cross product without np.cross's overhead (it costs ~15 us on small arrays)."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


@register
class ClosedLoopController(ArmController):
    name = "closed_loop"

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        c = self.cfg.control
        self.w = np.array([c.rcm_weight, c.rcm_weight, 1.0, 1.0, 1.0, c.roll_weight]) ** 2
        self.qd_max = JOINT_SPEED_LIMIT * c.speed_fraction
        self.last_damping = 0.0
        self.last_limited = ""  # "", "speed" or "position": what bounded the last step
        self.qp_solves = 0

    def task(self, q: np.ndarray, tip: np.ndarray, roll: float) -> tuple[np.ndarray, np.ndarray]:
        """(A, e): task Jacobian (6 x 6) and task error (6) at joints q."""
        J, R, p = self.kin.flange_jacobian(q)
        L = self.kin.tip_offset
        w = self.port - p
        z = R[:, 2]
        Jv, Jw = J[:3], J[3:]
        A = np.empty((6, 6))
        e = np.empty(6)
        # rows are minus the error's derivative, so A dq = e is Newton's step.
        # RCM: e = [x_t . w, y_t . w]; the port-coincident point of the shaft moves at Jv - [w]x Jw
        A[0:2] = R[:, :2].T @ (Jv - _skew(w) @ Jw)
        e[0:2] = w @ R[:, :2]
        # tip: e = target - (p + L z); the tip moves at Jv - [L z]x Jw
        A[2:5] = Jv - _skew(L * z) @ Jw
        e[2:5] = tip - p - L * z
        # roll, measured against box x made perpendicular to the shaft; that reference turns about
        # z as the shaft tilts, at z0 (w . x_ref) / sqrt(1 - z0^2)
        z0 = float(z[0])
        n2 = 1.0 - z0 * z0
        x_ref = (_X - z0 * z) / n2**0.5
        A[5] = (z - (z0 / n2) * (_X - z0 * z)) @ Jw
        y_ref = _cross(z, x_ref)
        x_t = R[:, 0]
        e[5] = wrap(roll - math.atan2(float(x_t @ y_ref), float(x_t @ x_ref)))
        return A, e

    def _damping(self, q: np.ndarray) -> float:
        c = self.cfg.control
        m = float(np.abs(singularity_factors(q)).min())
        if m >= c.singular_margin:
            return 0.0
        return c.damping_max * (1.0 - m / c.singular_margin)

    def _solve(self, q: np.ndarray, A: np.ndarray, e: np.ndarray, dt: float) -> np.ndarray:
        lam = self._damping(q)
        self.last_damping = lam
        if lam == 0.0:  # square and well conditioned: the exact solve, weights irrelevant
            H = g = None
            dq = np.linalg.solve(A, e)
        else:
            AtW = A.T * self.w
            H = AtW @ A
            H[np.diag_indices(6)] += lam * lam
            g = AtW @ e
            dq = np.linalg.solve(H, g)
        q_next = q + dq
        step_max = self.qd_max * dt
        in_range = bool(np.all((q_next >= self.kin.lower) & (q_next <= self.kin.upper)))
        ratio = float(np.max(np.abs(dq) / step_max))
        if in_range and ratio <= 1.0:
            self.last_limited = ""
            return dq
        if in_range:
            self.last_limited = "speed"
            return dq / ratio
        self.last_limited = "position"
        if H is None:
            AtW = A.T * self.w
            H, g = AtW @ A, AtW @ e
        lo = np.maximum(self.kin.lower - q, -step_max)
        hi = np.minimum(self.kin.upper - q, step_max)
        return self._bounded(H, g, lo, hi)

    def _bounded(self, H: np.ndarray, g: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """The same weighted problem with joint bounds lo <= dq <= hi, solved by DAQP."""
        import daqp  # needed only when a joint limit binds

        self.qp_solves += 1
        x, _, exitflag, _ = daqp.solve(
            np.ascontiguousarray(H + 1e-9 * np.eye(6)),
            np.ascontiguousarray(-g),
            np.zeros((0, 6)),
            np.ascontiguousarray(hi, dtype=float),
            np.ascontiguousarray(lo, dtype=float),
            np.zeros(6, dtype=np.int32),
        )
        if exitflag < 1:  # infeasible or failed: stand still rather than guess
            return np.zeros(6)
        return np.asarray(x, dtype=float)

    def sync(self, q: np.ndarray) -> None:
        super().sync(q)
        self._at = None  # (q, A, e-parts) cached from the last evaluation

    def _task_cached(self, tip: np.ndarray, roll: float) -> tuple[np.ndarray, np.ndarray]:
        """Task at self.q, reusing the Jacobian and pose computed at the end of the last tick
        (only the target-dependent parts of the error change)."""
        if self._at is None:
            return self.task(self.q, tip, roll)
        A, e, tip_pos, roll_meas = self._at
        e = e.copy()
        e[2:5] = tip - tip_pos
        e[5] = wrap(roll - roll_meas)
        return A, e

    def step(self, tip: np.ndarray, roll: float, dt: float) -> np.ndarray:
        gain, tol = self.cfg.control.gain, self.cfg.control.newton_tol
        q = self.q
        A, e = self._task_cached(tip, roll)
        self.iterations = 0
        for _ in range(3):
            q = q + gain * self._solve(q, A, e, dt)
            self.iterations += 1
            A, e = self.task(q, tip, roll)
            if self.last_limited or float(np.abs(e[:5]).max()) <= tol:
                break
        # what the next tick needs at q: A, the RCM error, the tip and the measured roll
        self._at = (A, e, tip - e[2:5], wrap(roll - e[5]))
        self.q = q
        return q.copy()
