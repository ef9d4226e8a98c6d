"""Collisions that must never happen: arm-arm, tool-tool, arm-tool, arms and tool housings against
the box and table. Checked with MuJoCo's own collision detection on a private copy of the twin
(the same geometry the simulation uses), with every geom's margin set to the warn distance so that
near misses report their distance. The shaft against the box is the RCM rule's business, and the
jaws may touch the box floor and task objects: those pairs are left out.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from numba import njit

from roboscope_gym import kernels
from roboscope_gym.config import RoboScopeConfig
from roboscope_gym.model.mjcf import scene_xml
from roboscope_gym.model.scene import ArmIndex
from roboscope_gym.safety.base import CODE_COLLISION, NONE, STOP, WARN, CompiledRule, stopping_steps, worse

_ARM, _HOUSING, _SHAFT, _JAW = 0, 1, 2, 3  # bit = 1 << (4 * side + part)
_STATIC = 1 << 8


def _bit(side: int, part: int) -> int:
    return 1 << (4 * side + part)


def _affinity(side: int, part: int) -> int:
    other = 1 - side
    if part == _ARM:  # own arm, own tool, everything of the other arm, the box and table
        return (_bit(side, _ARM) | _bit(side, _SHAFT) | _bit(side, _HOUSING)
                | sum(_bit(other, p) for p in range(4)) | _STATIC)
    if part == _HOUSING:
        return _bit(side, _ARM) | sum(_bit(other, p) for p in range(4)) | _STATIC
    if part == _SHAFT:
        return _bit(side, _ARM) | sum(_bit(other, p) for p in range(4))
    return _bit(other, _ARM) | _bit(other, _HOUSING) | _bit(other, _SHAFT) | _bit(other, _JAW)


@njit(cache=True)
def nearest_pairs(geom, dist, owner, best, pairs):
    """Per arm, the nearest of the contacts (geom pairs `geom`, distances `dist`, m) that involve
    one of its geoms (`owner`: the arm of each geom, -1 none): `best` (inf: none) and the pair's
    geoms `pairs` (-1: none), the first of equals in contact order."""
    best[:] = np.inf
    pairs[:] = -1
    for c in range(dist.shape[0]):
        g1, g2, dd = geom[c, 0], geom[c, 1], dist[c]
        for side in (owner[g1], owner[g2]):
            if side >= 0 and dd < best[side]:
                best[side] = dd
                pairs[side, 0], pairs[side, 1] = g1, g2


@njit(cache=True)
def collision_check(row, prev, has, P):
    """Arm's nearest pair within the warn distance (the row's M_DIST, M_G1, M_G2): stop closer
    than P[1], or closing so fast that its stopping travel (P[2] times the closing since the
    accepted command, `base.stopping_steps`) would bring it closer, unless it is no closer than
    for the accepted command, else warn (limit P[0]). Returns (level, distance, limit, geom,
    geom, 0.0)."""
    g1 = int(row[kernels.M_G1])
    if g1 < 0:
        return NONE, 0.0, 0.0, 0, 0, 0.0
    dd, g2 = row[kernels.M_DIST], int(row[kernels.M_G2])
    rest = dd + P[2] * (dd - prev) if has and math.isfinite(prev) else dd
    if (dd < P[1] or rest < P[1]) and worse(dd, prev, has, False):
        return STOP, dd, P[1], g1, g2, 0.0
    return WARN, dd, P[0], g1, g2, 0.0


@njit(cache=True)
def collision_accept(row, prev, has):
    return row[kernels.M_DIST]


class CollisionRule(CompiledRule):
    name = "collision"
    code = CODE_COLLISION
    remembers = True

    def __init__(self, cfg: RoboScopeConfig, arms: tuple[str, ...]):
        self.arms = arms
        m = mujoco.MjModel.from_xml_string(scene_xml(cfg, rims=False))
        self.model, self.data = m, mujoco.MjData(m)
        index = [ArmIndex.of(m, a) for a in arms]
        for idx in index:  # each arm's six joints are consecutive in qpos
            assert np.array_equal(idx.qpos, idx.qpos[0] + np.arange(6))
        self._qpos_start = [int(idx.qpos[0]) for idx in index]
        owner = np.full(m.ngeom, -1)
        contype = np.zeros(m.ngeom, dtype=np.int64)
        affinity = np.zeros(m.ngeom, dtype=np.int64)
        names = [m.geom(i).name for i in range(m.ngeom)]
        for g, name in enumerate(names):
            side = next((k for k, a in enumerate(arms) if name.startswith(a + "/")), None)
            if side is None:
                if name.startswith("box/") or name == "table":
                    contype[g], affinity[g] = _STATIC, sum(_bit(s, p) for s in range(2) for p in (_ARM, _HOUSING))
                continue  # port rims and anything else: not checked here
            part = {"housing": _HOUSING, "shaft": _SHAFT, "jaw_a": _JAW, "jaw_b": _JAW}.get(name.split("/", 1)[1], _ARM)
            owner[g] = side
            contype[g], affinity[g] = _bit(side, part), _affinity(side, part)
        m.geom_contype[:] = contype
        m.geom_conaffinity[:] = affinity
        m.geom_margin[:] = cfg.safety.collision_warn
        m.geom_gap[:] = 0.0
        self.owner = owner
        self.names = names
        self._best = np.full(len(arms), np.inf)
        self._pairs = np.full((len(arms), 2), -1, dtype=np.int64)
        self._key: bytes | None = None  # the joints `_best` and `_pairs` are for

    def nearest(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per arm, for joints q (n_arms x 6): the smallest distance (m) to anything it must not
        touch (inf beyond the warn distance) and that pair's geoms (-1: none). Arrays the rule
        reuses: read them before the next call."""
        key = q.tobytes()
        if self._key == key:
            return self._best, self._pairs
        d = self.data
        for k, start in enumerate(self._qpos_start):
            d.qpos[start : start + 6] = q[k]
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_collision(self.model, d)
        n = d.ncon
        if n:
            nearest_pairs(d.contact.geom[:n], d.contact.dist[:n], self.owner, self._best, self._pairs)
        else:
            self._best[:] = np.inf
            self._pairs[:] = -1
        self._key = key
        return self._best, self._pairs

    def distances(self, q: np.ndarray) -> tuple[np.ndarray, list[tuple[int, int, float] | None]]:
        """Per arm, for joints q (n_arms x 6): the smallest distance (m) to anything it must not
        touch (inf beyond the warn distance), and that pair (geom, geom, distance)."""
        best, pairs = self.nearest(q)
        return best.copy(), [None if g1 < 0 else (int(g1), int(g2), float(dd))
                             for (g1, g2), dd in zip(pairs, best, strict=True)]

    def params(self, cfg, n_arms):
        return np.array([cfg.safety.collision_warn, cfg.safety.collision_stop, stopping_steps(cfg)])

    def message(self, level, value, limit, i0, i1, x):
        what = f"{self.names[i0]} and {self.names[i1]} {value * 1e3:.1f} mm apart"
        return what + f" (stop at {limit * 1e3:.0f} mm); arm held" if level == STOP else what
