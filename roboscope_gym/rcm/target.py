"""Tool targets: the shared command integrated into a tip position, a roll angle and a jaw opening.

Both controllers take their targets from here, so a command means the same thing whichever
controller runs. The tip target is kept inside what the port allows (linear reachability): the box
workspace less a margin, the tilt cone of the port, and the insertion range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from roboscope_gym.config import DEFAULT, RoboScopeConfig
from roboscope_gym.rcm.action import GRASP, IN_OUT, ROLL, UP_DOWN, tip_basis

#: jaw servo target at opening 0: a little past closed, so a closed grasp presses (rad)
JAW_SQUEEZE = -0.15


@dataclass
class ToolTarget:
    """Targets of one tool (world frame): tip (m), roll about the shaft (rad), jaw opening [0, 1]."""

    port: np.ndarray
    cfg: RoboScopeConfig = DEFAULT
    tip: np.ndarray = field(default_factory=lambda: np.zeros(3))
    roll: float = 0.0
    opening: float = 0.0
    clipped: list[str] = field(default_factory=list)

    def reset(self, tip: np.ndarray, roll: float, opening: float = 0.0) -> None:
        self.tip = np.array(tip, dtype=float)
        self.roll = float(roll)
        self.opening = float(opening)

    @property
    def axis(self) -> np.ndarray:
        v = self.tip - self.port
        return v / np.linalg.norm(v)

    def apply(self, cmd: np.ndarray, speed: float, dt: float) -> None:
        """Advance the targets by one period `dt` (s) of the 5-number command `cmd`."""
        s = self.cfg.command
        v = tip_basis(self.axis) @ cmd[IN_OUT : UP_DOWN + 1] * (s.linear * speed)
        self.tip = self.constrain(self.tip + v * dt)
        self.roll += float(cmd[ROLL]) * s.roll * speed * dt
        self.opening = min(1.0, max(0.0, self.opening - float(cmd[GRASP]) * dt / self.cfg.tool.jaw_close_time))

    def constrain(self, tip: np.ndarray) -> np.ndarray:
        """Nearest tip position (m) inside the box workspace less its margin, the port's tilt cone and
        the insertion range. Notes what it changed in `self.clipped` (cleared by the caller)."""
        c, b = self.cfg.control, self.cfg.box
        lo = b.workspace_lo + c.workspace_margin
        hi = b.workspace_hi - c.workspace_margin
        out = np.array(tip, dtype=float)
        for _ in range(2):  # the two projections commute closely enough in two passes
            inside = np.clip(out, lo, hi)
            if not np.array_equal(inside, out):
                self.clipped.append("workspace")
                out = inside
            v = out - self.port
            depth = float(np.linalg.norm(v))
            horiz = math.hypot(v[0], v[1])
            down = -v[2]
            max_h = down * math.tan(c.max_tilt)
            if down <= 0 or horiz > max_h + 1e-12:
                self.clipped.append("tilt")
                # project onto the cone surface, keeping the azimuth
                az = np.array([v[0], v[1]]) / horiz if horiz > 1e-12 else np.zeros(2)
                ct, st = math.cos(c.max_tilt), math.sin(c.max_tilt)
                along = max(horiz * st + down * ct, c.min_insertion)
                v = along * np.array([az[0] * st, az[1] * st, -ct])
                depth = along
            if depth < c.min_insertion or depth > c.max_insertion:
                self.clipped.append("insertion")
                v = v * (min(max(depth, c.min_insertion), c.max_insertion) / depth)
            out = self.port + v
        return out

    def jaw_ctrl(self) -> float:
        """Jaw servo target (rad per jaw) for the current opening."""
        return JAW_SQUEEZE + (self.cfg.tool.jaw_open - JAW_SQUEEZE) * self.opening
