"""The safety guard and its rules (the paper's list of safety features).

A rule is a `SafetyRule` (one question about a proposed command, in `safety/rules/`, one per file);
the guard runs the default rules and any a user passes (`RoboScopeEnv(safety_rules=[...])`,
`RCMSystem(rules=...)`). Every warning, clip and stop is a `SafetyEvent`.
"""

from roboscope_gym.safety.base import LEVEL_CODE, LEVELS, WATCHDOG_RULE, GuardContext, SafetyEvent, SafetyRule
from roboscope_gym.safety.guard import GuardResult, SafetyGuard

__all__ = ["LEVELS", "LEVEL_CODE", "WATCHDOG_RULE", "GuardContext", "GuardResult", "SafetyEvent", "SafetyGuard",
           "SafetyRule"]
