"""Analytic kinematics of one arm with its forceps (Pinocchio), in the world frame.

Pinocchio reads the same MJCF that the scene is built from (`mjcf.arm_xml`), one model per arm
(its MJCF reader takes only the first body tree of a file). The jaw joints are locked out of the
model, and the arm's base placement is folded into the first joint so every result is in the world
(= box) frame. Jacobians are 6 x 6, rows [linear; angular], expressed in world axes at the named
point (Pinocchio's LOCAL_WORLD_ALIGNED).
"""

from __future__ import annotations

import functools
import math
import os
import tempfile

import numpy as np
import pinocchio as pin

from roboscope_gym import kernels
from roboscope_gym.config import DEFAULT, DH, JOINT_NAMES, UR3_DH, RoboScopeConfig
from roboscope_gym.model import mjcf


@functools.lru_cache(maxsize=4)
def _base_pinocchio_model(cfg: RoboScopeConfig) -> pin.Model:
    xml = mjcf.arm_xml(cfg)
    fd, path = tempfile.mkstemp(suffix=".xml", prefix="roboscope_arm_")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(xml)
        full = pin.buildModelFromMJCF(path)
    finally:
        os.unlink(path)
    if isinstance(full, tuple):  # some builds return (model, constraint_models)
        full = full[0]
    names = list(full.names)[1:]
    expected = [*JOINT_NAMES, "jaw_a_joint", "jaw_b_joint"]
    if names != expected:
        raise RuntimeError(f"Pinocchio read joints {names} from the arm MJCF, expected {expected}")
    lock = [full.getJointId("jaw_a_joint"), full.getJointId("jaw_b_joint")]
    return pin.buildReducedModel(full, lock, pin.neutral(full))


class ArmKinematics:
    """Forward kinematics and Jacobians of one arm (`left` or `right`) in the world frame."""

    def __init__(self, arm: str, cfg: RoboScopeConfig = DEFAULT):
        mount = cfg.mount(arm)
        self.arm = arm
        self.cfg = cfg
        model = _base_pinocchio_model(cfg).copy()
        base = pin.SE3(mjcf.rot_z(mount.base_yaw), np.asarray(mount.base_pos, dtype=float))
        model.jointPlacements[1] = base * model.jointPlacements[1]
        for f in model.frames:
            if f.parentJoint == 0:
                f.placement = base * f.placement
        self.model = model
        self.data = model.createData()
        self.base = base
        self.flange_id = model.getFrameId("flange")
        self.tip_id = model.getFrameId("tool_tip")
        self.tip_offset = cfg.tool.tip_offset
        self.lower = model.lowerPositionLimit.copy()
        self.upper = model.upperPositionLimit.copy()

    def flange(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(R, p): flange orientation and position in the world frame."""
        pin.framesForwardKinematics(self.model, self.data, q)
        M = self.data.oMf[self.flange_id]
        return M.rotation.copy(), M.translation.copy()

    def tip(self, q: np.ndarray) -> np.ndarray:
        """Tool-tip (TCP) position in the world frame, m."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.tip_id].translation.copy()

    def flange_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(J, R, p): the flange Jacobian (6 x 6, world axes at the flange) and the flange pose.

        One Pinocchio call computes the kinematics and the Jacobian together."""
        J = pin.computeFrameJacobian(self.model, self.data, q, self.flange_id, pin.LOCAL_WORLD_ALIGNED)
        M = self.data.oMf[self.flange_id]
        return J, M.rotation, M.translation

    def frame_jacobian(self, q: np.ndarray, frame: str) -> np.ndarray:
        fid = self.model.getFrameId(frame)
        return pin.computeFrameJacobian(self.model, self.data, q, fid, pin.LOCAL_WORLD_ALIGNED).copy()


# ---------------------------------------------------------------------------------------------
# The DH table, directly (the reference the tests hold Pinocchio and MuJoCo to)
# ---------------------------------------------------------------------------------------------


def dh_transforms(q: np.ndarray, dh: DH = UR3_DH) -> list[np.ndarray]:
    """4 x 4 transforms of DH frames 1..6 in the base frame."""
    T = np.eye(4)
    out = []
    for i in range(6):
        ct, st = math.cos(q[i]), math.sin(q[i])
        ca, sa = math.cos(dh.alpha[i]), math.sin(dh.alpha[i])
        A = np.array(
            [
                [ct, -st * ca, st * sa, dh.a[i] * ct],
                [st, ct * ca, -ct * sa, dh.a[i] * st],
                [0.0, sa, ca, dh.d[i]],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
        T = T @ A
        out.append(T)
    return out


def singularity_factors(q: np.ndarray, dh: DH = UR3_DH) -> np.ndarray:
    """The three factors of the UR Jacobian determinant, normalized to about [-1, 1].

    det J = a2 a3 * sin(q3) * sin(q5) * (a2 cos q2 + a3 cos(q2+q3) + d5 sin(q2+q3+q4)):
    - ``shoulder``: the wrist's reach from the base axis in the arm plane, over |a2| + |a3|
      (zero: wrist over the base axis, the shoulder singularity);
    - ``elbow``: sin(q3) (zero: arm stretched or folded);
    - ``wrist``: sin(q5) (zero: wrist-1 and wrist-3 axes aligned).
    Each one's sign is a configuration (shoulder left/right, elbow up/down, wrist flip).
    """
    return kernels.singularity_factors(np.asarray(q, dtype=float), dh.a[1], dh.a[2], dh.d[4])


# ---------------------------------------------------------------------------------------------
# Pose IK (used to place the arms and to map reachability; not in the control loop)
# ---------------------------------------------------------------------------------------------


def rotation_error(R_target: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Rotation vector (world axes) taking R to R_target, rad."""
    return pin.log3(R_target @ R.T)


def solve_pose(
    kin: ArmKinematics,
    R_target: np.ndarray,
    p_target: np.ndarray,
    q0: np.ndarray,
    iters: int = 200,
    tol: float = 1e-10,
    damping: float = 1e-6,
) -> tuple[np.ndarray, float]:
    """Damped Newton IK for the flange pose; returns (q, residual). Joint limits are clipped."""
    q = np.array(q0, dtype=float)
    err = np.inf
    for _ in range(iters):
        J, R, p = kin.flange_jacobian(q)
        e = np.concatenate([p_target - p, rotation_error(R_target, R)])
        err = float(np.linalg.norm(e))
        if err < tol:
            break
        dq = J.T @ np.linalg.solve(J @ J.T + damping * np.eye(6), e)
        n = np.linalg.norm(dq)
        if n > 0.3:
            dq *= 0.3 / n
        q = np.clip(q + dq, kin.lower, kin.upper)
    return q, err


_BOX_X = np.array([1.0, 0.0, 0.0])


def tool_axis_rotation(axis: np.ndarray, roll_ref: np.ndarray = _BOX_X) -> np.ndarray:
    """A flange orientation whose z axis is `axis` and whose x axis is `roll_ref` made
    perpendicular to it (the tool's zero roll)."""
    z = axis / np.linalg.norm(axis)
    x = roll_ref - (roll_ref @ z) * z
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])
