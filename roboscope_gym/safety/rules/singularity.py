from __future__ import annotations

from roboscope_gym.safety.base import GuardContext, SafetyRule

FACTORS = ("shoulder", "elbow", "wrist")


class SingularityRule(SafetyRule):
    """Distance from the UR3's three singularities (the factors of det J, normalized)."""

    name = "singularity"

    def check(self, ctx: GuardContext) -> None:
        s = ctx.cfg.safety
        for a in ctx.arms:
            f = [abs(v) for v in a.factors]
            m = min(f)
            if m >= s.singular_warn:
                continue
            which = FACTORS[f.index(m)]
            if m < s.singular_stop and ctx.worse(self.name, a.name, m, larger_is_worse=False):
                ctx.report(self.name, a.name, "stop", m, s.singular_stop,
                           f"{which} singularity factor {m:.4f} below {s.singular_stop}; arm held")
            else:
                ctx.report(self.name, a.name, "warn", m, s.singular_warn, f"near the {which} singularity (factor {m:.4f})")

    def accept(self, ctx: GuardContext) -> None:
        for a in ctx.arms:
            f0, f1, f2 = a.factors
            ctx.previous[(self.name, a.name)] = min(abs(f0), abs(f1), abs(f2))
