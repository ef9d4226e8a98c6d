"""Scripted experts (oracles), one per task. They read the task's ground truth (its public
attributes) and the tools through the task's `TaskView`, and act only through the shared 10-number
command, like any device or policy: no teleporting, no state writes.

`make_expert(task_name)` gives the expert for a task; an expert is called as
``expert(view, task, obs)`` after ``expert.reset(view, task)`` and returns the action
(`RoboScopeEnv.view` and `RoboScopeEnv.exercise` are the view and the task).
"""

from __future__ import annotations

import numpy as np

from roboscope_gym.policies.common import goto_velocity, tip_command
from roboscope_gym.tasks.base import TaskView
from roboscope_gym.teleop.devices.policy import PolicyDevice


class TrajectoryTrackingExpert:
    """Feed-forward of the target's velocity plus a P-law on the tip error."""

    def __init__(self, gain: float = 3.0):
        self.gain = gain

    def reset(self, view: TaskView, task) -> None:
        pass

    def __call__(self, view: TaskView, task, obs=None) -> np.ndarray:
        t = task
        a = np.zeros(10)
        # the target this step's end is scored against
        ahead = t.targets[min(t.k, len(t.targets) - 1)]
        v = goto_velocity(view.tool_tip(t.arm), ahead, self.gain, 0.03, feedforward=t.target_velocity())
        a[5 * t.arm : 5 * t.arm + 3] = tip_command(view, t.arm, v)
        return a


class TargetTouchExpert:
    """Over the active target at 15 mm, then down to 1.5 mm above it: a touch without pressing."""

    HOVER, CLEARANCE = 0.015, 0.0015

    def __init__(self, gain: float = 3.0, v_max: float = 0.025):
        self.gain, self.v_max = gain, v_max
        self._descending = -1

    def reset(self, view: TaskView, task) -> None:
        self._descending = -1
        self._park = [view.tool_tip(0), view.tool_tip(1)]  # where each tool waits for its turn

    def __call__(self, view: TaskView, task, obs=None) -> np.ndarray:
        t = task
        a = np.zeros(10)
        if t.active >= t.n:
            return a
        arm = t.arm_of(t.active)
        other = 1 - arm
        v = goto_velocity(view.tool_tip(other), self._park[other], self.gain, self.v_max)
        a[5 * other : 5 * other + 3] = tip_command(view, other, v)
        if np.linalg.norm(view.tool_tip(other) - self._park[other]) > 0.005:
            return a  # the other tool gets out of the way first
        target = t.targets[t.active]
        tip = view.tool_tip(arm)
        above = target + np.array([0.0, 0.0, self.HOVER])
        if self._descending != t.active and np.linalg.norm(tip - above) < 0.002:
            self._descending = t.active
        goal = target + np.array([0.0, 0.0, self.CLEARANCE]) if self._descending == t.active else above
        v = goto_velocity(tip, goal, self.gain, self.v_max)
        a[5 * arm : 5 * arm + 3] = tip_command(view, arm, v)
        return a


class TargetReachExpert:
    def __init__(self, gain: float = 3.0, v_max: float = 0.03):
        self.gain, self.v_max = gain, v_max

    def reset(self, view: TaskView, task) -> None:
        pass

    def __call__(self, view: TaskView, task, obs=None) -> np.ndarray:
        a = np.zeros(10)
        v = goto_velocity(view.tool_tip(0), task.goal, self.gain, self.v_max)
        a[0:3] = tip_command(view, 0, v)
        return a


class TissuePressExpert:
    """Over the foam's centre, then to each target depth in turn, and hold."""

    def __init__(self, gain: float = 4.0, v_max: float = 0.02):
        self.gain, self.v_max = gain, v_max

    def reset(self, view: TaskView, task) -> None:
        pass

    def __call__(self, view: TaskView, task, obs=None) -> np.ndarray:
        t = task
        a = np.zeros(10)
        tip = view.tool_tip(t.arm)
        if t.done_presses >= t.n:
            goal = t.centre + np.array([0.0, 0.0, 0.01])
        elif np.linalg.norm((tip - t.centre)[:2]) > 0.002 and tip[2] > t.surface:
            goal = t.centre + np.array([0.0, 0.0, 0.005])  # over the centre first
        else:
            goal = t.centre - np.array([0.0, 0.0, t.depths[t.done_presses]])
        v = goto_velocity(tip, goal, self.gain, self.v_max)
        a[5 * t.arm : 5 * t.arm + 3] = tip_command(view, t.arm, v)
        return a


class PatternTraceExpert:
    """Down onto the circle's line at its +x point, 0.5 mm into the gauze, then round at 8 mm/s."""

    DEPTH, SPEED = 0.0005, 0.008

    def __init__(self, gain: float = 3.0):
        self.gain = gain

    def reset(self, view: TaskView, task) -> None:
        self.angle = 0.0
        self.phase = "approach"

    def __call__(self, view: TaskView, task, obs=None) -> np.ndarray:
        from roboscope_gym.tasks.pattern_trace import RADIUS

        t = task
        a = np.zeros(10)
        tip = view.tool_tip(t.arm)
        on_line = t.centre + RADIUS * np.array([np.cos(self.angle), np.sin(self.angle), 0.0])
        ff = None
        if self.phase == "approach":
            goal = on_line + np.array([0.0, 0.0, 0.004])
            if np.linalg.norm(tip - goal) < 0.001:
                self.phase = "descend"
        elif self.phase == "descend":
            goal = on_line - np.array([0.0, 0.0, self.DEPTH])
            if np.linalg.norm(tip - goal) < 0.0005:
                self.phase = "trace"
        if self.phase == "trace":
            w = self.SPEED / RADIUS
            self.angle += w * view.dt
            goal = t.centre + np.array([RADIUS * np.cos(self.angle), RADIUS * np.sin(self.angle), -self.DEPTH])
            ff = self.SPEED * np.array([-np.sin(self.angle), np.cos(self.angle), 0.0])
        v = goto_velocity(tip, goal, self.gain, 0.02, feedforward=ff)
        a[5 * t.arm : 5 * t.arm + 3] = tip_command(view, t.arm, v)
        return a


class PegTransferExpert:
    """Scripted peg transfer, leg by leg (object, from peg, to peg, giver, taker): both tools roll
    90 degrees so their jaws close across the objects' fins; the giver lifts the object by its fin,
    carries it to the hand-off point over the board's centre, the taker grips the other fin, the
    giver lets go, the taker lowers the object's hole over the target peg and opens. Positions of
    the objects come from the simulation (an oracle); actions are the shared command only."""

    SAFE = 0.018  # m above the peg tops for carrying
    HANDOFF = np.array([0.0, 0.0, 0.06])  # object centre at the hand-off (world, m)

    def __init__(self, gain: float = 5.0, v_max: float = 0.03):
        self.gain, self.v_max = gain, v_max

    def reset(self, view: TaskView, task) -> None:
        #: the script's current phase, in words (for profiling; actions do not depend on it)
        self.phase = ""
        self.gen = self._script(view, task)

    def __call__(self, view: TaskView, task, obs=None) -> np.ndarray:
        try:
            return next(self.gen)
        except StopIteration:
            return np.zeros(10)

    # --- motion primitives (generators of actions) --------------------------------------------------

    def _act(self, view, goals: dict, jaws: dict, roll: dict | None = None) -> np.ndarray:
        """One action toward `goals` (arm -> point, or a callable giving the point now)."""
        a = np.zeros(10)
        for arm, goal in goals.items():
            goal = goal() if callable(goal) else goal
            v = goto_velocity(view.tool_tip(arm), goal, self.gain, self.v_max)
            a[5 * arm : 5 * arm + 3] = tip_command(view, arm, v)
        for arm, g in jaws.items():
            a[5 * arm + 4] = g
        for arm, r in (roll or {}).items():
            a[5 * arm + 3] = r
        return a

    def _move(self, view, goals: dict, jaws: dict | None = None, tol: float = 0.001, limit: int = 400):
        for _ in range(limit):
            if all(np.linalg.norm(view.tool_tip(a) - (g() if callable(g) else g)) < tol for a, g in goals.items()):
                return
            yield self._act(view, goals, jaws or {})

    def _hold(self, view, goals: dict, jaws: dict, steps: int):
        for _ in range(steps):
            yield self._act(view, goals, jaws)

    # --- geometry ------------------------------------------------------------------------------

    @staticmethod
    def _fin(view: TaskView, t, k: int, arm: int, up: float = 0.0) -> np.ndarray:
        """Where tool `arm`'s jaw tip goes to grip object k's fin (`up` m higher): 1 mm out from
        the fin's centre. The shaft leans from the fin toward its port, over the peg when the fin is
        on the far side; gripped at the centre it passed 4.4 mm from the peg's axis, 0.1 mm too
        close for the 2 mm peg and the 2.5 mm shaft, and struck the peg (54-60 N) on the way down."""
        from roboscope_gym.tasks.peg_transfer import FIN_X, RING_THICK

        local = np.array([(-1.0 if arm == 0 else 1.0) * (FIN_X + 0.001), 0.0, RING_THICK / 2 + 0.0015])
        return t.position(view, k) + t.rotation(view, k) @ local + np.array([0.0, 0.0, up])

    # --- the script -------------------------------------------------------------------------------

    def _script(self, view: TaskView, t):
        from roboscope_gym.tasks.peg_transfer import peg_top

        park = {0: view.tool_tip(0), 1: view.tool_tip(1)}
        self.phase = "roll-in"
        # roll both tools by +90 degrees and open the jaws
        want = [view.roll_target(a) + np.pi / 2 for a in (0, 1)]
        for _ in range(200):
            err = [want[a] - view.roll_target(a) for a in (0, 1)]
            if max(abs(e) for e in err) < 0.01:
                break
            roll = {a: float(np.clip(err[a] * 4.0, -1.0, 1.0)) for a in (0, 1)}
            yield self._act(view, park, {0: -1.0, 1: -1.0}, roll)
        yield from self._hold(view, park, {0: -1.0, 1: -1.0}, 10)
        safe_z = peg_top() + self.SAFE
        for k, _src, dst, g, r in t.legs:
            open_, close = -1.0, 1.0
            # the giver: over the fin, down, grip, lift
            above = self._fin(view, t, k, g) + np.array([0, 0, 0.015])
            self.phase = "approach"
            yield from self._move(view, {g: above, r: park[r]}, {g: open_})
            self.phase = "descend to fin"
            yield from self._move(view, {g: self._fin(view, t, k, g), r: park[r]}, {g: open_}, tol=0.0005)
            self.phase = "grip"
            yield from self._hold(view, {g: self._fin(view, t, k, g), r: park[r]}, {g: close}, 10)
            lift = view.tool_tip(g).copy()
            lift[2] = safe_z + 0.01
            self.phase = "lift"
            yield from self._move(view, {g: lift, r: park[r]}, {g: close})
            # carry the object's centre to the hand-off point
            offset = view.tool_tip(g) - t.position(view, k)
            self.phase = "carry to hand-off"
            yield from self._move(view, {g: self.HANDOFF + offset, r: park[r]}, {g: close}, tol=0.0005)
            self.phase = "hand-off hold"
            yield from self._hold(view, {g: self.HANDOFF + offset}, {g: close}, 5)
            # the taker grips its fin; the giver lets go and backs off
            hold_g = view.tool_tip(g).copy()
            self.phase = "taker approach"
            yield from self._move(view, {r: self._fin(view, t, k, r, up=0.012), g: hold_g}, {r: open_, g: close})
            self.phase = "taker descend"
            yield from self._move(view, {r: self._fin(view, t, k, r), g: hold_g}, {r: open_, g: close}, tol=0.0005)
            self.phase = "regrip"
            yield from self._hold(view, {r: self._fin(view, t, k, r), g: hold_g}, {r: close, g: close}, 10)
            hold_r = view.tool_tip(r).copy()
            self.phase = "release"
            yield from self._hold(view, {r: hold_r, g: hold_g}, {r: close, g: open_}, 10)
            self.phase = "giver back off"
            yield from self._move(view, {g: park[g], r: hold_r}, {r: close, g: open_})
            # over the target peg, down the peg, open, up: the goal follows the object as it sits in
            # the jaws now (it may have turned a little), so its hole stays on the peg's axis
            def over(z, k=k, r=r, dst=dst):
                return np.array([*t.pegs[dst], z]) + view.tool_tip(r) - t.position(view, k)

            self.phase = "carry to peg"
            yield from self._move(view, {r: lambda: over(safe_z), g: park[g]}, {r: close}, tol=0.0004)
            self.phase = "settle"
            for _ in range(100):  # let the object stop swinging over the peg before going down
                centred = np.linalg.norm(t.position(view, k)[:2] - t.pegs[dst]) < 0.0007
                if centred and t.speed(view, k) < 0.05:
                    break
                yield self._act(view, {r: over(safe_z), g: park[g]}, {r: close})
            self.phase = "descend onto peg"
            self.v_max, fast = 0.008, self.v_max
            yield from self._move(view, {r: lambda: over(peg_top() - 0.004), g: park[g]}, {r: close}, tol=0.0005)
            self.v_max = fast
            self.phase = "open"
            yield from self._hold(view, {r: view.tool_tip(r).copy(), g: park[g]}, {r: open_}, 10)
            up = view.tool_tip(r).copy()
            up[2] = safe_z + 0.01
            self.phase = "lift off peg"
            yield from self._move(view, {r: up, g: park[g]}, {r: open_})


EXPERTS = {
    "peg_transfer": lambda: PegTransferExpert(),
    "pattern_trace": PatternTraceExpert,
    "tissue_press": TissuePressExpert,
    "trajectory_tracking": TrajectoryTrackingExpert,
    "target_touch": TargetTouchExpert,
    "target_reach": TargetReachExpert,
}


def make_expert(task: str):
    try:
        return EXPERTS[task]()
    except KeyError:
        raise ValueError(f"no scripted expert for task {task!r}; experts exist for {sorted(EXPERTS)}") from None


def expert_device(env) -> PolicyDevice:
    """The task's scripted expert as an input device for `env` (unwrapped, a `RoboScopeEnv`): it
    sees the env's `TaskView` and its task, and acts through the command like any device."""
    expert = make_expert(env.exercise.name)
    view, task = env.view, env.exercise
    return PolicyDevice(lambda obs: expert(view, task, obs), name="expert", on_reset=lambda: expert.reset(view, task))
