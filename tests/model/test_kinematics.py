"""Pinocchio against MuJoCo and the DH table, to 1e-9 m / 1e-9 rad."""

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from roboscope_gym.config import ARM_NAMES, DEFAULT, JOINT_NAMES, UR3_DH
from roboscope_gym.model.kinematics import ArmKinematics, dh_transforms, singularity_factors
from roboscope_gym.model.mjcf import rot_z
from roboscope_gym.model.scene import ArmIndex, build_model

N = 25


@pytest.fixture(scope="module")
def sim():
    m = build_model()
    return m, mujoco.MjData(m)


def _random_q(rng):
    return rng.uniform(-np.pi, np.pi, 6)


@pytest.mark.parametrize("arm", ARM_NAMES)
def test_fk_matches_mujoco_and_dh(arm, sim, rng):
    m, d = sim
    kin = ArmKinematics(arm)
    idx = ArmIndex.of(m, arm)
    mount = DEFAULT.mount(arm)
    Rb, pb = rot_z(mount.base_yaw), np.array(mount.base_pos)
    for _ in range(N):
        q = _random_q(rng)
        d.qpos[idx.qpos] = q
        mujoco.mj_kinematics(m, d)
        R, p = kin.flange(q)
        T6 = dh_transforms(q)[-1]
        # flange: Pinocchio vs MuJoCo vs DH
        assert np.abs(p - d.site_xpos[idx.flange_site]).max() < 1e-9
        assert np.abs(R - d.site_xmat[idx.flange_site].reshape(3, 3)).max() < 1e-9
        assert np.abs(p - (Rb @ T6[:3, 3] + pb)).max() < 1e-9
        assert np.linalg.norm(pin.log3((Rb @ T6[:3, :3]).T @ R)) < 1e-9
        # tool tip: on the flange z axis at the tool offset
        tip = kin.tip(q)
        assert np.abs(tip - d.site_xpos[idx.tip_site]).max() < 1e-9
        assert np.abs(tip - (p + DEFAULT.tool.tip_offset * R[:, 2])).max() < 1e-9


@pytest.mark.parametrize("arm", ARM_NAMES)
def test_jacobians_match_mujoco_and_finite_differences(arm, sim, rng):
    m, d = sim
    kin = ArmKinematics(arm)
    idx = ArmIndex.of(m, arm)
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    for _ in range(N):
        q = _random_q(rng)
        d.qpos[idx.qpos] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        for site, frame in ((idx.flange_site, "flange"), (idx.tip_site, "tool_tip")):
            J = kin.frame_jacobian(q, frame)
            mujoco.mj_jacSite(m, d, jp, jr, site)
            assert np.abs(J[:3] - jp[:, idx.dof]).max() < 1e-9
            assert np.abs(J[3:] - jr[:, idx.dof]).max() < 1e-9
        # the flange Jacobian against central differences of the DH forward kinematics
        J, _, _ = kin.flange_jacobian(q)
        Rb = rot_z(DEFAULT.mount(arm).base_yaw)
        h = 1e-5
        for j in range(6):
            dq = np.zeros(6)
            dq[j] = h
            Tp, Tm = dh_transforms(q + dq)[-1], dh_transforms(q - dq)[-1]
            v = Rb @ (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
            w = Rb @ pin.log3(Tp[:3, :3] @ Tm[:3, :3].T) / (2 * h)
            assert np.abs(J[:3, j] - v).max() < 1e-9
            assert np.abs(J[3:, j] - w).max() < 1e-9


def test_pinocchio_reads_one_arm_with_ur_joint_names():
    kin = ArmKinematics("left")
    assert list(kin.model.names)[1:] == list(JOINT_NAMES)
    assert kin.model.nq == 6


def test_determinant_factorisation(rng):
    """det J = a2 a3 (shoulder * (|a2|+|a3|)) * elbow * wrist: the singularity factors are exact."""
    kin = ArmKinematics("left")
    a2, a3 = UR3_DH.a[1], UR3_DH.a[2]
    for _ in range(N):
        q = _random_q(rng)
        J, _, _ = kin.flange_jacobian(q)
        f = singularity_factors(q)
        assert np.linalg.det(J) == pytest.approx(a2 * a3 * (abs(a2) + abs(a3)) * f.prod(), abs=1e-12)
