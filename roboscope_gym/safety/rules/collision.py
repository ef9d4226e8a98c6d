"""Collisions that must never happen: arm-arm, tool-tool, arm-tool, arms and tool housings against
the box and table. Checked with MuJoCo's own collision detection on a private copy of the twin
(the same geometry the simulation uses), with every geom's margin set to the warn distance so that
near misses report their distance. The shaft against the box is the RCM rule's business, and the
jaws may touch the box floor and task objects: those pairs are left out.
"""

from __future__ import annotations

import mujoco
import numpy as np

from roboscope_gym.config import RoboScopeConfig
from roboscope_gym.model.mjcf import scene_xml
from roboscope_gym.model.scene import ArmIndex
from roboscope_gym.safety.base import GuardContext, SafetyRule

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


class CollisionRule(SafetyRule):
    name = "collision"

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
        self._cache: tuple[bytes, np.ndarray, list] | None = None

    def distances(self, q: np.ndarray) -> tuple[np.ndarray, list[tuple[int, int, float] | None]]:
        """Per arm, for joints q (n_arms x 6): the smallest distance (m) to anything it must not
        touch (inf beyond the warn distance), and that pair (geom, geom, distance)."""
        key = q.tobytes()
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1], self._cache[2]
        d = self.data
        for k, start in enumerate(self._qpos_start):
            d.qpos[start : start + 6] = q[k]
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_collision(self.model, d)
        best = np.full(len(self.arms), np.inf)
        pair: list[tuple[int, int, float] | None] = [None] * len(self.arms)
        n = d.ncon
        if n:
            for (g1, g2), dd in zip(d.contact.geom[:n], d.contact.dist[:n]):
                for side in {int(self.owner[g1]), int(self.owner[g2])} - {-1}:
                    if dd < best[side]:
                        best[side], pair[side] = dd, (int(g1), int(g2), float(dd))
        self._cache = (key, best, pair)
        return best, pair

    def check(self, ctx: GuardContext) -> None:
        s = ctx.cfg.safety
        _best, pair = self.distances(ctx.q_cmd)
        for k, a in enumerate(ctx.arms):
            if pair[k] is None:
                continue
            g1, g2, dd = pair[k]
            what = f"{self.names[g1]} and {self.names[g2]} {dd * 1e3:.1f} mm apart"
            if dd < s.collision_stop and ctx.worse(self.name, a.name, dd, larger_is_worse=False):
                ctx.report(self.name, a.name, "stop", dd, s.collision_stop, what + f" (stop at {s.collision_stop * 1e3:.0f} mm); arm held")
            else:
                ctx.report(self.name, a.name, "warn", dd, s.collision_warn, what)

    def accept(self, ctx: GuardContext) -> None:
        best, _ = self.distances(ctx.q_cmd)
        for k, a in enumerate(ctx.arms):
            ctx.previous[(self.name, a.name)] = float(best[k])
