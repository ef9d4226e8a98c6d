from __future__ import annotations

import math

from numba import njit

from roboscope_gym.safety.base import CODE_FINITE, NONE, STOP, CompiledRule


@njit(cache=True)
def finite_clip(q_prev, q, i, P):
    """Arm `i`'s command with a NaN or infinite element is replaced by its last command `q_prev[i]`.
    Returns (level, count of bad elements, 0.0, their joints as bits, 0, 0.0)."""
    bad, count = 0, 0
    for k in range(q.shape[1]):
        if not math.isfinite(q[i, k]):
            bad |= 1 << k
            count += 1
    if count == 0:
        return NONE, 0.0, 0.0, 0, 0, 0.0
    q[i] = q_prev[i]
    return STOP, float(count), 0.0, bad, 0, 0.0


class FiniteRule(CompiledRule):
    """No NaN or infinite joint command ever leaves the guard."""

    name = "finite"
    clips = True
    code = CODE_FINITE

    def message(self, level, value, limit, i0, i1, x):
        bad = [k for k in range(6) if i0 & (1 << k)]
        return f"joint command has non-finite elements at joints {bad}; arm held"
