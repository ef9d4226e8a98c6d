"""The guard on the measured state: what the robot did, not only what it was told.

The command guard (`safety.guard`) judges each joint command before it is sent; it cannot see a
tool pressed into the box floor, a shaft levered out of its port by a jaw caught on a wall, or an
arm that stopped following. These rules judge what the backend measured one control period later,
the same on the simulation and on the real UR3s (a `BackendState`: the actual joints and the
external force on each tool, as a wrist force sensor or UR's TCP force estimate gives it):

- ``rcm_measured``: the measured shaft's distance from its port (forward kinematics of the actual
  joints), warn then stop;
- ``following``: the largest joint following error (command sent minus actual joint), warn then
  stop: an arm that cannot follow is blocked by something;
- ``joint_limit_measured``: an actual joint past its position limit (stop);
- ``tool_force``: the external force on the tool (tool–tissue contact), warn; at the limit motion
  into the contact is stopped (``clip``: the tip target may not go further along the force's
  direction than where the tip is); far past it (an impact the block could not prevent), stop.

A ``stop`` here is a measured violation: the system halts both tools where they are measured, and an
environment ends the episode (truncated, with the reason in ``info["safety_stop"]``) or, as an
option, penalizes it. Thresholds are `SafetyConfig`'s ``rcm_measured_*``, ``following_*`` and
``force_*``, with their sources in docs/safety.md.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from roboscope_gym.config import JOINT_NAMES, RoboScopeConfig
from roboscope_gym.model.kinematics import ArmKinematics
from roboscope_gym.safety.base import ArmCheck, Level, SafetyEvent


@dataclass
class MeasuredContext:
    """What the measured rules judge: the actual joints (`arms` evaluated at them), the command the
    backend was following, the external force on each tool, and what the rules decided."""

    names: tuple[str, ...]
    cfg: RoboScopeConfig
    q: np.ndarray  # (n_arms, 6) measured joints (rad)
    q_cmd: np.ndarray  # (n_arms, 6) the command being followed (rad)
    force: np.ndarray  # (n_arms, 3) external force on each tool (N, world)
    arms: list[ArmCheck]  # evaluated at the measured joints
    tick: int = -1
    events: list[SafetyEvent] = field(default_factory=list)
    stopped: set[str] = field(default_factory=set)
    #: per arm: (unit direction, anchor point): the tool may not move further along the direction
    #: than the anchor (into a contact; world, m)
    blocked: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)

    def report(self, rule: str, arm: str, level: Level, value: float, limit: float, message: str) -> None:
        self.events.append(SafetyEvent(rule, arm, level, float(value), float(limit), message, self.tick))
        if level == "stop":
            self.stopped.add(arm)


class MeasuredRule(ABC):
    """One question about the measured state; `check` reports events (and may block a direction)."""

    name: ClassVar[str]

    @abstractmethod
    def check(self, ctx: MeasuredContext) -> None: ...

    def reset(self) -> None:
        """Forget what was remembered of earlier ticks."""


class MeasuredRCMRule(MeasuredRule):
    """The actual shaft stays on its pivot."""

    name = "rcm_measured"

    def check(self, ctx: MeasuredContext) -> None:
        s = ctx.cfg.safety
        for a in ctx.arms:
            err = a.rcm_error
            if err > s.rcm_measured_stop:
                ctx.report(self.name, a.name, "stop", err, s.rcm_measured_stop,
                           f"measured shaft {err * 1e3:.2f} mm off its port (stop at {s.rcm_measured_stop * 1e3:.2f} mm); tools stopped")
            elif err > s.rcm_measured_warn:
                ctx.report(self.name, a.name, "warn", err, s.rcm_measured_warn,
                           f"measured shaft {err * 1e3:.2f} mm off its port (warn at {s.rcm_measured_warn * 1e3:.2f} mm)")


class FollowingRule(MeasuredRule):
    """Every joint follows its command: a large following error means the arm is blocked."""

    name = "following"

    def check(self, ctx: MeasuredContext) -> None:
        s = ctx.cfg.safety
        err = np.abs(ctx.q_cmd - ctx.q)
        worst = err.max(axis=1)
        if worst.max() <= s.following_warn:  # fast path; a NaN state is the env's instability check's
            return
        for i, name in enumerate(ctx.names):
            e = float(worst[i])
            if not e > s.following_warn:
                continue
            k = int(np.argmax(err[i]))
            if e > s.following_stop or not np.isfinite(e):
                ctx.report(self.name, name, "stop", e, s.following_stop,
                           f"{JOINT_NAMES[k]} {e:.3f} rad behind its command (stop at {s.following_stop:.3f}); tools stopped")
            else:
                ctx.report(self.name, name, "warn", e, s.following_warn,
                           f"{JOINT_NAMES[k]} {e:.3f} rad behind its command (warn at {s.following_warn:.3f})")


class MeasuredJointLimitRule(MeasuredRule):
    """No actual joint past its position limit."""

    name = "joint_limit_measured"

    def __init__(self, lower: np.ndarray, upper: np.ndarray):
        self.lower, self.upper = lower, upper  # (n_arms, 6) rad

    def check(self, ctx: MeasuredContext) -> None:
        over = np.maximum(self.lower - ctx.q, ctx.q - self.upper)
        if over.max() <= 0.0:
            return
        for i, name in enumerate(ctx.names):
            k = int(np.argmax(over[i]))
            if over[i, k] > 0.0:
                limit = self.upper[i, k] if ctx.q[i, k] > 0 else self.lower[i, k]
                ctx.report(self.name, name, "stop", ctx.q[i, k], limit,
                           f"{JOINT_NAMES[k]} measured {over[i, k] * 1e3:.1f} mrad past its limit; tools stopped")


class ToolForceRule(MeasuredRule):
    """The external force on each tool: warn, then no motion into the contact, then stop.

    At the limit the rule blocks the direction the tool pushes in (opposite to the force it feels)
    at the measured tip: the tip target may go anywhere but further that way. The block holds until
    the force is back under the warn level *and* the tool has backed off `RELEASE` from where the
    block began (a tool held against the floor stays blocked, however lightly it then presses)."""

    name = "tool_force"
    #: m the tool must back off (against the blocked direction) before the block is released
    RELEASE = 0.0005

    def __init__(self) -> None:
        self._holding: dict[str, tuple[np.ndarray, np.ndarray]] = {}  # arm -> (direction, anchor)

    def reset(self) -> None:
        self._holding.clear()

    def check(self, ctx: MeasuredContext) -> None:
        s = ctx.cfg.safety
        mags = np.sqrt((ctx.force * ctx.force).sum(axis=1))
        if not self._holding and not mags.max() >= s.force_warn:
            return
        for i, (name, a) in enumerate(zip(ctx.names, ctx.arms)):
            f = float(mags[i])
            held = self._holding.get(name)
            if f >= s.force_limit:
                into = -ctx.force[i] / f  # the tool pushes opposite to the force it feels
                held = (into, held[1] if held is not None else a.tip.copy())
                self._holding[name] = held
            elif held is not None and f < s.force_warn and float((a.tip - held[1]) @ held[0]) < -self.RELEASE:
                del self._holding[name]
                held = None
            if held is not None:
                ctx.blocked[name] = held
            if f > s.force_stop:
                ctx.report(self.name, name, "stop", f, s.force_stop,
                           f"{f:.1f} N on the tool (stop at {s.force_stop:.0f} N); tools stopped")
            elif f >= s.force_limit:
                ctx.report(self.name, name, "clip", f, s.force_limit,
                           f"{f:.1f} N on the tool (limit {s.force_limit:.0f} N): no further motion into the contact")
            elif f >= s.force_warn:
                ctx.report(self.name, name, "warn", f, s.force_warn, f"{f:.1f} N on the tool (warn at {s.force_warn:.0f} N)")


def default_measured_rules(kinematics: list[ArmKinematics]) -> list[MeasuredRule]:
    return [
        MeasuredRCMRule(),
        FollowingRule(),
        MeasuredJointLimitRule(np.array([k.lower for k in kinematics]), np.array([k.upper for k in kinematics])),
        ToolForceRule(),
    ]


@dataclass
class MeasuredResult:
    events: list[SafetyEvent]
    stopped: np.ndarray  # (n_arms,) bool: a rule stopped this arm
    blocked: list[tuple[np.ndarray, np.ndarray] | None]  # per arm: (direction, anchor) of a block
    tips: np.ndarray  # (n_arms, 3) measured tip positions (world, m)


class MeasuredGuard:
    """Runs the measured rules on each `BackendState` (see the module docstring)."""

    def __init__(self, kinematics: list[ArmKinematics], ports: list[np.ndarray], cfg: RoboScopeConfig,
                 rules: list[MeasuredRule] | None = None):
        self.cfg = cfg
        self.names = tuple(k.arm for k in kinematics)
        self.arms = [ArmCheck(k.arm, k, np.asarray(p, float)) for k, p in zip(kinematics, ports)]
        self.rules = default_measured_rules(kinematics) if rules is None else list(rules)
        self.box_lo, self.box_hi = cfg.box.workspace_lo, cfg.box.workspace_hi

    def reset(self) -> None:
        for r in self.rules:
            r.reset()

    def check(self, q: np.ndarray, q_cmd: np.ndarray, force: np.ndarray, tick: int = -1) -> MeasuredResult:
        """Judge the measured joints `q` (n_arms x 6, rad) against the command they follow `q_cmd`,
        with the external force on each tool `force` (n_arms x 3, N)."""
        for i, a in enumerate(self.arms):
            a.evaluate(q[i], self.box_lo, self.box_hi)
        ctx = MeasuredContext(self.names, self.cfg, q, q_cmd, force, self.arms, tick)
        for rule in self.rules:
            rule.check(ctx)
        return MeasuredResult(
            events=ctx.events,
            stopped=np.array([n in ctx.stopped for n in self.names]),
            blocked=[ctx.blocked.get(n) for n in self.names],
            tips=np.array([a.tip for a in self.arms]),
        )
