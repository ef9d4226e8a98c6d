from __future__ import annotations

import numpy as np

from roboscope_gym.safety.base import GuardContext, SafetyRule

FACTORS = ("shoulder", "elbow", "wrist")


class ConfigurationRule(SafetyRule):
    """No configuration change: the signs of the shoulder, elbow and wrist factors stay those the
    arm had at reset (crossing zero would flip the arm through a singularity)."""

    name = "configuration"

    def __init__(self) -> None:
        self.reference: dict[str, np.ndarray] = {}  # per arm: which factors are positive

    def check(self, ctx: GuardContext) -> None:
        for a in ctx.arms:
            ref = self.reference.get(a.name)
            if ref is None:
                continue
            changed = (a.factors > 0) != ref
            if changed.any():
                flipped = [FACTORS[k] for k in np.flatnonzero(changed)]
                ctx.report(self.name, a.name, "stop", float(a.factors[FACTORS.index(flipped[0])]), 0.0,
                           f"command would change the {', '.join(flipped)} configuration; arm held")

    def reset(self) -> None:
        self.reference.clear()

    def accept(self, ctx: GuardContext) -> None:
        for a in ctx.arms:  # the first command accepted sets the reference
            self.reference.setdefault(a.name, a.factors > 0)
