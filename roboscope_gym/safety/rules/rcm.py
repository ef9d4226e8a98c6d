from __future__ import annotations

from roboscope_gym.safety.base import GuardContext, SafetyRule


class RCMRule(SafetyRule):
    """The shaft stays on its pivot: the port's distance from the shaft axis against the warn and
    stop thresholds (the shaft has 1.5 mm radial clearance in the port)."""

    name = "rcm"

    def check(self, ctx: GuardContext) -> None:
        s = ctx.cfg.safety
        for a in ctx.arms:
            err = a.rcm_error
            if err > s.rcm_stop and ctx.worse(self.name, a.name, err):
                ctx.report(self.name, a.name, "stop", err, s.rcm_stop,
                           f"shaft {err * 1e3:.3f} mm off its port, stop at {s.rcm_stop * 1e3:.2f} mm; arm held")
            elif err > s.rcm_warn:
                ctx.report(self.name, a.name, "warn", err, s.rcm_warn,
                           f"shaft {err * 1e3:.3f} mm off its port (warn at {s.rcm_warn * 1e3:.2f} mm)")

    def accept(self, ctx: GuardContext) -> None:
        for a in ctx.arms:
            ctx.previous[(self.name, a.name)] = a.rcm_error
