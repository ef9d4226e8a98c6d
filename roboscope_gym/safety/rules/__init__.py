"""The guard's rules, one per file; each answers one question about a proposed command."""

from roboscope_gym.safety.rules.collision import CollisionRule
from roboscope_gym.safety.rules.configuration import ConfigurationRule
from roboscope_gym.safety.rules.finite import FiniteRule
from roboscope_gym.safety.rules.joint_limit import JointLimitRule
from roboscope_gym.safety.rules.joint_speed import JointSpeedRule
from roboscope_gym.safety.rules.rcm import RCMRule
from roboscope_gym.safety.rules.reach import ReachRule
from roboscope_gym.safety.rules.singularity import SingularityRule
from roboscope_gym.safety.rules.tilt import TiltRule

__all__ = ["CollisionRule", "ConfigurationRule", "FiniteRule", "JointLimitRule", "JointSpeedRule", "RCMRule",
           "ReachRule", "SingularityRule", "TiltRule"]
