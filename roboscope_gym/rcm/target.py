"""Tool targets: the shared command integrated into a tip position, a roll angle and a jaw opening.

Both controllers take their targets from here, so a command means the same thing whichever
controller runs. The tip target is kept inside what the port allows (linear reachability): the box
workspace less a margin (the jaws' reach from the walls, a clearance from the floor), the tilt
cone of the port, and the insertion range. The roll target keeps wrist 3 inside its joint range
(`limit_roll`, from the system that knows the joints).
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
    #: while the tool presses on something at the force limit: the unit direction (world) the tip
    #: target may not advance along past `block_at` (m), the measured tip when the block began
    block_dir: np.ndarray | None = None
    block_at: np.ndarray | None = None

    def __post_init__(self) -> None:
        c = self.cfg.control
        self.port = np.asarray(self.port, dtype=float)
        lo, hi = workspace_limits(self.cfg)
        self._limits = (lo, hi, 0.0, c.max_tilt, c.min_insertion, c.max_insertion)
        self._slow = (lo[2] + c.floor_approach_zone, c.floor_approach_speed)

    def reset(self, tip: np.ndarray, roll: float, opening: float = 0.0) -> None:
        """Targets at rest at the given tip (m), roll (rad) and jaw opening [0, 1]."""
        self.tip = np.array(tip, dtype=float)
        self.velocity = np.zeros(3)
        self.roll = float(roll)
        self.roll_rate = 0.0
        self.opening = float(opening)
        self.block_dir = self.block_at = None

    def block(self, block: tuple[np.ndarray, np.ndarray] | None) -> None:
        """Stop motion into a contact: from now on the tip target goes no further along the unit
        direction of `block` = (direction, anchor) (world) than the anchor (m), until `block(None)`.
        Applies at once (`keep_out`)."""
        if block is None:
            self.block_dir = self.block_at = None
            return
        self.block_dir = np.asarray(block[0], dtype=float)
        self.block_at = np.asarray(block[1], dtype=float)
        self.keep_out()

    def keep_out(self) -> None:
        """Take back any part of the tip target (and its rate) that goes into a blocked contact."""
        d = self.block_dir
        if d is None:
            return
        excess = float((self.tip - self.block_at) @ d)
        if excess > 0.0:
            self.tip = self.tip - excess * d
        v = float(self.velocity @ d)
        if v > 0.0:
            self.velocity = self.velocity - v * d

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
                s.linear_accel * dt, dt, *self._slow, *self._limits
            )
            self._note(flags)
        want = float(cmd[ROLL]) * s.roll * speed
        if self.block_dir is not None:  # pressing at the force limit: rolling could sweep the jaws in
            want, self.roll_rate = 0.0, 0.0
        if want or self.roll_rate:
            dw = s.roll_accel * dt
            self.roll_rate += min(dw, max(-dw, want - self.roll_rate))
            self.roll += self.roll_rate * dt
        self.keep_out()
        if cmd[GRASP]:
            self.opening = min(1.0, max(0.0, self.opening - float(cmd[GRASP]) * dt / self.cfg.tool.jaw_close_time))

    def seek(self, tip: np.ndarray, roll: float, opening: float, speed: float, dt: float) -> None:
        """Advance the targets by one period `dt` (s) toward a goal: a tip (world, m), a roll (rad,
        the unwrapped scale of `roll`) and a jaw opening in [0, 1] (the absolute and delta action
        modes). The goal tip is first kept inside the port's limits (`constrain`); the step is then
        limited to what a full rate command moves in one period at this `speed` setting, per
        direction of the tip basis (along the shaft `CommandScale.linear` x speed; across it that,
        or the pivot rate times the depth, whichever is less; roll `CommandScale.roll` x speed; the
        jaws `tool.jaw_close_time` for a full stroke), the floor approach's slow descent applies,
        and a force block (`keep_out`) too. Not applied: the rate mode's accelerations (the step
        starts at its speed at once; the controllers and the guard judge the joints as always)."""
        s = self.cfg.command
        goal = self.constrain(tip)
        depth = float(np.linalg.norm(self.tip - self.port))
        B = kernels.tip_basis((self.tip - self.port) / depth)
        v_max = s.linear * speed
        v_lat = min(v_max, s.pivot_rate * speed * depth)
        step = B.T @ (goal - self.tip)  # (in, right, up) in the tip basis
        lim = np.array([v_max, v_lat, v_lat]) * dt
        step = np.clip(step, -lim, lim)
        move = B @ step
        fastest = (max(self.tip[2] - self._slow[0], 0.0) / dt + self._slow[1]) * dt  # descent allowed (m)
        if move[2] < -fastest:
            move[2] = -fastest
        new = self.constrain(self.tip + move)
        self.velocity = (new - self.tip) / dt
        self.tip = new
        if self.block_dir is not None:  # pressing at the force limit: rolling could sweep the jaws in
            self.roll_rate = 0.0
        else:
            dr = s.roll * speed * dt
            turn = min(dr, max(-dr, float(roll) - self.roll))
            self.roll += turn
            self.roll_rate = turn / dt
        self.keep_out()
        dj = dt / self.cfg.tool.jaw_close_time
        want = min(1.0, max(0.0, float(opening)))
        self.opening = min(1.0, max(0.0, self.opening + min(dj, max(-dj, want - self.opening))))

    def limit_roll(self, lo: float, hi: float) -> None:
        """Keep the roll target in [lo, hi] (rad, the same unwrapped scale as `roll`), stopping its
        rate at the end it hit (the system maps wrist 3's joint range to this interval)."""
        if self.roll > hi:
            self.roll, self.roll_rate = hi, min(self.roll_rate, 0.0)
            self.clipped.append("roll")
        elif self.roll < lo:
            self.roll, self.roll_rate = lo, max(self.roll_rate, 0.0)
            self.clipped.append("roll")

    def constrain(self, tip: np.ndarray) -> np.ndarray:
        """Nearest tip position (m) inside the box workspace less its margin, the port's tilt cone and
        the insertion range. Notes what it changed in `self.clipped` (cleared by the caller)."""
        out, flags = kernels.constrain_tip(np.asarray(tip, dtype=float), self.port, *self._limits)
        self._note(flags)
        return out

    def _note(self, flags: int) -> None:
        if flags:
            for bit, what in ((kernels.CLIP_WORKSPACE, "workspace"), (kernels.CLIP_TILT, "tilt"),
                              (kernels.CLIP_INSERTION, "insertion")):
                if flags & bit:
                    self.clipped.append(what)

    def jaw_ctrl(self) -> float:
        """Jaw servo target (rad per jaw) for the current opening."""
        return JAW_SQUEEZE + (self.cfg.tool.jaw_open - JAW_SQUEEZE) * self.opening


def workspace_limits(cfg: RoboScopeConfig) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) corners (world, m) of the box the tip target stays in: the box workspace less the
    clearance `control.workspace_margin`, and less the jaws' reach (`tool.jaw_reach`) from the
    walls, so no part of the jaws, open or closed, touches a wall; the floor keeps only the
    clearance (the jaws may rest on it; the measured force rule limits how hard)."""
    b, m, reach = cfg.box, cfg.control.workspace_margin, cfg.tool.jaw_reach
    lo = b.workspace_lo + np.array([m + reach, m + reach, m])
    hi = b.workspace_hi - np.array([m + reach, m + reach, m])
    return lo, hi
