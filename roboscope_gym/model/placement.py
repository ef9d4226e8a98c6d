"""Arm placement: the exact home configuration and the reachability map of each port.

The reach of a tool through an 8 mm port is a cone: the rim lets the 5 mm shaft tilt about 44
degrees from vertical, and the controller keeps it within `ControlConfig.max_tilt`. `reach_map`
samples the box workspace, keeps the points inside that cone and the insertion limits, and asks the
arm to put its tool tip there (tool through the port, zero roll) without changing configuration
(shoulder, elbow, wrist) and with a singularity margin.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from roboscope_gym.config import DEFAULT, RoboScopeConfig
from roboscope_gym.model.kinematics import ArmKinematics, singularity_factors, solve_pose, tool_axis_rotation

#: home: tip this far below the pivot along the shaft (m), shaft tilted this much from vertical (rad)
HOME_INSERTION = 0.06
HOME_TILT = math.radians(20.0)


def tool_flange_pose(cfg: RoboScopeConfig, port: np.ndarray, tip: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flange (R, p) that puts the tool tip at `tip` with the shaft through `port` (zero roll)."""
    axis = tip - port
    axis = axis / np.linalg.norm(axis)
    return tool_axis_rotation(axis), tip - cfg.tool.tip_offset * axis


def home_tip(cfg: RoboScopeConfig, arm: str) -> np.ndarray:
    """The home tip position: below the port, the shaft leaning toward the box centre."""
    port = cfg.box.port_position(cfg.mount(arm).port)
    inward = -math.copysign(1.0, port[0]) if port[0] != 0 else 0.0
    return port + HOME_INSERTION * np.array([inward * math.sin(HOME_TILT), 0.0, -math.cos(HOME_TILT)])


@functools.lru_cache(maxsize=8)
def _home(cfg: RoboScopeConfig, arm: str) -> tuple[float, ...]:
    kin = ArmKinematics(arm, cfg)
    seed = np.array(cfg.mount(arm).home)
    port = cfg.box.port_position(cfg.mount(arm).port)
    R, p = tool_flange_pose(cfg, port, home_tip(cfg, arm))
    q, err = solve_pose(kin, R, p, seed)
    if err > 1e-9 or np.abs(q - seed).max() > 0.05:
        raise RuntimeError(
            f"the {arm} arm's home seed {seed} no longer solves its port pose (residual {err:.2e}, "
            f"moved {np.abs(q - seed).max():.3f} rad): update ArmMount.home in config.py"
        )
    return tuple(float(v) for v in q)


def home_configuration(arm: str, cfg: RoboScopeConfig = DEFAULT) -> np.ndarray:
    """Home joint configuration (rad): tool exactly through its port."""
    return np.array(_home(cfg, arm))


@dataclass
class ReachMap:
    arm: str
    points: np.ndarray  # (n, 3) grid points of the workspace, world frame (m)
    in_cone: np.ndarray  # (n,) bool: reachable through the port by geometry
    reached: np.ndarray  # (n,) bool: the arm reaches it (without configuration change)

    @property
    def coverage(self) -> float:
        """Fraction of the port-accessible points that the arm reaches."""
        return float(self.reached[self.in_cone].mean())

    @property
    def cone_fraction(self) -> float:
        """Fraction of the box workspace grid inside the port's cone."""
        return float(self.in_cone.mean())


def reach_map(arm: str, cfg: RoboScopeConfig = DEFAULT, n: tuple[int, int, int] = (9, 7, 5), seed: int = 0) -> ReachMap:
    kin = ArmKinematics(arm, cfg)
    port = cfg.box.port_position(cfg.mount(arm).port)
    q_home = home_configuration(arm, cfg)
    signs = np.sign(singularity_factors(q_home))
    c = cfg.control
    lo = cfg.box.workspace_lo + 0.01
    hi = cfg.box.workspace_hi - 0.01
    hi[2] = port[2] - c.min_insertion - 0.01
    grid = np.stack(np.meshgrid(*(np.linspace(lo[k], hi[k], n[k]) for k in range(3)), indexing="ij"), -1).reshape(-1, 3)
    rng = np.random.default_rng(seed)
    in_cone = np.zeros(len(grid), bool)
    reached = np.zeros(len(grid), bool)
    for i, tip in enumerate(grid):
        v = tip - port
        depth = np.linalg.norm(v)
        tilt = math.acos(-v[2] / depth)
        if tilt > c.max_tilt or depth > c.max_insertion or depth < c.min_insertion:
            continue
        in_cone[i] = True
        R, p = tool_flange_pose(cfg, port, tip)
        for k in range(4):
            q0 = q_home if k == 0 else q_home + rng.normal(0.0, 0.3, 6)
            q, err = solve_pose(kin, R, p, q0, iters=100)
            f = singularity_factors(q)
            if err < 1e-8 and np.all(np.sign(f) == signs) and np.abs(f).min() > cfg.safety.singular_warn:
                reached[i] = True
                break
    return ReachMap(arm, grid, in_cone, reached)
