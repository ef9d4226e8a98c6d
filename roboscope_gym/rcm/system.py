"""One control tick for both tools: shared command -> targets -> RCM controller -> safety guard.

This is the single command path every source of motion goes through (a key, a stylus, an expert,
a trained policy; README, "The shared action"). `RCMSystem.tick` takes the 10-number action
and returns the joint commands for both arms, the jaw servo targets, and every safety event. It
knows nothing of the backend (MuJoCo or the real UR3s) that will receive the commands.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from roboscope_gym import kernels
from roboscope_gym.config import ARM_NAMES, DEFAULT, RoboScopeConfig
from roboscope_gym.model.kinematics import ArmKinematics
from roboscope_gym.model.placement import home_configuration
from roboscope_gym.rcm import geometry as geo
from roboscope_gym.rcm.action import ACTION_DIM, ACTION_NAMES, TOOL_DOF, SpeedSetting, check_action
from roboscope_gym.rcm.controllers import DEFAULT_CONTROLLER, make_controller
from roboscope_gym.rcm.target import ToolTarget
from roboscope_gym.safety import SafetyEvent, SafetyGuard, SafetyRule
from roboscope_gym.safety.guard import default_rules
from roboscope_gym.safety.measured import MeasuredGuard, MeasuredResult


@dataclass
class TickResult:
    q: np.ndarray  # (2, 6) joint position commands (rad)
    qd: np.ndarray  # (2, 6) joint velocity of the command (rad/s), the servo's feed-forward
    jaw: np.ndarray  # (2,) jaw servo targets (rad per jaw)
    held: np.ndarray  # (2,) bool: the guard refused this arm's command
    rcm_error: np.ndarray  # (2,) RCM error of the commanded joints (m)
    events: list[SafetyEvent] = field(default_factory=list)


#: measured stops that halt the tools where they are measured, not on their last command
RELIEVING_STOPS = ("following", "tool_force")
#: rule names of the events the system itself reports (the guard's rules report the rest)
ACTION_RULE, TARGET_RULE = "action", "reach"


class RCMSystem:
    """Both tools through their ports, one controller per arm, one guard for both.

    The control period is `cfg.control.dt`. Each tool has its own speed setting (`speeds`: the
    paper's per-tool speed keys and slider), the one owner of speed in the whole command path.
    `rules` are extra `SafetyRule`s the guard runs after its own (they plug in here, and through
    the environment's ``safety_rules``, without touching the guard's loop)."""

    def __init__(
        self,
        controller: str = DEFAULT_CONTROLLER,
        cfg: RoboScopeConfig = DEFAULT,
        guard: bool = True,
        collisions: bool = True,
        rules: Sequence[SafetyRule] = (),
    ):
        self.cfg = cfg
        self.arms = ARM_NAMES
        self.dt = cfg.control.dt
        self.kin = [ArmKinematics(a, cfg) for a in self.arms]
        self.ports = [cfg.box.port_position(cfg.mount(a).port) for a in self.arms]
        self.controllers = [make_controller(controller, k, p, cfg) for k, p in zip(self.kin, self.ports, strict=True)]
        self.targets = [ToolTarget(p, cfg) for p in self.ports]
        if rules and not guard:
            raise ValueError("safety rules were given but the guard is off (guard=False): nothing would run them")
        self.guard = (SafetyGuard(self.kin, self.ports, cfg,
                                  rules=default_rules(self.kin, cfg, collisions) + list(rules))
                      if guard else None)
        #: the rules on the measured state (`observe`), on whenever the command guard is
        self.measured = MeasuredGuard(self.kin, self.ports, cfg) if guard else None
        #: per tool (left, right): the speed setting, scaling that tool's command rates
        self.speeds = (SpeedSetting(cfg.command.speed_default, cfg.command),
                       SpeedSetting(cfg.command.speed_default, cfg.command))
        self.q: np.ndarray = np.zeros((2, 6))
        #: the tools' roll (rad, wrapped) at the commanded joints `q`, for the roll target's limit
        self._roll = np.zeros(2)
        lower, upper = np.array([k.lower for k in self.kin]), np.array([k.upper for k in self.kin])
        #: wrist 3's range less the roll clearance (rad): the joint the roll target turns
        self._wrist3 = (lower[:, 5] + cfg.control.roll_clearance, upper[:, 5] - cfg.control.roll_clearance)
        #: control ticks since `reset`; every event carries the tick it happened at
        self.ticks = 0
        #: (2, 6) the joint velocity of the last command sent (rad/s): where a hold's braking starts
        self.qd = np.zeros((2, 6))
        #: the braking ramp (see `_brake`): per arm, the velocity it started from and its ticks so far
        self._brake_v0 = np.zeros((2, 6))
        self._brake_k = np.zeros(2, dtype=np.int64)
        self._stop_asked = np.zeros(2, bool)  # `stop` was called: the next tick starts the ramp
        self._brake_ticks = max(1, round(cfg.control.stop_time / self.dt))
        self._q_lo, self._q_hi = lower, upper
        #: the absolute / delta action modes' goal being approached (`seek`): the ticks taken and to
        #: take, and per tool the start (tip, roll, opening), its rates and the goal; None: rates
        self._seek: list | None = None

    @property
    def rule_names(self) -> tuple[str, ...]:
        """Every rule name an event of this system can carry, in a fixed order."""
        guard = [r.name for r in self.guard.rules] if self.guard is not None else []
        measured = [r.name for r in self.measured.rules] if self.measured is not None else []
        return tuple(dict.fromkeys([ACTION_RULE, TARGET_RULE, *guard, *measured]))

    def set_speed(self, speed, arm: int | None = None) -> tuple[float, float]:
        """Set tool `arm`'s speed setting (None: both; then `speed` may be a (left, right) pair).
        A value outside the slider's range raises `ValueError`. Returns both settings."""
        if arm is not None:
            self.speeds[arm].set(speed)
            return self.speed_values()
        try:
            values: np.ndarray = np.ravel(np.asarray(speed, dtype=float))
        except (TypeError, ValueError):
            values = np.zeros(0)
        if values.size == 1:
            values = np.repeat(values, 2)
        if values.size != 2:
            raise ValueError(f"speed must be one number or a (left, right) pair, got {speed!r}")
        for setting, v in zip(self.speeds, values, strict=True):
            setting.set(float(v))
        return self.speed_values()

    def step_speed(self, steps: tuple[int, int]) -> tuple[float, float]:
        """Move each tool's speed by whole speed steps (the speed keys), stopping at the range's
        ends. Returns both settings."""
        for setting, n in zip(self.speeds, steps, strict=True):
            if n:
                setting.step(int(n))
        return self.speed_values()

    def speed_values(self) -> tuple[float, float]:
        return self.speeds[0].value, self.speeds[1].value

    def reset(self, q: np.ndarray | None = None) -> np.ndarray:
        """Start from joints `q` (2 x 6, default: home); returns the joints control starts from."""
        if q is None:
            q = np.array([home_configuration(a, self.cfg) for a in self.arms])
        q = np.array(q, dtype=float)
        for i, (ctl, tgt) in enumerate(zip(self.controllers, self.targets, strict=True)):
            tip, roll = self._tool_at(i, q[i])
            q[i] = ctl.reset(q[i], roll)
            tgt.reset(tip, roll, tgt.opening)
            self._roll[i] = self._tool_at(i, q[i])[1]  # the controller may have turned wrist 3
        self.q = q
        self.ticks = 0
        self._seek = None
        self.qd[:] = 0.0
        self._brake_k[:] = 0
        self._stop_asked[:] = False
        if self.guard is not None:
            self.guard.reset(q)
        if self.measured is not None:
            self.measured.reset()
        return q.copy()

    def tick(self, action, speed=None) -> TickResult:
        """One control period: `action` (10 numbers in [-1, 1]) at the tools' speed settings, or
        at `speed` (a number for both tools, or a (left, right) pair; it becomes the setting)."""
        a, events = checked_action(action, self.ticks)
        if speed is not None:
            self.set_speed(speed)
        seek = self._seek
        if seek is not None:
            if a.any():
                raise ValueError("a rate action was given while the tools approach a goal (seek): give zeros, or "
                                 "cancel the goal first (seek(None))")
            seek[0] += 1
            k, n = seek[0], seek[1]
            if k >= n:
                self._seek = None
        for i, tgt in enumerate(self.targets):
            tgt.clipped.clear()
            if seek is not None:
                tgt.seek(*_seek_point(seek[2 + i], k, n, self.dt), self.speeds[i].value, self.dt)
            else:
                tgt.apply(a[i * TOOL_DOF : (i + 1) * TOOL_DOF], self.speeds[i].value, self.dt)
            self._limit_roll(i)
            if tgt.clipped:
                events.append(self._target_event(i))
        return self._solve(events)

    def seek(self, goal: np.ndarray | None, ticks: int = 1) -> None:
        """Approach `goal` (2 x 5: each tool's depth, pivot_x, pivot_y, roll, jaw opening in port
        coordinates, `target_coords`) over the next `ticks` control ticks, the absolute and delta
        action modes' step. Tick k of n moves each target toward a point of the path from where it
        is to the goal that starts at the target's present rate and changes it evenly (constant
        acceleration; the jaw opening goes straight): the path a rate command takes while it ramps
        or holds its speed, so a recording's targets are met tick for tick where its command was
        steady or ramping. `ToolTarget.seek` moves toward each point within the targets' limits and
        speeds, and the guard judges every command as in the rate mode. Those ticks take a zero
        rate action. None cancels the approach."""
        if goal is None:
            self._seek = None
            return
        goal = np.asarray(goal, dtype=float)
        if goal.shape != (2, TOOL_DOF) or not np.isfinite(goal).all():
            raise ValueError(f"a goal is 2 x {TOOL_DOF} finite numbers in port coordinates, got {goal!r:.120}")
        if ticks < 1:
            raise ValueError(f"ticks must be >= 1, got {ticks}")
        self._seek = [0, int(ticks)]
        for i, t in enumerate(self.targets):
            d, px, py, roll, opening = goal[i]
            self._seek.append((t.tip.copy(), t.velocity.copy(), geo.port_tip(d, px, py, self.ports[i]),
                               float(t.roll), float(t.roll_rate), float(roll), float(t.opening), float(opening)))

    def target_coords(self) -> np.ndarray:
        """(2, 5) the tools' targets in port coordinates: insertion depth (m), pivot_x, pivot_y (rad,
        `geometry.port_coords`), roll (rad, the target's unwrapped scale) and jaw opening [0, 1]."""
        out = np.empty((2, TOOL_DOF))
        for i, t in enumerate(self.targets):
            out[i, :3] = geo.port_coords(t.tip, self.ports[i])
            out[i, 3], out[i, 4] = t.roll, t.opening
        return out

    def roll_bounds(self, i: int) -> tuple[float, float]:
        """The roll interval (rad, the roll target's scale) that keeps tool `i`'s wrist 3 inside its
        range less the roll clearance, at the commanded joints now (`_limit_roll`)."""
        tgt = self.targets[i]
        base = tgt.roll - float(geo.wrap(tgt.roll - self._roll[i]))
        return base + (self._wrist3[0][i] - self.q[i, 5]), base + (self._wrist3[1][i] - self.q[i, 5])

    def _target_event(self, i: int) -> SafetyEvent:
        where = ", ".join(sorted(set(self.targets[i].clipped)))
        return SafetyEvent(TARGET_RULE, self.arms[i], "clip", 0.0, 0.0, f"tip target kept inside the {where} limit",
                           self.ticks)

    def track(self, tips: np.ndarray, rolls: np.ndarray | None = None) -> TickResult:
        """One control period toward given tip targets (2 x 3, world, m) and rolls (2,, rad):
        the trajectory tests' entry, through the same controller and guard as `tick`."""
        events: list[SafetyEvent] = []
        for i, tgt in enumerate(self.targets):
            tgt.clipped.clear()
            tgt.tip = tgt.constrain(np.asarray(tips[i], dtype=float))
            tgt.velocity[:] = 0.0
            tgt.keep_out()
            if rolls is not None:
                tgt.roll = float(rolls[i])
                self._limit_roll(i)
            if tgt.clipped:
                events.append(self._target_event(i))
        return self._solve(events)

    def observe(self, q: np.ndarray, force: np.ndarray, rcm_peak: np.ndarray | None = None,
                force_peak: np.ndarray | None = None, q_extreme: np.ndarray | None = None) -> MeasuredResult | None:
        """Judge what the backend measured after the last command (its actual joints `q`, 2 x 6
        rad, and the external force on each tool `force`, 2 x 3 N; a `MeasuredState`'s): the
        measured rules of `safety.measured`. A stop halts both tools: where they are measured
        (`hold_at`) when something blocks them (a following-error or force stop: commanding
        where they are stops the push), else on the last command (`stop`: it is on the pivot and
        inside the limits, and snapping back to where a lagging arm is would jerk it further off).
        A tool at the force limit may not move further into its contact. None when the guard is
        off. `rcm_peak`, `force_peak` and `q_extreme` are what the backend saw between samples (a
        `MeasuredState`'s, see `MeasuredGuard.check`): the rules judge the worst of the period."""
        if self.measured is None:
            return None
        res = self.measured.check(q, self.q, force, self.ticks - 1, rcm_peak, force_peak, q_extreme)
        if res.stopped.any():
            if any(e.level == "stop" and e.rule in RELIEVING_STOPS for e in res.events):
                self.hold_at(q)  # the servos must stop pushing against what blocks them
            else:
                self.stop()  # halt on the last command, which is on the pivot and within the limits
        for tgt, b in zip(self.targets, res.blocked, strict=True):
            if b is not None or tgt.block_dir is not None:
                tgt.block(b)
        return res

    def hold_at(self, q: np.ndarray) -> None:
        """Halt both tools at joints `q` (2 x 6 rad): the next command starts there; the jaws keep
        their opening. The measured rules' stop (at the measured joints, so the servos stop pushing
        against whatever blocked them) and the twin's (at the last command sent, which the arms
        hold: the command path goes on from what was sent, not from the command held back)."""
        q = np.array(q, dtype=float)
        self._brake_k[:] = 0  # held where they are measured: no ramp from the command left behind
        self._stop_asked[:] = False
        self.qd[:] = 0.0
        for i, (ctl, tgt) in enumerate(zip(self.controllers, self.targets, strict=True)):
            ctl.sync(q[i])
            tgt.tip, roll = self._tool_at(i, q[i])
            tgt.velocity = np.zeros(3)
            tgt.roll, tgt.roll_rate = roll, 0.0  # a force block, if any, stays
            self._roll[i] = roll
        self.q = q

    def _tool_at(self, i: int, q: np.ndarray) -> tuple[np.ndarray, float]:
        """Tool `i`'s tip (world, m) and roll (rad) at its arm's joints `q`."""
        kin = self.kin[i]
        R, p = kin.flange(q)
        return p + kin.tip_offset * R[:, 2], geo.roll_angle(R)

    def stop(self) -> None:
        """Halt both tools: the tip targets brought to where the last command put the tips and
        the rates zeroed (the roll target, at most a tick ahead, stays); the jaws keep their
        opening, so a grasped object is not dropped. A moving arm comes to rest along its last
        command over `ControlConfig.stop_time` (the braking ramp, `_brake`), not frozen at speed.
        The watchdog's stop and the measured RCM stop."""
        for ctl, tgt in zip(self.controllers, self.targets, strict=True):
            tgt.tip = np.array(ctl.tip, dtype=float)
            tgt.velocity[:] = 0.0
            tgt.roll_rate = 0.0
        self._stop_asked[:] = True

    def _limit_roll(self, i: int) -> None:
        """Keep tool `i`'s roll target where wrist 3 stays `roll_clearance` inside its joint range.
        Roll about the shaft is wrist 3's turn (d roll / d q6 = 1), and the controllers steer by the
        wrapped roll error, so wrist 3 would end at q6 + wrap(target - roll now): the target is
        limited so that this stays in range (past it the controller would twist the other joints
        off the pivot trying to roll)."""
        tgt = self.targets[i]
        q6, lo, hi = self.q[i, 5], self._wrist3[0][i], self._wrist3[1][i]
        ahead = float(geo.wrap(tgt.roll - self._roll[i]))
        base = tgt.roll - ahead  # the roll now, on the target's unwrapped scale
        tgt.limit_roll(base + (lo - q6), base + (hi - q6))

    def _limit_lead(self, i: int) -> None:
        """Anti-windup: when the arm cannot keep up (speed limits, near a singularity), the tip
        target waits for it instead of running on, so releasing a key stops the tool promptly."""
        tgt = self.targets[i]
        pulled = _lead_limited(tgt.tip, self.controllers[i].tip, self.cfg.control.max_lead)
        if pulled is not None:
            tgt.tip = pulled
            tgt.velocity[:] = 0.0

    def _solve(self, events: list[SafetyEvent]) -> TickResult:
        dt = self.dt
        q_prev = self.q
        q_new = np.empty((2, 6))
        for i, (ctl, tgt) in enumerate(zip(self.controllers, self.targets, strict=True)):
            q_new[i] = ctl.step(tgt.tip, tgt.roll, dt)
            self._limit_lead(i)
        held = np.zeros(2, bool)
        if self.guard is None:
            poses = [k.flange(qn) for k, qn in zip(self.kin, q_new, strict=True)]
            rcm = np.array([geo.rcm_error(R, p, port) for (R, p), port in zip(poses, self.ports, strict=True)])
            self._roll[:] = [geo.roll_angle(R) for R, _ in poses]
        else:
            res = self.guard.check(q_prev, q_new, dt, self.ticks)
            events.extend(res.events)
            held = res.held
            for i in np.flatnonzero(res.held | res.clipped) if res.events else ():
                # the arm did not go where its controller asked: re-seed controller and targets there
                self.controllers[i].sync(res.q_cmd[i])
                if res.held[i]:
                    self.targets[i].reset(*self._tool_at(i, res.q_cmd[i]), self.targets[i].opening)
            q_new, rcm = res.q_cmd, res.rcm_error
            if res.held.any() or self._brake_k.any() or self._stop_asked.any():
                q_new, rcm = self._brake(q_prev, q_new, rcm, res.held | self._stop_asked)
                self._stop_asked[:] = False
            self._roll[:] = [geo.roll_angle(a.R) for a in self.guard.arms]  # evaluated at q_new
        self.q = q_new
        self.qd = (q_new - q_prev) / dt
        self.ticks += 1
        return TickResult(
            q=q_new.copy(),
            qd=self.qd.copy(),
            jaw=np.array([t.jaw_ctrl() for t in self.targets]),
            held=held,
            rcm_error=rcm,
            events=events,
        )

    def _brake(self, q_prev: np.ndarray, q_cmd: np.ndarray, rcm: np.ndarray, held: np.ndarray):
        """A held arm decelerates along its last command instead of freezing at speed.

        Freezing a moving arm's command (the guard's hold: q_cmd = q_prev) leaves each joint's servo
        to stop on its own, and they do not stop together: the shaft leaves its pivot and rides up
        the grommet, and a joint overshoots its stop (issue 27). As UR's ``servoStop``/``stopJ`` do,
        a held arm's command goes on along the velocity of the last command sent, decreasing
        linearly to zero over n = `ControlConfig.stop_time` / dt ticks (the same factor on every
        joint, so the motion stays on the commanded path), each command put back on the pivot
        (`_on_pivot`: the straight line in joint space leaves it by the path's curvature, 0.1-0.5 mm
        over a fast swing of several joints). Once begun, the ramp runs to rest (the commands the
        controller proposes meanwhile are not sent: stopping partway and starting again from rest
        would be the freeze again); then the controller starts from rest where the ramp ended. The
        ramp is the stop itself, so the guard does not judge it again; it takes the ramp's commands
        as the accepted ones (`SafetyGuard.accept`), and each joint is kept inside its range. The
        ramp's travel is bounded: v * dt * (n - 1) / 2 (the joint limit rule refuses a command whose
        stopping travel would pass a limit). Returns (commands, RCM errors of the commands)."""
        assert self.guard is not None  # only the guarded path holds
        q_new = q_cmd.copy()
        n = self._brake_ticks
        for i in range(2):
            if self._brake_k[i] == 0:
                if not held[i] or not np.abs(self.qd[i]).max() > 0.0:
                    continue  # not held, or held at rest: nothing to decelerate
                self._brake_v0[i] = self.qd[i]
            self._brake_k[i] += 1
            frac = max(0.0, 1.0 - self._brake_k[i] / n)
            q_new[i] = self._on_pivot(i, np.clip(q_prev[i] + self._brake_v0[i] * (frac * self.dt),
                                                  self._q_lo[i], self._q_hi[i]))
            if self._brake_k[i] >= n:
                self._brake_k[i] = 0  # at rest: the next tick is the controller's again
            self.controllers[i].sync(q_new[i])
            self.targets[i].reset(*self._tool_at(i, q_new[i]), self.targets[i].opening)
        if not np.array_equal(q_new, q_cmd):
            ramp_rcm = self.guard.accept(q_new)
            # the ramp goes on along the last command's velocity, which is on the pivot only as far
            # as that command was: where it would take the command's RCM error past the warn level
            # and past the held command's (a controller drifting off the pivot, held by the RCM
            # rule), the arm is held where the guard held it instead, so ramps cannot add up
            off = (ramp_rcm > np.maximum(rcm, self.cfg.safety.rcm_warn)) & (self._brake_k > 0)
            if off.any():
                for i in np.flatnonzero(off):
                    q_new[i] = q_cmd[i]
                    self._brake_k[i] = 0
                    self.controllers[i].sync(q_new[i])
                    self.targets[i].reset(*self._tool_at(i, q_new[i]), self.targets[i].opening)
                ramp_rcm = self.guard.accept(q_new)
            rcm = ramp_rcm
        return q_new, rcm


    def _on_pivot(self, i: int, q: np.ndarray) -> np.ndarray:
        """`q` moved back onto arm i's pivot: Gauss-Newton on the shaft's offset from its port (the
        port in the flange's x-y plane, `geometry.rcm_error`'s two components), least-norm steps.
        The ramp's straight line in joint space leaves the pivot by the path's curvature: 0.1 mm per
        tick and more for a fast swing of several joints (issue 27), which a longer ramp would add
        up; each ramp command is put back on it, within the joints' ranges."""
        kin, port = self.kin[i], self.ports[i]
        for _ in range(3):
            J, R, p = kin.flange_jacobian(q)
            w = port - p
            e = np.array([R[:, 0] @ w, R[:, 1] @ w])
            if e @ e < 1e-14:  # 0.1 um
                break
            # d e_k / dt = (r_k x w) . omega - r_k . v
            Je = np.array([np.cross(R[:, k], w) @ J[3:] - R[:, k] @ J[:3] for k in (0, 1)])
            q = np.clip(q - np.linalg.lstsq(Je, e, rcond=None)[0], self._q_lo[i], self._q_hi[i])
        return q

def checked_action(action, tick: int) -> tuple[np.ndarray, list[SafetyEvent]]:
    """`check_action` with its clips as events: the action clipped to [-1, 1] (float64) and one
    clip event per clipped element, on its tool, value = |element|, at control tick `tick`."""
    a, notes = check_action(action, ACTION_DIM)
    if not notes:
        return a, []
    raw = np.asarray(action, dtype=float).ravel()
    out = np.flatnonzero(np.abs(raw) > 1.0)
    return a, [SafetyEvent(ACTION_RULE, ACTION_NAMES[i].split(".")[0], "clip", abs(float(raw[i])), 1.0, n, tick)
               for i, n in zip(out, notes, strict=True)]


def _seek_point(path: tuple, k: int, n: int, dt: float) -> tuple[np.ndarray, float, float]:
    """Tick `k` of `n`'s point (tip, roll, opening) of a seek's path (`RCMSystem.seek`): from p0 at
    rate v0 to p1 with a constant change of rate per tick, p_k = p0 + k dt v0 + A k (k + 1) / 2
    with A = 2 (p1 - p0 - n dt v0) / (n (n + 1)), so p_n = p1 (the rate mode's integration: each
    tick moves by dt times its rate, and a ramp changes the rate by the same step every tick)."""
    tip0, vel0, tip1, roll0, rate0, roll1, open0, open1 = path
    c = k * (k + 1) / (n * (n + 1))
    tip = tip0 + k * dt * vel0 + (tip1 - tip0 - n * dt * vel0) * c
    roll = roll0 + k * dt * rate0 + (roll1 - roll0 - n * dt * rate0) * c
    return tip, roll, open0 + (open1 - open0) * (k / n)


def _lead_limited(target: np.ndarray, tip: np.ndarray, max_lead: float) -> np.ndarray | None:
    """The target pulled back to `max_lead` from the tip, or None if it is that close already."""
    d = kernels.lead_gap(target, tip)
    return None if d <= max_lead else tip + (target - tip) * (max_lead / d)

