from __future__ import annotations

import numpy as np

from roboscope_gym.config import JOINT_NAMES, JOINT_SPEED_LIMIT
from roboscope_gym.safety.base import GuardContext, SafetyRule


_SLOWEST = float(JOINT_SPEED_LIMIT.min())


class JointSpeedRule(SafetyRule):
    """Joint speeds within the UR3's limits: a faster step is scaled down as a whole (clip), which
    keeps its direction and so the tool on its pivot."""

    name = "joint_speed"
    clips = True

    def check(self, ctx: GuardContext) -> None:
        fraction = ctx.cfg.safety.speed_limit_fraction
        step = ctx.q_cmd - ctx.q_prev
        if float(np.abs(step).max()) <= _SLOWEST * fraction * ctx.dt:
            return  # fast path: slower than the slowest joint's limit (NaN fails the comparison)
        vmax = JOINT_SPEED_LIMIT * fraction
        ratio = np.abs(step) / (vmax * ctx.dt)
        worst = ratio.max(axis=1)
        if worst.max() <= 1.0:
            return
        for i in np.flatnonzero(worst > 1.0):
            k = int(np.argmax(ratio[i]))
            ctx.q_cmd[i] = ctx.q_prev[i] + step[i] / worst[i]
            ctx.report(self.name, ctx.names[i], "clip", abs(step[i, k]) / ctx.dt, vmax[k],
                       f"{JOINT_NAMES[k]} asked {abs(step[i, k]) / ctx.dt:.3f} rad/s, limit {vmax[k]:.3f}: "
                       f"step scaled by {1 / worst[i]:.3f}")
