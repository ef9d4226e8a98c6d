import numpy as np

from roboscope_gym.config import ARM_NAMES, DEFAULT
from roboscope_gym.model.kinematics import ArmKinematics, singularity_factors
from roboscope_gym.model.placement import home_configuration, reach_map
from roboscope_gym.rcm import geometry as geo


def test_home_puts_each_tool_through_its_port():
    for arm in ARM_NAMES:
        q = home_configuration(arm)
        kin = ArmKinematics(arm)
        R, p = kin.flange(q)
        assert geo.rcm_error(R, p, DEFAULT.box.port_position(arm)) < 1e-9
        assert np.abs(singularity_factors(q)).min() > 0.2  # well away from singularities


def test_each_arm_reaches_its_port_cone():
    for arm in ARM_NAMES:
        r = reach_map(arm)  # 9 x 7 x 5 grid of the workspace
        assert r.in_cone.sum() > 30
        assert r.coverage >= 0.97, f"{arm} reaches only {r.coverage:.1%} of its port's cone"
