from __future__ import annotations

import numpy as np

from roboscope_gym.config import JOINT_NAMES
from roboscope_gym.safety.base import GuardContext, SafetyRule


class JointLimitRule(SafetyRule):
    """Joint positions inside their limits: refuse a command past a limit, warn near one."""

    name = "joint_limit"

    def __init__(self, lower: np.ndarray, upper: np.ndarray):
        self.lower, self.upper = lower, upper  # (n_arms, 6) rad

    def check(self, ctx: GuardContext) -> None:
        margin = ctx.cfg.safety.joint_limit_margin
        over = np.maximum(self.lower - ctx.q_cmd, ctx.q_cmd - self.upper)  # > 0: past the limit
        if over.max() <= -margin:
            return
        prev = np.maximum(self.lower - ctx.q_prev, ctx.q_prev - self.upper)
        for i, name in enumerate(ctx.names):
            k = int(np.argmax(over[i]))
            q, o = ctx.q_cmd[i, k], over[i, k]
            limit = self.upper[i, k] if q > 0 else self.lower[i, k]
            if o > 0 and o > prev[i, k]:
                ctx.report(self.name, name, "stop", q, limit, f"{JOINT_NAMES[k]} would go {o:.4f} rad past its limit; arm held")
            elif o > -margin:
                ctx.report(self.name, name, "warn", q, limit, f"{JOINT_NAMES[k]} within {-o:.4f} rad of its limit")
