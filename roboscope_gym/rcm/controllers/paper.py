"""The paper's RCM method as written (Shaker and Erden, Sec. IV-A).

Spherical coordinates of the flange about the recorded port (eqs. 1-2), flange orientation by ZYX
Euler angles with zero pitch (eq. 3), wrist-3 roll compensated, the flange twist from successive
target poses (linear part from the position difference, angular part from the quaternion of the
difference rotation), and joint velocities q_dot = J^-1 v, integrated open loop.

Two things the paper leaves implicit are made explicit here: (1) at start, wrist 3 turns the flange
so that pitch is zero on the branch where roll = theta + pi/2 (the other zero-pitch branch makes
eq. 3 turn the tool the wrong way); (2) J is the analytic flange Jacobian (the paper's numeric one
differs from it only by its finite-difference error).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from roboscope_gym.rcm import geometry as g
from roboscope_gym.rcm.controllers.base import ArmController, register


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _quaternion_rotation_vector(R: np.ndarray) -> np.ndarray:
    """Rotation vector (axis * angle, rad) of R through its unit quaternion."""
    qt = pin.Quaternion(R)
    if qt.w < 0:  # the short way round
        qt = pin.Quaternion(-qt.w, -qt.x, -qt.y, -qt.z)
    vec = np.array([qt.x, qt.y, qt.z])
    s = float(np.linalg.norm(vec))
    if s < 1e-15:
        return 2.0 * vec
    return (2.0 * math.atan2(s, qt.w) / s) * vec


@register
class PaperController(ArmController):
    name = "paper"

    def reset(self, q: np.ndarray, roll: float) -> np.ndarray:
        q = np.array(q, dtype=float)
        R, p = self.kin.flange(q)
        theta, phi, _ = g.flange_spherical(p, self.port)
        # turn wrist 3 by delta (R -> R Rz(delta)) so that pitch = 0 and roll = theta + pi/2
        x, y = R[:, 0], R[:, 1]
        delta = math.atan2(-x[2], y[2])
        for cand in (delta, delta + math.pi):
            Rc = R @ _rot_z(cand)
            r0, _p0, _ = g.rpy_zyx(Rc)
            if abs(g.wrap(r0 - (theta + math.pi / 2))) < 1e-6:
                delta = g.wrap(cand)
                break
        else:  # pragma: no cover - geometry guarantees one branch
            raise RuntimeError("no zero-pitch branch found for the paper's orientation law")
        q[5] += delta
        R, p = self.kin.flange(q)
        self.roll0, self.pitch0, self.yaw0 = g.rpy_zyx(R)
        self.theta0, self.phi0 = theta, phi
        self.user_roll0 = float(roll)
        self.sync(q)
        return self.q.copy()

    def sync(self, q: np.ndarray) -> None:
        """Re-seed at joints q: the open-loop integration restarts from their pose."""
        super().sync(q)
        self.R_prev, self.p_prev = self.kin.flange(self.q)

    def target_pose(self, tip: np.ndarray, roll: float) -> tuple[np.ndarray, np.ndarray]:
        """Eqs. (1)-(3): the flange pose for a tip target and a user roll (world frame)."""
        theta, phi, r = g.tip_to_spherical(tip, self.port, self.kin.tip_offset)
        p = g.spherical_flange(theta, phi, r, self.port)
        R = g.matrix_zyx(self.roll0 + (theta - self.theta0), self.pitch0, self.yaw0 + (phi - self.phi0))
        # the user's wrist-3 roll, compensated: a rotation about the tool axis on top of eq. (3)
        return R @ _rot_z(roll - self.user_roll0), p

    def step(self, tip: np.ndarray, roll: float, dt: float) -> np.ndarray:
        R, p = self.target_pose(tip, roll)
        v = np.empty(6)
        v[:3] = (p - self.p_prev) / dt
        # angular velocity from the quaternion of the difference rotation (world axes)
        v[3:] = _quaternion_rotation_vector(R @ self.R_prev.T) / dt
        J, _, _ = self.kin.flange_jacobian(self.q)
        self.q = self.q + np.linalg.solve(J, v) * dt
        self.R_prev, self.p_prev = R, p
        return self.q.copy()
