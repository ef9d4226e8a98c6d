from __future__ import annotations

from numba import njit

from roboscope_gym import kernels
from roboscope_gym.safety.base import CODE_CONFIGURATION, NONE, STOP, CompiledRule

FACTORS = ("shoulder", "elbow", "wrist")


@njit(cache=True)
def _signs(row):
    """Bit k set: factor k (shoulder, elbow, wrist) is positive."""
    return ((1 if row[kernels.M_F] > 0 else 0) | (2 if row[kernels.M_F + 1] > 0 else 0)
            | (4 if row[kernels.M_F + 2] > 0 else 0))


@njit(cache=True)
def configuration_check(row, prev, has, P):
    """Stop a command whose factor signs differ from the reference `prev` (bits, see `_signs`;
    `has`: taken). Returns (level, first flipped factor's value, 0.0, flipped bits, 0, 0.0)."""
    if not has:
        return NONE, 0.0, 0.0, 0, 0, 0.0
    flipped = _signs(row) ^ int(prev)
    if flipped == 0:
        return NONE, 0.0, 0.0, 0, 0, 0.0
    k = 0 if flipped & 1 else (1 if flipped & 2 else 2)
    return STOP, row[kernels.M_F + k], 0.0, flipped, 0, 0.0


@njit(cache=True)
def configuration_accept(row, prev, has):
    """The first command accepted sets the reference."""
    return prev if has else float(_signs(row))


class ConfigurationRule(CompiledRule):
    """No configuration change: the signs of the shoulder, elbow and wrist factors stay those the
    arm had at reset (crossing zero would flip the arm through a singularity)."""

    name = "configuration"
    code = CODE_CONFIGURATION
    remembers = True

    def message(self, level, value, limit, i0, i1, x):
        flipped = [FACTORS[k] for k in range(3) if i0 & (1 << k)]
        return f"command would change the {', '.join(flipped)} configuration; arm held"
