"""Tool targets: the shared command integrated into a tip position, a roll angle and a jaw opening.

Both controllers take their targets from here, so a command means the same thing whichever
controller runs. The tip target is kept inside what the port allows (linear reachability): the box
workspace less a margin, the tilt cone of the port, and the insertion range.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from roboscope_gym import kernels
from roboscope_gym.config import DEFAULT, RoboScopeConfig
from roboscope_gym.rcm.action import GRASP, IN_OUT, LEFT_RIGHT, ROLL, UP_DOWN

#: jaw servo target at opening 0: a little past closed, so a closed grasp presses (rad)
JAW_SQUEEZE = -0.15


@dataclass
class ToolTarget:
    """Targets of one tool (world frame): tip (m), roll about the shaft (rad), jaw opening [0, 1]."""

    port: np.ndarray
    cfg: RoboScopeConfig = DEFAULT
    tip: np.ndarray = field(default_factory=lambda: np.zeros(3))
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))  # tip target rate (m/s)
    roll: float = 0.0
    roll_rate: float = 0.0  # rad/s
    opening: float = 0.0
    clipped: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        c, b = self.cfg.control, self.cfg.box
        self.port = np.asarray(self.port, dtype=float)
        self._limits = (b.workspace_lo, b.workspace_hi, c.workspace_margin, c.max_tilt, c.min_insertion, c.max_insertion)

    def reset(self, tip: np.ndarray, roll: float, opening: float = 0.0) -> None:
        """Targets at rest at the given tip (m), roll (rad) and jaw opening [0, 1]."""
        self.tip = np.array(tip, dtype=float)
        self.velocity = np.zeros(3)
        self.roll = float(roll)
        self.roll_rate = 0.0
        self.opening = float(opening)

    @property
    def axis(self) -> np.ndarray:
        v = self.tip - self.port
        return v / np.linalg.norm(v)

    def apply(self, cmd: np.ndarray, speed: float, dt: float) -> None:
        """Advance the targets by one period `dt` (s) of the 5-number command `cmd`; linear and roll
        rates ramp toward the commanded ones within `CommandScale`'s accelerations."""
        s = self.cfg.command
        if cmd[IN_OUT] or cmd[LEFT_RIGHT] or cmd[UP_DOWN] or self.velocity.any():
            self.tip, self.velocity, flags = kernels.advance_tip(
                self.tip, self.velocity, self.port, cmd[:3], s.linear * speed, s.pivot_rate * speed,
                s.linear_accel * dt, dt, *self._limits
            )
            self._note(flags)
        want = float(cmd[ROLL]) * s.roll * speed
        if want or self.roll_rate:
            dw = s.roll_accel * dt
            self.roll_rate += min(dw, max(-dw, want - self.roll_rate))
            self.roll += self.roll_rate * dt
        if cmd[GRASP]:
            self.opening = min(1.0, max(0.0, self.opening - float(cmd[GRASP]) * dt / self.cfg.tool.jaw_close_time))

    def constrain(self, tip: np.ndarray) -> np.ndarray:
        """Nearest tip position (m) inside the box workspace less its margin, the port's tilt cone and
        the insertion range. Notes what it changed in `self.clipped` (cleared by the caller)."""
        out, flags = kernels.constrain_tip(np.asarray(tip, dtype=float), self.port, *self._limits)
        self._note(flags)
        return out

    def _note(self, flags: int) -> None:
        if flags:
            for bit, what in ((kernels.CLIP_WORKSPACE, "workspace"), (kernels.CLIP_TILT, "tilt"), (kernels.CLIP_INSERTION, "insertion")):
                if flags & bit:
                    self.clipped.append(what)

    def jaw_ctrl(self) -> float:
        """Jaw servo target (rad per jaw) for the current opening."""
        return JAW_SQUEEZE + (self.cfg.tool.jaw_open - JAW_SQUEEZE) * self.opening
