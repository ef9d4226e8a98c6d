"""The safety guard: runs every rule on each proposed joint command for both arms.

Clip rules (finite values, joint speed) run first and may change the command; then each arm's
kinematics are evaluated once and the check rules (joint limits, RCM, reach, singularity,
configuration, collisions) decide. An arm any rule stops is held at its last accepted command.
Every warning, clip and stop is returned as a `SafetyEvent`: nothing passes silently.

The default rules are compiled (`CompiledRule`, numba): the guard runs each unbroken run of them
in one call of `safety.program`'s passes, with their state in arrays, and makes `SafetyEvent`s
only of the decisions that are events. A user's Python `SafetyRule` runs in its place in the
rules' order on a `GuardContext`, which then also sees the compiled rules' events.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypeGuard

import numpy as np

from roboscope_gym import kernels
from roboscope_gym.config import DEFAULT, RoboScopeConfig
from roboscope_gym.model.kinematics import ArmKinematics
from roboscope_gym.safety import program
from roboscope_gym.safety.base import (
    E_SIZE,
    F_CLIPPED,
    F_HELD,
    LEVELS,
    ArmCheck,
    CompiledRule,
    GuardContext,
    SafetyEvent,
    SafetyRule,
)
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

_NO_PROGRAM = np.zeros((0, 2), dtype=np.int64)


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


def _compiled(rule: SafetyRule) -> TypeGuard[CompiledRule]:
    """A compiled rule whose `check` a subclass did not replace with Python."""
    return isinstance(rule, CompiledRule) and type(rule).check is CompiledRule.check


def _steps(rules: list[tuple[int, SafetyRule]]) -> list[np.ndarray | SafetyRule]:
    """The rules as runs: each unbroken run of compiled rules one program, a Python rule itself."""
    out: list[np.ndarray | SafetyRule] = []
    run: list[tuple[int, int]] = []
    for slot, r in rules:
        if slot >= 0:
            assert isinstance(r, CompiledRule)  # a slot is a compiled rule's
            run.append((r.code, slot))
            continue
        if run:
            out.append(np.array(run, dtype=np.int64))
            run = []
        out.append(r)
    if run:
        out.append(np.array(run, dtype=np.int64))
    return out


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
        self.rules = default_rules(kinematics, cfg, collisions) if rules is None else list(rules)
        for r in self.rules:
            if not isinstance(r, SafetyRule):
                raise TypeError(f"a safety rule must be a SafetyRule (see roboscope_gym.safety.base); got {r!r}")
        names = [r.name for r in self.rules]
        if len(set(names)) != len(names):
            raise ValueError("safety rules must have distinct names (their events are told apart by name); "
                             f"got {names}")
        n_arms = len(self.names)
        self.box_lo, self.box_hi = cfg.box.workspace_lo, cfg.box.workspace_hi
        #: per arm, the metrics the compiled rules read (`kernels.M_*`); `arms[i].row` is row i
        self.metrics = np.zeros((n_arms, kernels.M_SIZE))
        self.metrics[:, kernels.M_DIST] = np.inf
        self.metrics[:, kernels.M_G1 : kernels.M_G2 + 1] = -1
        self.arms = [ArmCheck(k.arm, k, np.asarray(p, float), self.metrics[i])
                     for i, (k, p) in enumerate(zip(kinematics, ports, strict=True))]
        self._geometry = np.concatenate([a.geometry(self.box_lo, self.box_hi) for a in self.arms])
        self._R = np.zeros((n_arms, 3, 3))
        self._p = np.zeros((n_arms, 3))
        # the compiled rules: slot k is row k of the parameters and of the remembered values
        self._compiled = [r for r in self.rules if _compiled(r)]
        slot = {id(r): k for k, r in enumerate(self._compiled)}
        params = [np.asarray(r.params(cfg, n_arms), float) for r in self._compiled]
        self._params = np.zeros((len(params), max([len(p) for p in params], default=0)))
        for k, p in enumerate(params):
            self._params[k, : len(p)] = p
        #: the compiled rules' values of the last accepted command (`has`: there is one)
        self._prev = np.zeros((len(self._compiled), n_arms))
        self._has = np.zeros((len(self._compiled), n_arms), dtype=np.bool_)
        self._events = np.zeros((max(1, len(self._compiled) * n_arms), E_SIZE))
        self._flags = np.zeros(n_arms, dtype=np.int64)
        self._accept = np.array([(r.code, slot[id(r)]) for r in self._compiled if r.remembers],
                                dtype=np.int64).reshape(-1, 2)
        self._python = [r for r in self.rules if not _compiled(r)]
        tagged = [(slot.get(id(r), -1), r) for r in self.rules]
        self._clip_steps = _steps([t for t in tagged if t[1].clips])
        self._check_steps = _steps([t for t in tagged if not t[1].clips])
        self._collision = next((r for r in self._compiled if isinstance(r, CollisionRule)), None)
        #: the Python rules' values of the last accepted command, for `GuardContext.worse`
        self.previous: dict[tuple[str, str], float] = {}
        # all compiled: one clip pass, the kinematics, one check pass that also accepts
        self._fast = not self._python and len(self._clip_steps) <= 1 and len(self._check_steps) <= 1
        self._fast_clip = self._clip_steps[0] if self._clip_steps else _NO_PROGRAM
        self._fast_check = self._check_steps[0] if self._check_steps else _NO_PROGRAM

    def _evaluate(self, q: np.ndarray, collisions: bool = True) -> None:
        """Every arm's pose and metrics at the joints q (and the collision columns)."""
        for i, a in enumerate(self.arms):
            a.R, a.p = a.kin.flange(q[i])
            self._R[i] = a.R
            self._p[i] = a.p
        program.metrics(self._R, self._p, q, self._geometry, self.metrics)
        if collisions:
            self._nearest(q)

    def _nearest(self, q: np.ndarray) -> None:
        if self._collision is not None:
            best, pairs = self._collision.nearest(q)
            self.metrics[:, kernels.M_DIST] = best
            self.metrics[:, kernels.M_G1 : kernels.M_G2 + 1] = pairs

    def _accept_all(self, ctx: GuardContext) -> None:
        program.accept_pass(self._accept, self.metrics, self._prev, self._has)
        for rule in self._python:
            rule.accept(ctx)

    def reset(self, q: np.ndarray) -> None:
        """Start monitoring from the joints `q` (n_arms x 6): configuration signs are taken here."""
        q = np.array(q, dtype=float)
        self.previous.clear()
        self._prev[:] = 0.0
        self._has[:] = False
        for rule in self.rules:
            rule.reset()
        ctx = GuardContext(self.names, q, q.copy(), 1.0, self.cfg, self.arms, self.previous)
        self._evaluate(q)
        self._accept_all(ctx)

    def accept(self, q: np.ndarray) -> np.ndarray:
        """Take the joints `q` (n_arms x 6) as the last accepted command without judging them: the
        command path's braking ramp (`rcm.system`), which carries a held arm a bounded distance on
        along its last accepted motion while it decelerates. The rules' "worse than the last
        accepted" then compares with where the ramp left the arm, so it can always move back out.
        Returns each arm's RCM error there (m)."""
        q = np.array(q, dtype=float)
        ctx = GuardContext(self.names, q, q.copy(), 1.0, self.cfg, self.arms, self.previous)
        self._evaluate(q)
        self._accept_all(ctx)
        return self.metrics[:, kernels.M_RCM].copy()

    def _made(self, n: int, tick: int) -> list[SafetyEvent]:
        """The `SafetyEvent`s of the first n rows of the compiled event array."""
        out = []
        for slot, arm, lv, value, limit, i0, i1, x in self._events[:n].tolist():
            rule = self._compiled[int(slot)]
            lv = int(lv)
            out.append(SafetyEvent(rule.name, self.names[int(arm)], LEVELS[lv - 1], value, limit,
                                   rule.message(lv, value, limit, int(i0), int(i1), x), tick))
        return out

    def check(self, q_prev: np.ndarray, q_cmd: np.ndarray, dt: float, tick: int = -1) -> GuardResult:
        """Decide on the proposed command `q_cmd` (n_arms x 6, rad) after `q_prev`, `dt` s apart;
        `tick` (the control tick since reset) is stamped on the events."""
        q = np.array(q_cmd, dtype=float)
        flags = self._flags
        flags[:] = 0
        if self._fast:
            n = program.clip_pass(self._fast_clip, self._params, q_prev, q, dt, self._events, 0, flags)
            self._evaluate(q)
            n, accepted = program.check_pass(self._fast_check, self._params, self.metrics, self._prev, self._has,
                                             q_prev, q, self._events, n, flags, self._accept)
            events = self._made(n, tick) if n else []
            if not accepted:
                self._hold(q, q_prev, flags)
                program.accept_pass(self._accept, self.metrics, self._prev, self._has)
            held = (flags & F_HELD) != 0
        else:
            ctx = GuardContext(self.names, q_prev, q, dt, self.cfg, self.arms, self.previous, tick=tick)
            for step in self._clip_steps:
                self._run(step, ctx, dt, tick, clip=True)
            q = ctx.q_cmd  # a Python clip rule may have replaced it
            self._evaluate(q)
            for step in self._check_steps:
                self._run(step, ctx, dt, tick, clip=False)
            for i, name in enumerate(self.names):
                if name in ctx.held:
                    flags[i] |= F_HELD
                if name in ctx.clipped:
                    flags[i] |= F_CLIPPED
            self._hold(q, q_prev, flags)
            self._accept_all(ctx)
            events = ctx.events
            held = (flags & F_HELD) != 0
        return GuardResult(
            q_cmd=q,
            held=held,
            clipped=((flags & F_CLIPPED) != 0) & ~held,
            rcm_error=self.metrics[:, kernels.M_RCM].copy(),
            events=events,
        )

    def _hold(self, q: np.ndarray, q_prev: np.ndarray, flags: np.ndarray) -> None:
        """Put each held arm back on its last command and evaluate it there."""
        held = np.flatnonzero(flags & F_HELD)
        if not held.size:
            return
        for i in held:
            q[i] = q_prev[i]
            self.arms[i].evaluate(q[i], self.box_lo, self.box_hi)
        self._nearest(q)

    def _run(self, step, ctx: GuardContext, dt: float, tick: int, clip: bool) -> None:
        """One step of the general path: a compiled run (its events join the context's) or a
        Python rule."""
        if isinstance(step, SafetyRule):
            step.check(ctx)
            return
        flags = self._flags
        before = flags.copy()
        if clip:
            n = program.clip_pass(step, self._params, ctx.q_prev, ctx.q_cmd, dt, self._events, 0, flags)
        else:
            n, _ = program.check_pass(step, self._params, self.metrics, self._prev, self._has, ctx.q_prev, ctx.q_cmd,
                                      self._events, 0, flags, _NO_PROGRAM)
        ctx.events.extend(self._made(n, tick))
        for i in np.flatnonzero(flags != before):
            if flags[i] & F_HELD:
                ctx.held.add(self.names[i])
            if flags[i] & F_CLIPPED:
                ctx.clipped.add(self.names[i])
