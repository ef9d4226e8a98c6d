"""The safety guard and its rules (the paper's list of safety features)."""

from roboscope_gym.safety.base import SafetyEvent, SafetyRule
from roboscope_gym.safety.guard import GuardResult, SafetyGuard

__all__ = ["GuardResult", "SafetyEvent", "SafetyGuard", "SafetyRule"]
