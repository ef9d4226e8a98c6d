from __future__ import annotations

from roboscope_gym.safety.base import GuardContext, SafetyRule


class ReachRule(SafetyRule):
    """Linear reachability: the tool tip stays inside the box workspace."""

    name = "reach"

    def check(self, ctx: GuardContext) -> None:
        m = ctx.cfg.safety.reach_margin
        for a in ctx.arms:
            if a.outside > m and ctx.worse(self.name, a.name, a.outside):
                ctx.report(self.name, a.name, "stop", a.outside, m,
                           f"tool tip {a.outside * 1e3:.2f} mm outside the box workspace; arm held")

    def accept(self, ctx: GuardContext) -> None:
        for a in ctx.arms:
            ctx.previous[(self.name, a.name)] = a.outside
