"""What every safety rule shares: the events it reports and the context it reads.

A rule answers one question about a proposed joint command for both arms ("does it keep X?") and
says why in a `SafetyEvent`: which rule, which arm, how far (value against limit, SI units), and
what happened: ``warn`` (reported, passed), ``clip`` (the command was changed to comply), ``stop``
(the command was refused: the arm holds its last safe command). Rules refuse only a command that
breaks their limit *and* makes things worse than the last accepted command, so an arm that ends up
past a limit can always move back.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import ClassVar, Literal

import numpy as np
from numba import njit

from roboscope_gym import kernels
from roboscope_gym.config import UR3_DH, RoboScopeConfig
from roboscope_gym.model.kinematics import ArmKinematics

Level = Literal["warn", "clip", "stop"]
_DH = (UR3_DH.a[1], UR3_DH.a[2], UR3_DH.d[4])


#: the rule name of the teleoperation loop's watchdog stops (stale input), which no guard rule reports
WATCHDOG_RULE = "watchdog"
#: level codes, in order of severity (0 is "no event"), as the recorder stores them
LEVELS: tuple[Level, ...] = ("warn", "clip", "stop")
LEVEL_CODE: dict[str, int] = {lv: k + 1 for k, lv in enumerate(LEVELS)}


@dataclass(frozen=True)
class SafetyEvent:
    """One warning, clip or stop: which rule, which tool ("left", "right" or "both"), what happened
    (`level`), how far (`value` against `limit`, SI units), why (`message`), and the control tick
    since the episode's reset it happened at (-1: not from a control tick)."""

    rule: str
    arm: str
    level: Level
    value: float
    limit: float
    message: str
    tick: int = -1

    def __str__(self) -> str:
        return f"[{self.level}] {self.rule} ({self.arm}): {self.message}"

    def to_dict(self) -> dict:
        """Plain JSON-ready fields."""
        return {"rule": self.rule, "arm": self.arm, "level": self.level, "value": self.value, "limit": self.limit,
                "message": self.message, "tick": self.tick}


class ArmCheck:
    """What the rules judge one arm's command by, from `evaluate` (world frame, m, rad): the flange
    pose (R, p) and the metrics row `row` (`kernels.M_*`), which the guard shares with its
    compiled rules (a view of the guard's metrics array); `tip`, `rcm_error`, `outside`,
    `factors` and `tilt` read it."""

    def __init__(self, name: str, kin: ArmKinematics, port: np.ndarray, row: np.ndarray | None = None):
        self.name, self.kin, self.port = name, kin, np.asarray(port, float)
        self.row = np.zeros(kernels.M_SIZE) if row is None else row
        self.R: np.ndarray | None = None
        self.p: np.ndarray | None = None
        self._box: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # (lo, hi, geometry row)

    def geometry(self, box_lo: np.ndarray, box_hi: np.ndarray) -> np.ndarray:
        """The row `kernels.guard_metrics` reads (port, tip offset, workspace box, DH lengths)."""
        return np.r_[self.port, self.kin.tip_offset, box_lo, box_hi, _DH].reshape(1, kernels.G_SIZE)

    def evaluate(self, q: np.ndarray, box_lo: np.ndarray, box_hi: np.ndarray) -> None:
        self.R, self.p = self.kin.flange(q)
        box = self._box
        if box is None or box[0] is not box_lo or box[1] is not box_hi:
            box = self._box = (box_lo, box_hi, self.geometry(box_lo, box_hi))
        kernels.guard_metrics(self.R, self.p, np.asarray(q, float).reshape(1, 6), box[2], self.row.reshape(1, -1), 0)

    @property
    def tip(self) -> np.ndarray:
        return self.row[kernels.M_TIP : kernels.M_TIP + 3].copy()

    @property
    def rcm_error(self) -> float:
        return float(self.row[kernels.M_RCM])

    @property
    def outside(self) -> float:
        """How far the tip is outside the box workspace (m; <= 0: inside)."""
        return float(self.row[kernels.M_OUT])

    @property
    def factors(self) -> tuple[float, float, float]:
        """The UR singularity factors (shoulder, elbow, wrist)."""
        f = self.row
        return float(f[kernels.M_F]), float(f[kernels.M_F + 1]), float(f[kernels.M_F + 2])

    @property
    def tilt(self) -> float:
        """The shaft's tilt from straight down (rad)."""
        return float(self.row[kernels.M_TILT])


@dataclass
class GuardContext:
    names: tuple[str, ...]
    q_prev: np.ndarray  # (n_arms, 6) last accepted command (rad)
    q_cmd: np.ndarray  # (n_arms, 6) proposed command; clip rules change it in place (rad)
    dt: float
    cfg: RoboScopeConfig
    arms: list[ArmCheck]
    #: values of the last accepted command, per rule and arm, for the "no worse" test
    previous: dict[tuple[str, str], float]
    events: list[SafetyEvent] = field(default_factory=list)
    held: set[str] = field(default_factory=set)
    clipped: set[str] = field(default_factory=set)  # arms whose command a clip rule changed
    tick: int = -1  # the control tick being judged (stamped on every event)

    def report(self, rule: str, arm: str, level: Level, value: float, limit: float, message: str) -> None:
        self.events.append(SafetyEvent(rule, arm, level, float(value), float(limit), message, self.tick))
        if level == "clip":
            self.clipped.add(arm)
        elif level == "stop":
            if arm == "both":
                self.held.update(self.names)
            else:
                self.held.add(arm)

    def worse(self, rule: str, arm: str, value: float, larger_is_worse: bool = True) -> bool:
        """True unless `value` improves on (or equals) the last accepted command's value."""
        prev = self.previous.get((rule, arm))
        if prev is None:
            return True
        return value > prev if larger_is_worse else value < prev


class SafetyRule(ABC):
    """One question about a proposed command. `check` reports events and may clip `ctx.q_cmd`."""

    name: ClassVar[str]
    #: clip rules run before the arms' kinematics are evaluated; check rules after
    clips: ClassVar[bool] = False

    @abstractmethod
    def check(self, ctx: GuardContext) -> None: ...

    def accept(self, ctx: GuardContext) -> None:  # noqa: B027 - a rule that remembers nothing leaves it
        """Remember the values of the command that was finally sent (for the "no worse" test)."""

    def reset(self) -> None:  # noqa: B027 - a rule that remembers nothing leaves it
        """Forget what was remembered of earlier commands."""


# --- compiled rules ---------------------------------------------------------------------------

#: the kernel codes of the compiled rules (`CompiledRule.code`), dispatched by `safety.program`
(CODE_FINITE, CODE_JOINT_SPEED, CODE_JOINT_LIMIT, CODE_RCM, CODE_REACH, CODE_TILT, CODE_SINGULARITY,
 CODE_CONFIGURATION, CODE_COLLISION) = range(1, 10)
#: level codes of a compiled decision (0: no event), as `LEVEL_CODE`
NONE, WARN, CLIP, STOP = 0, 1, 2, 3
# the columns of one compiled event row: rule slot, arm, level, value, limit, two detail
# integers and a detail number (what the rule's `message` needs)
E_SLOT, E_ARM, E_LEVEL, E_VALUE, E_LIMIT, E_I0, E_I1, E_X = range(8)
E_SIZE = 8
# per-arm flags the compiled passes set
F_CLIPPED, F_HELD = 1, 2


@njit(cache=True)
def worse(value, prev, has, larger_is_worse):
    """True unless `value` improves on (or equals) the last accepted command's value `prev`
    (`has`: there is one); `GuardContext.worse` for compiled rules."""
    if not has:
        return True
    return value > prev if larger_is_worse else value < prev


class CompiledRule(SafetyRule):
    """A default rule whose decision is compiled (numba): its file holds the kernel the guard's
    compiled pass (`safety.program`) calls, its `code`, the numbers it needs (`params`) and how its
    events read (`message`). It runs only inside `SafetyGuard` (its state lives in the guard's
    arrays, not in `GuardContext.previous`), in the rules' order among any Python rules."""

    code: ClassVar[int]
    #: what it remembers of the accepted command: the kernel's accepted value (False: nothing)
    remembers: ClassVar[bool] = False

    def params(self, cfg: RoboScopeConfig, n_arms: int) -> np.ndarray:
        """The limits and other numbers its kernel reads (float64 vector)."""
        return np.zeros(0)

    @abstractmethod
    def message(self, level: int, value: float, limit: float, i0: int, i1: int, x: float) -> str:
        """The text of one event, from the kernel's decision (level code, value, limit, details)."""

    def check(self, ctx: GuardContext) -> None:
        raise TypeError(f"the {self.name!r} rule is compiled: it runs inside SafetyGuard, not on a GuardContext")


def stopping_steps(cfg) -> float:
    """How far a joint moving at one command step per tick travels before it is at rest once held,
    in command steps: the braking ramp's (n - 1) / 2 steps over n = stop_time / dt ticks
    (`rcm.system.RCMSystem._brake`) and the servo's lag behind its command, one time constant
    (1 / (2 pi bandwidth)) of velocity."""
    dt = cfg.control.dt
    n = max(1, round(cfg.control.stop_time / dt))
    return (n - 1) / 2 + 1.0 / (2 * np.pi * cfg.servo.bandwidth_hz * dt)
