from __future__ import annotations

import numpy as np
from numba import njit

from roboscope_gym import kernels
from roboscope_gym.safety.base import CODE_REACH, NONE, STOP, CompiledRule, worse


@njit(cache=True)
def reach_check(row, prev, has, P):
    """Stop a tip more than P[0] outside the box workspace, unless it improves on the accepted
    command. Returns (level, value, limit, 0, 0, 0.0)."""
    out = row[kernels.M_OUT]
    if out > P[0] and worse(out, prev, has, True):
        return STOP, out, P[0], 0, 0, 0.0
    return NONE, 0.0, 0.0, 0, 0, 0.0


@njit(cache=True)
def reach_accept(row, prev, has):
    return row[kernels.M_OUT]


class ReachRule(CompiledRule):
    """Linear reachability: the tool tip stays inside the box workspace."""

    name = "reach"
    code = CODE_REACH
    remembers = True

    def params(self, cfg, n_arms):
        return np.array([cfg.safety.reach_margin])

    def message(self, level, value, limit, i0, i1, x):
        return f"tool tip {value * 1e3:.2f} mm outside the box workspace; arm held"
