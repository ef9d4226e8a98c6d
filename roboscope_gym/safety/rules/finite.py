from __future__ import annotations

import numpy as np

from roboscope_gym.safety.base import GuardContext, SafetyRule


class FiniteRule(SafetyRule):
    """No NaN or infinite joint command ever leaves the guard."""

    name = "finite"
    clips = True

    def check(self, ctx: GuardContext) -> None:
        if np.isfinite(ctx.q_cmd).all():
            return
        for i, name in enumerate(ctx.names):
            bad = np.flatnonzero(~np.isfinite(ctx.q_cmd[i]))
            if bad.size:
                ctx.report(self.name, name, "stop", float(bad.size), 0.0,
                           f"joint command has non-finite elements at joints {bad.tolist()}; arm held")
                ctx.q_cmd[i] = ctx.q_prev[i]
