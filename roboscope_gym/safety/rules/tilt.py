from __future__ import annotations

import math

import numpy as np
from numba import njit

from roboscope_gym import kernels
from roboscope_gym.safety.base import CODE_TILT, NONE, STOP, CompiledRule, stopping_steps, worse


@njit(cache=True)
def tilt_check(row, prev, has, P):
    """Stop a shaft tilted past P[0] from straight down, or tilting so fast that its stopping
    travel (P[1] times its tilt step since the accepted command, `base.stopping_steps`)
    would carry it past, unless it improves on the accepted command. Returns (level, value,
    limit, 0, 0, 0.0)."""
    tilt = row[kernels.M_TILT]
    rest = tilt + P[1] * (tilt - prev) if has else tilt
    if (tilt > P[0] or rest > P[0]) and worse(tilt, prev, has, True):
        return STOP, tilt, P[0], 0, 0, 0.0
    return NONE, 0.0, 0.0, 0, 0, 0.0


@njit(cache=True)
def tilt_accept(row, prev, has):
    return row[kernels.M_TILT]


class TiltRule(CompiledRule):
    """The shaft's tilt from vertical stays within what the port lets through: the tip target keeps
    `control.max_tilt`, but an arm that lags its target (damped near a singularity, held by
    another rule) can be commanded past it; beyond `max_tilt + safety.tilt_margin` the tilted
    shaft no longer fits the 8 mm hole and jams on the grommet (docs/safety.md), so such a command
    is refused, and so is one tilting fast enough that a hold's braking would carry it past."""

    name = "tilt"
    code = CODE_TILT
    remembers = True

    def params(self, cfg, n_arms):
        return np.array([cfg.control.max_tilt + cfg.safety.tilt_margin, stopping_steps(cfg)])

    def message(self, level, value, limit, i0, i1, x):
        return (f"shaft tilted {math.degrees(value):.1f} deg from vertical, past the port's "
                f"{math.degrees(limit):.1f} deg; arm held")
