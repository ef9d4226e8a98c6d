from __future__ import annotations

import numpy as np
from numba import njit

from roboscope_gym.config import JOINT_NAMES, JOINT_SPEED_LIMIT
from roboscope_gym.safety.base import CLIP, CODE_JOINT_SPEED, NONE, CompiledRule


@njit(cache=True)
def joint_speed_clip(q_prev, q, i, dt, P):
    """Arm `i`'s step faster than the joint speed limits P[0:6] (rad/s) is scaled down as a whole
    (NaN never clips). Returns (level, the fastest joint's speed, its limit, that joint, 0,
    the step's ratio to the limits)."""
    n = q.shape[1]
    worst, k = -np.inf, 0
    for j in range(n):
        r = abs(q[i, j] - q_prev[i, j]) / (P[j] * dt)
        if r > worst or r != r:  # as ndarray.max and argmax: the first largest, a NaN wins
            if worst != worst:
                continue
            worst, k = r, j
    if not worst > 1.0:
        return NONE, 0.0, 0.0, 0, 0, 0.0
    value = abs(q[i, k] - q_prev[i, k]) / dt
    for j in range(n):
        q[i, j] = q_prev[i, j] + (q[i, j] - q_prev[i, j]) / worst
    return CLIP, value, P[k], k, 0, worst


class JointSpeedRule(CompiledRule):
    """Joint speeds within the UR3's limits: a faster step is scaled down as a whole (clip), which
    keeps its direction and so the tool on its pivot."""

    name = "joint_speed"
    clips = True
    code = CODE_JOINT_SPEED

    def params(self, cfg, n_arms):
        return JOINT_SPEED_LIMIT * cfg.safety.speed_limit_fraction  # rad/s per joint

    def message(self, level, value, limit, i0, i1, x):
        return f"{JOINT_NAMES[i0]} asked {value:.3f} rad/s, limit {limit:.3f}: step scaled by {1 / x:.3f}"
