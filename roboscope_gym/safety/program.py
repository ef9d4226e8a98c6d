"""The guard's compiled passes: the default rules' kernels run in the rules' order, in one call.

A program is an (n, 2) int64 array of (rule code, slot) rows, in the order the rules run; a slot
is the rule's row in the guard's parameter (`P`) and state (`prev`, `has`) arrays. Each kernel
decides for one arm and returns (level code, value, limit, detail, detail, detail number); a
decision other than `NONE` becomes a row of the event array `ev` (`base.E_*`), which the guard
turns into a `SafetyEvent` with the rule's message. The rules' kernels live in their own files
(`safety/rules/`); this module only orders them.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from roboscope_gym import kernels, library_patches
from roboscope_gym.safety import base
from roboscope_gym.safety.base import (
    CLIP,
    CODE_COLLISION,
    CODE_CONFIGURATION,
    CODE_FINITE,
    CODE_JOINT_LIMIT,
    CODE_JOINT_SPEED,
    CODE_RCM,
    CODE_REACH,
    CODE_SINGULARITY,
    CODE_TILT,
    F_CLIPPED,
    F_HELD,
    NONE,
    STOP,
)
from roboscope_gym.safety.rules import collision, configuration, finite, joint_limit, joint_speed, rcm, reach, singularity, tilt

_finite_clip = finite.finite_clip
_joint_speed_clip = joint_speed.joint_speed_clip
_joint_limit_check = joint_limit.joint_limit_check
_rcm_check, _rcm_accept = rcm.rcm_check, rcm.rcm_accept
_reach_check, _reach_accept = reach.reach_check, reach.reach_accept
_tilt_check, _tilt_accept = tilt.tilt_check, tilt.tilt_accept
_singularity_check, _singularity_accept = singularity.singularity_check, singularity.singularity_accept
_configuration_check, _configuration_accept = configuration.configuration_check, configuration.configuration_accept
_collision_check, _collision_accept = collision.collision_check, collision.collision_accept


@njit(cache=True)
def _record(ev, n, flags, slot, i, decision):
    lv, value, limit, i0, i1, x = decision
    if lv == NONE:
        return n
    e = ev[n]
    e[0], e[1], e[2], e[3], e[4], e[5], e[6], e[7] = slot, i, lv, value, limit, i0, i1, x
    if lv == STOP:
        flags[i] |= F_HELD
    elif lv == CLIP:
        flags[i] |= F_CLIPPED
    return n + 1


@njit(cache=True)
def clip_pass(prog, P, q_prev, q, dt, ev, n, flags):
    """Run the clip rules of `prog` on the command `q` (changed in place); returns the event count."""
    for r in range(prog.shape[0]):
        code, s = prog[r, 0], prog[r, 1]
        for i in range(q.shape[0]):
            if code == CODE_FINITE:
                d = _finite_clip(q_prev, q, i, P[s])
            elif code == CODE_JOINT_SPEED:
                d = _joint_speed_clip(q_prev, q, i, dt, P[s])
            else:
                d = (NONE, 0.0, 0.0, 0, 0, 0.0)
            n = _record(ev, n, flags, s, i, d)
    return n


@njit(cache=True)
def _decide(code, s, i, P, M, prev, has, q_prev, q):
    row, pv, hs = M[i], prev[s, i], has[s, i]
    if code == CODE_JOINT_LIMIT:
        return _joint_limit_check(q_prev, q, i, P[s])
    if code == CODE_RCM:
        return _rcm_check(row, pv, hs, P[s])
    if code == CODE_REACH:
        return _reach_check(row, pv, hs, P[s])
    if code == CODE_TILT:
        return _tilt_check(row, pv, hs, P[s])
    if code == CODE_SINGULARITY:
        return _singularity_check(row, pv, hs, P[s])
    if code == CODE_CONFIGURATION:
        return _configuration_check(row, pv, hs, P[s])
    if code == CODE_COLLISION:
        return _collision_check(row, pv, hs, P[s])
    return NONE, 0.0, 0.0, 0, 0, 0.0


@njit(cache=True)
def accept_pass(prog, M, prev, has):
    """Remember what the rules of `prog` keep of the accepted command (metrics `M`)."""
    for r in range(prog.shape[0]):
        code, s = prog[r, 0], prog[r, 1]
        for i in range(M.shape[0]):
            row, pv, hs = M[i], prev[s, i], has[s, i]
            if code == CODE_RCM:
                v = _rcm_accept(row, pv, hs)
            elif code == CODE_REACH:
                v = _reach_accept(row, pv, hs)
            elif code == CODE_TILT:
                v = _tilt_accept(row, pv, hs)
            elif code == CODE_SINGULARITY:
                v = _singularity_accept(row, pv, hs)
            elif code == CODE_CONFIGURATION:
                v = _configuration_accept(row, pv, hs)
            elif code == CODE_COLLISION:
                v = _collision_accept(row, pv, hs)
            else:
                continue
            prev[s, i], has[s, i] = v, True


@njit(cache=True)
def check_pass(prog, P, M, prev, has, q_prev, q, ev, n, flags, accept):
    """Run the check rules of `prog` on the metrics `M` of the command `q`; then, when no arm is
    held and `accept` has rows, accept the command (`accept_pass`). Returns (event count,
    accepted)."""
    for r in range(prog.shape[0]):
        code, s = prog[r, 0], prog[r, 1]
        for i in range(q.shape[0]):
            n = _record(ev, n, flags, s, i, _decide(code, s, i, P, M, prev, has, q_prev, q))
    if accept.shape[0] == 0:
        return n, False
    for i in range(flags.shape[0]):
        if flags[i] & F_HELD:
            return n, False
    accept_pass(accept, M, prev, has)
    return n, True


@njit(cache=True)
def metrics(Rs, ps, q, G, M):
    """The metrics rows `M` of every arm (`kernels.guard_metrics`) from the flange poses Rs, ps."""
    for i in range(q.shape[0]):
        kernels.guard_metrics(Rs[i], ps[i], q, G, M, i)


# numba's disk cache knows only a function's own file: the passes depend on the rules' files too,
# so that a rule edited does not leave a stale pass compiled
library_patches.numba_cache_depends_on(
    (_record, clip_pass, _decide, accept_pass, check_pass, metrics),
    [__file__, base.__file__, kernels.__file__] + [m.__file__ for m in (
        collision, configuration, finite, joint_limit, joint_speed, rcm, reach, singularity, tilt)])
