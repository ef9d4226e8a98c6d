from __future__ import annotations

import math

from roboscope_gym.safety.base import GuardContext, SafetyRule


class TiltRule(SafetyRule):
    """The shaft's tilt from vertical stays within what the port lets through: the tip target keeps
    `control.max_tilt`, but an arm that lags its target (damped near a singularity, held by
    another rule) can be commanded past it; beyond `max_tilt + safety.tilt_margin` the tilted
    shaft no longer fits the 8 mm hole and jams on the grommet (docs/safety.md), so such a command
    is refused."""

    name = "tilt"

    def check(self, ctx: GuardContext) -> None:
        limit = ctx.cfg.control.max_tilt + ctx.cfg.safety.tilt_margin
        for a in ctx.arms:
            tilt = _tilt(a.R)
            if tilt > limit and ctx.worse(self.name, a.name, tilt):
                ctx.report(self.name, a.name, "stop", tilt, limit,
                           f"shaft tilted {math.degrees(tilt):.1f} deg from vertical, past the port's "
                           f"{math.degrees(limit):.1f} deg; arm held")

    def accept(self, ctx: GuardContext) -> None:
        for a in ctx.arms:
            ctx.previous[(self.name, a.name)] = _tilt(a.R)


def _tilt(R) -> float:
    """Angle (rad) of the shaft (flange z, pointing into the box) from straight down."""
    return math.acos(max(-1.0, min(1.0, -float(R[2, 2]))))
