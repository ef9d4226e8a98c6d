from __future__ import annotations

import numpy as np
from numba import njit

from roboscope_gym import kernels
from roboscope_gym.safety.base import CODE_RCM, NONE, STOP, WARN, CompiledRule, worse


@njit(cache=True)
def rcm_check(row, prev, has, P):
    """The decision for one arm's metrics `row`: stop past P[1] when no better than the accepted
    command (`prev`, `has`), warn past P[0]. Returns (level, value, limit, 0, 0, 0.0)."""
    err = row[kernels.M_RCM]
    if err > P[1] and worse(err, prev, has, True):
        return STOP, err, P[1], 0, 0, 0.0
    if err > P[0]:
        return WARN, err, P[0], 0, 0, 0.0
    return NONE, 0.0, 0.0, 0, 0, 0.0


@njit(cache=True)
def rcm_accept(row, prev, has):
    return row[kernels.M_RCM]


class RCMRule(CompiledRule):
    """The shaft stays on its pivot: the port's distance from the shaft axis against the warn and
    stop thresholds (the shaft has 1.5 mm radial clearance in the port)."""

    name = "rcm"
    code = CODE_RCM
    remembers = True

    def params(self, cfg, n_arms):
        return np.array([cfg.safety.rcm_warn, cfg.safety.rcm_stop])

    def message(self, level, value, limit, i0, i1, x):
        if level == STOP:
            return f"shaft {value * 1e3:.3f} mm off its port, stop at {limit * 1e3:.2f} mm; arm held"
        return f"shaft {value * 1e3:.3f} mm off its port (warn at {limit * 1e3:.2f} mm)"
