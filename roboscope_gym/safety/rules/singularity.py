from __future__ import annotations

import numpy as np
from numba import njit

from roboscope_gym import kernels
from roboscope_gym.safety.base import CODE_SINGULARITY, NONE, STOP, WARN, CompiledRule, worse

FACTORS = ("shoulder", "elbow", "wrist")


@njit(cache=True)
def _smallest(row):
    """(smallest |factor|, its index): the first of equals, as Python's min and list.index."""
    m, k = abs(row[kernels.M_F]), 0
    for j in (1, 2):
        v = abs(row[kernels.M_F + j])
        if v < m:
            m, k = v, j
    return m, k


@njit(cache=True)
def singularity_check(row, prev, has, P):
    """Warn below the factor P[0]; stop below P[1] unless it improves on the accepted command.
    Returns (level, value, limit, factor index, 0, 0.0)."""
    m, k = _smallest(row)
    if m >= P[0]:
        return NONE, 0.0, 0.0, 0, 0, 0.0
    if m < P[1] and worse(m, prev, has, False):
        return STOP, m, P[1], k, 0, 0.0
    return WARN, m, P[0], k, 0, 0.0


@njit(cache=True)
def singularity_accept(row, prev, has):
    return _smallest(row)[0]


class SingularityRule(CompiledRule):
    """Distance from the UR3's three singularities (the factors of det J, normalized)."""

    name = "singularity"
    code = CODE_SINGULARITY
    remembers = True

    def params(self, cfg, n_arms):
        return np.array([cfg.safety.singular_warn, cfg.safety.singular_stop])

    def message(self, level, value, limit, i0, i1, x):
        if level == STOP:
            return f"{FACTORS[i0]} singularity factor {value:.4f} below {limit}; arm held"
        return f"near the {FACTORS[i0]} singularity (factor {value:.4f})"
