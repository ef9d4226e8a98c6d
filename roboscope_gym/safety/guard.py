"""The safety guard: runs every rule on each proposed joint command for both arms.

Clip rules (finite values, joint speed) run first and may change the command; then each arm's
kinematics are evaluated once and the check rules (joint limits, RCM, reach, singularity,
configuration, collisions) decide. An arm any rule stops is held at its last accepted command.
Every warning, clip and stop is returned as a `SafetyEvent`: nothing passes silently.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from roboscope_gym.config import DEFAULT, RoboScopeConfig
from roboscope_gym.model.kinematics import ArmKinematics
from roboscope_gym.safety.base import ArmCheck, GuardContext, SafetyEvent, SafetyRule
from roboscope_gym.safety.rules import (
    CollisionRule,
    ConfigurationRule,
    FiniteRule,
    JointLimitRule,
    JointSpeedRule,
    RCMRule,
    ReachRule,
    SingularityRule,
    TiltRule,
)


@dataclass
class GuardResult:
    q_cmd: np.ndarray  # (n_arms, 6) the command to send (rad)
    held: np.ndarray  # (n_arms,) bool: arm refused and held at its last command
    clipped: np.ndarray  # (n_arms,) bool: a clip rule changed the arm's command
    rcm_error: np.ndarray  # (n_arms,) RCM error of the command sent (m)
    events: list[SafetyEvent]


def default_rules(kinematics: list[ArmKinematics], cfg: RoboScopeConfig, collisions: bool = True) -> list[SafetyRule]:
    rules: list[SafetyRule] = [
        FiniteRule(),
        JointSpeedRule(),
        JointLimitRule(np.array([k.lower for k in kinematics]), np.array([k.upper for k in kinematics])),
        RCMRule(),
        ReachRule(),
        TiltRule(),
        SingularityRule(),
        ConfigurationRule(),
    ]
    if collisions:
        rules.append(CollisionRule(cfg, tuple(k.arm for k in kinematics)))
    return rules


class SafetyGuard:
    def __init__(
        self,
        kinematics: list[ArmKinematics],
        ports: list[np.ndarray],
        cfg: RoboScopeConfig = DEFAULT,
        rules: list[SafetyRule] | None = None,
        collisions: bool = True,
    ):
        self.cfg = cfg
        self.names = tuple(k.arm for k in kinematics)
        self.arms = [ArmCheck(k.arm, k, np.asarray(p, float)) for k, p in zip(kinematics, ports)]
        self.rules = default_rules(kinematics, cfg, collisions) if rules is None else list(rules)
        for r in self.rules:
            if not isinstance(r, SafetyRule):
                raise TypeError(f"a safety rule must be a SafetyRule (see roboscope_gym.safety.base); got {r!r}")
        names = [r.name for r in self.rules]
        if len(set(names)) != len(names):
            raise ValueError(f"safety rules must have distinct names (their events are told apart by name); got {names}")
        self._clip_rules = [r for r in self.rules if r.clips]
        self._check_rules = [r for r in self.rules if not r.clips]
        self.previous: dict[tuple[str, str], float] = {}
        self.box_lo, self.box_hi = cfg.box.workspace_lo, cfg.box.workspace_hi

    def reset(self, q: np.ndarray) -> None:
        """Start monitoring from the joints `q` (n_arms x 6): configuration signs are taken here."""
        q = np.array(q, dtype=float)
        self.previous.clear()
        for rule in self.rules:
            rule.reset()
        ctx = GuardContext(self.names, q, q.copy(), 1.0, self.cfg, self.arms, self.previous)
        for i, a in enumerate(self.arms):
            a.evaluate(q[i], self.box_lo, self.box_hi)
        for rule in self.rules:
            rule.accept(ctx)

    def check(self, q_prev: np.ndarray, q_cmd: np.ndarray, dt: float, tick: int = -1) -> GuardResult:
        """Decide on the proposed command `q_cmd` (n_arms x 6, rad) after `q_prev`, `dt` s apart;
        `tick` (the control tick since reset) is stamped on the events."""
        ctx = GuardContext(self.names, q_prev, np.array(q_cmd, dtype=float), dt, self.cfg, self.arms, self.previous,
                           tick=tick)
        for rule in self._clip_rules:
            rule.check(ctx)
        for i, a in enumerate(self.arms):
            a.evaluate(ctx.q_cmd[i], self.box_lo, self.box_hi)
        for rule in self._check_rules:
            rule.check(ctx)
        held = np.array([n in ctx.held for n in self.names])
        if ctx.held:
            for i in np.flatnonzero(held):
                ctx.q_cmd[i] = q_prev[i]
                self.arms[i].evaluate(ctx.q_cmd[i], self.box_lo, self.box_hi)
        for rule in self.rules:
            rule.accept(ctx)
        return GuardResult(
            q_cmd=ctx.q_cmd,
            held=held,
            clipped=np.array([n in ctx.clipped and n not in ctx.held for n in self.names]),
            rcm_error=np.array([a.rcm_error for a in self.arms]),
            events=ctx.events,
        )
