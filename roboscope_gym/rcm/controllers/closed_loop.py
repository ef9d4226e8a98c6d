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
- Away from singularities the step is the exact solve A dq = e. Near one (the smallest UR
  singularity factor, `kinematics.singularity_factors`, below `singular_margin`) the RCM rows keep
  strict priority and the tip and roll rows are solved by damped least squares in their null
  space, the damping growing as the factor falls, and the joint speed limit shrinking with it:
  the tip slows, the tool stays on its pivot.
- Joint accelerations are limited (`joint_accel`): the servos never see a velocity step, not even
  when a target stops dead at the workspace's edge.
- Limits: a step faster than the speed or acceleration limits keeps its whole RCM correction and
  as much of its tracking part as the limits allow (the tip lags its target, the tool stays on
  the pivot). If the step would cross a joint position limit, or no such scaling fits the limits
  (an acceleration limit that forbids stopping at once), a bounded QP (DAQP) solves the task with
  all the joint bounds, the RCM rows weighted `rcm_weight` above the others.
- Damping, limits and the catch-up after a hold are one compiled kernel,
  `kernels.closed_loop_solve`; this class adds Pinocchio's kinematics and the QP.
"""

from __future__ import annotations

import daqp
import numpy as np

from roboscope_gym import kernels
from roboscope_gym.config import JOINT_SPEED_LIMIT, UR3_DH
from roboscope_gym.rcm.controllers.base import ArmController, register


@register
class ClosedLoopController(ArmController):
    name = "closed_loop"

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        c = self.cfg.control
        self.weights = np.array([1.0, 1.0, 1.0, c.roll_weight]) ** 2  # tip x, y, z, roll
        self.qd_max = JOINT_SPEED_LIMIT * c.speed_fraction
        self.qd_max[:5] = np.minimum(self.qd_max[:5], c.shaft_joint_speed)
        self._dh = (UR3_DH.a[1], UR3_DH.a[2], UR3_DH.d[4])
        self._params = np.array([0.0, *self._dh, c.singular_margin, c.damping_max, c.joint_accel,
                                 c.catch_up_speed, c.catch_up_roll])
        self.last_damping = 0.0
        self.last_limited = ""  # "", "speed" or "bounded": what limited the last step
        self.iterations = 0
        self.qp_solves = 0
        self._at = None
        self._dq_prev = np.zeros(6)  # the last tick's joint step (rad)

    def task(self, q: np.ndarray, tip: np.ndarray, roll: float) -> tuple[np.ndarray, np.ndarray]:
        """(A, e): task Jacobian (6 x 6) and task error (6) at joints q (see `kernels.closed_loop_task`)."""
        J, R, p = self.kin.flange_jacobian(q)
        return kernels.closed_loop_task(J, R, p, self.port, self.kin.tip_offset, tip, roll)

    def _solve(self, q: np.ndarray, A: np.ndarray, e: np.ndarray, taken: np.ndarray, rcm_only: bool,
               first: bool) -> np.ndarray:
        """One iteration: joint step toward the targets within every limit (`kernels.closed_loop_solve`);
        a bounded QP when no scaling of the tracking part fits them."""
        dq, status, lam, lo, hi = kernels.closed_loop_solve(
            A, e, q, taken, self._dq_prev, self.kin.lower, self.kin.upper, self.qd_max, self.weights,
            self._params, rcm_only, first,
        )
        self.last_damping = lam
        self.last_limited = ("", "speed", "bounded")[status]
        if status != kernels.STEP_BOUNDED:
            return dq
        # the bounded QP weighs the RCM rows far above the others instead of a strict priority
        w = np.concatenate([np.full(2, self.cfg.control.rcm_weight**2), self.weights])
        if rcm_only:
            w[2:] = 0.0
        AtW = A.T * w
        H = AtW @ A + (lam * lam + 1e-10) * np.eye(6)
        # joint position limits win over the acceleration limit
        pl, ph = self.kin.lower - q, self.kin.upper - q
        lo, hi = np.clip(lo, pl, ph), np.clip(hi, pl, ph)
        lo = np.minimum(lo, hi)
        return self._bounded(H, AtW @ e, lo, hi)

    def _bounded(self, H: np.ndarray, g: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """The same weighted problem with joint bounds lo <= dq <= hi, solved by DAQP."""
        self.qp_solves += 1
        x, _, exitflag, _ = daqp.solve(
            np.ascontiguousarray(H),
            np.ascontiguousarray(-g),
            np.zeros((0, 6)),
            np.ascontiguousarray(hi, dtype=float),
            np.ascontiguousarray(lo, dtype=float),
            np.zeros(6, dtype=np.int32),
        )
        if exitflag < 1:  # infeasible or failed: stand still rather than guess
            return np.zeros(6)
        return np.clip(np.asarray(x, dtype=float), lo, hi)  # DAQP meets bounds to its 1e-6 tolerance

    def sync(self, q: np.ndarray) -> None:
        super().sync(q)
        self._at = None  # (q, A, e-parts) cached from the last evaluation
        self._dq_prev = np.zeros(6)

    def _task_cached(self, tip: np.ndarray, roll: float) -> tuple[np.ndarray, np.ndarray]:
        """Task at self.q, reusing the Jacobian and pose computed at the end of the last tick
        (only the target-dependent parts of the error change)."""
        if self._at is None:
            return self.task(self.q, tip, roll)
        A, e, tip_pos, roll_meas = self._at
        e = e.copy()
        e[2:5] = tip - tip_pos
        e[5] = kernels.wrap(roll - roll_meas)
        return A, e

    def step(self, tip: np.ndarray, roll: float, dt: float) -> np.ndarray:
        """Newton steps on the task at the commanded joints. The first step goes for all targets;
        up to two more follow while the residual exceeds `newton_tol`. These are full steps when
        the first was neither damped nor limited, RCM-only corrections otherwise: a damped or
        limited step is large and leaves a second-order RCM error that must not wait a tick."""
        tol = self.cfg.control.newton_tol
        self._params[kernels.P_DT] = dt
        q0 = self.q
        A, e = self._task_cached(tip, roll)
        q = q0 + self._solve(q0, A, e, _ZERO6, False, True)
        A, e = self.task(q, tip, roll)
        exact = not (self.last_limited or self.last_damping)
        limited = self.last_limited
        self.iterations = 1
        while self.iterations < 3:
            residual = kernels.max_abs(e, 5 if exact else 2)
            if residual <= tol:
                break
            q = q + self._solve(q, A, e, q - q0, not exact, False)
            A, e = self.task(q, tip, roll)
            self.iterations += 1
        self.last_limited = limited or self.last_limited
        self._dq_prev = q - q0
        # what the next tick needs at q: A, the RCM error, the tip and the measured roll
        self._at = (A, e, tip - e[2:5], kernels.wrap(roll - e[5]))
        self.q = q
        return q.copy()

    @property
    def tip(self) -> np.ndarray:
        """Tool-tip position (m) of the last command, from the step's own kinematics."""
        if self._at is None:
            return self.kin.tip(self.q)
        return self._at[2]


_ZERO6 = np.zeros(6)
