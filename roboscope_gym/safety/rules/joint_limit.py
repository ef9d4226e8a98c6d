from __future__ import annotations

import numpy as np
from numba import njit

from roboscope_gym.config import JOINT_NAMES
from roboscope_gym.safety.base import CODE_JOINT_LIMIT, NONE, STOP, WARN, CompiledRule


@njit(cache=True)
def _past(q, i, k, lower, upper):
    """How far joint k of arm i is past its limit (> 0: past), as np.maximum (a NaN wins)."""
    a, b = lower[k] - q[i, k], q[i, k] - upper[k]
    return a if (a >= b or a != a) else b


@njit(cache=True)
def furthest_past(q, i, lower, upper):
    """(how far, joint) of arm i's joint furthest past its limit (< 0: inside by that much), as
    np.argmax of np.maximum(lower - q, q - upper): the first largest, a NaN wins."""
    o, k = _past(q, i, 0, lower, upper), 0
    for j in range(1, q.shape[1]):
        if o != o:
            break
        v = _past(q, i, j, lower, upper)
        if v > o or v != v:
            o, k = v, j
    return o, k


@njit(cache=True)
def joint_limit_check(q_prev, q, i, P):
    """Arm `i`'s joint furthest past (or nearest to) its limit: stop past the limit unless it is
    less far past than the last command `q_prev`, warn within the margin P[0]; P[1:] the lower then
    the upper limits (n_arms x 6 each, rad). Returns (level, joint position, its limit, joint, 0,
    how far past)."""
    n = q.shape[1]
    arms = q.shape[0]
    lower = P[1 + i * n : 1 + (i + 1) * n]
    upper = P[1 + (arms + i) * n : 1 + (arms + i + 1) * n]
    o, k = furthest_past(q, i, lower, upper)
    qv = q[i, k]
    limit = upper[k] if qv > 0 else lower[k]
    if o > 0 and o > _past(q_prev, i, k, lower, upper):
        return STOP, qv, limit, k, 0, o
    if o > -P[0]:
        return WARN, qv, limit, k, 0, o
    return NONE, 0.0, 0.0, 0, 0, 0.0


class JointLimitRule(CompiledRule):
    """Joint positions inside their limits: refuse a command past a limit, warn near one."""

    name = "joint_limit"
    code = CODE_JOINT_LIMIT

    def __init__(self, lower: np.ndarray, upper: np.ndarray):
        self.lower, self.upper = lower, upper  # (n_arms, 6) rad

    def params(self, cfg, n_arms):
        return np.r_[cfg.safety.joint_limit_margin, np.asarray(self.lower, float).ravel(),
                     np.asarray(self.upper, float).ravel()]

    def message(self, level, value, limit, i0, i1, x):
        if level == STOP:
            return f"{JOINT_NAMES[i0]} would go {x:.4f} rad past its limit; arm held"
        return f"{JOINT_NAMES[i0]} within {-x:.4f} rad of its limit"
