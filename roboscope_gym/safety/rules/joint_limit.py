from __future__ import annotations

import numpy as np
from numba import njit

from roboscope_gym.config import JOINT_NAMES
from roboscope_gym.safety.base import CODE_JOINT_LIMIT, NONE, STOP, WARN, CompiledRule, stopping_steps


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
    less far past than the last command `q_prev`, warn within the margin P[0]. A command is
    judged where it would come to rest if held: q plus its velocity's stopping travel, P[1] times
    the step q - q_prev (the braking ramp's travel and the servo's lag, `base.stopping_steps`), so
    that a joint driven at speed toward a limit is held early enough to stop inside it. P[2:] the
    lower then the upper limits (n_arms x 6 each, rad). Returns (level, joint position, its limit,
    joint, 0, how far past)."""
    n = q.shape[1]
    arms = q.shape[0]
    lower = P[2 + i * n : 2 + (i + 1) * n]
    upper = P[2 + (arms + i) * n : 2 + (arms + i + 1) * n]
    rest = q.copy()
    for j in range(n):
        rest[i, j] = q[i, j] + P[1] * (q[i, j] - q_prev[i, j])
    o, k = furthest_past(rest, i, lower, upper)
    qv = q[i, k]
    limit = upper[k] if qv > 0 else lower[k]
    if o > 0 and o > _past(q_prev, i, k, lower, upper):
        return STOP, qv, limit, k, 0, o
    if o > -P[0]:
        return WARN, qv, limit, k, 0, o
    return NONE, 0.0, 0.0, 0, 0, 0.0


class JointLimitRule(CompiledRule):
    """Joint positions inside their limits: refuse a command past a limit, or one whose stopping
    travel (`stopping_steps`) would carry the joint past it, warn near one."""

    name = "joint_limit"
    code = CODE_JOINT_LIMIT

    def __init__(self, lower: np.ndarray, upper: np.ndarray):
        self.lower, self.upper = lower, upper  # (n_arms, 6) rad

    def params(self, cfg, n_arms):
        return np.r_[cfg.safety.joint_limit_margin, stopping_steps(cfg), np.asarray(self.lower, float).ravel(),
                     np.asarray(self.upper, float).ravel()]

    def message(self, level, value, limit, i0, i1, x):
        if level == STOP:
            return f"{JOINT_NAMES[i0]} would go {x:.4f} rad past its limit; arm held"
        return f"{JOINT_NAMES[i0]} within {-x:.4f} rad of its limit"
