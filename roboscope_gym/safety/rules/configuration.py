from __future__ import annotations

from roboscope_gym.safety.base import GuardContext, SafetyRule

FACTORS = ("shoulder", "elbow", "wrist")


class ConfigurationRule(SafetyRule):
    """No configuration change: the signs of the shoulder, elbow and wrist factors stay those the
    arm had at reset (crossing zero would flip the arm through a singularity)."""

    name = "configuration"

    def __init__(self) -> None:
        self.reference: dict[str, tuple[bool, bool, bool]] = {}  # per arm: which factors are positive

    def check(self, ctx: GuardContext) -> None:
        for a in ctx.arms:
            ref = self.reference.get(a.name)
            if ref is None:
                continue
            f = a.factors
            if (f[0] > 0) != ref[0] or (f[1] > 0) != ref[1] or (f[2] > 0) != ref[2]:
                flipped = [FACTORS[k] for k in range(3) if (f[k] > 0) != ref[k]]
                ctx.report(self.name, a.name, "stop", float(a.factors[FACTORS.index(flipped[0])]), 0.0,
                           f"command would change the {', '.join(flipped)} configuration; arm held")

    def reset(self) -> None:
        self.reference.clear()

    def accept(self, ctx: GuardContext) -> None:
        for a in ctx.arms:  # the first command accepted sets the reference
            if a.name not in self.reference:
                self.reference[a.name] = tuple(v > 0 for v in a.factors)
