"""The PegTransfer expert: a scripted run of every transfer, with the mid-air hand-off."""

from __future__ import annotations

import numpy as np

from roboscope_gym.tasks.base import TaskView
from roboscope_gym.tasks.expert import tip_command
from roboscope_gym.tasks.peg_transfer.task import FIN_X, RING_THICK, grip_point, peg_top


class PegTransferExpert:
    """Scripted peg transfer, leg by leg (object, from peg, to peg, giver, taker): both tools roll
    90 degrees so their jaws close across the objects' fins; the giver lifts the object by its fin,
    carries it to the hand-off point over the board's centre, the taker grips the other fin, the
    giver lets go, the taker lowers the object's hole over the target peg and opens. Positions of
    the objects come from the simulation (an oracle); actions are the shared command only.

    As fast as the command allows: every move asks for the fastest tip rate the command has in the
    direction of its goal (the full rate on one of the three tip axes, `tip_command`'s
    `keep_direction`), braking no harder than the command's ramp (`CommandScale.linear_accel`) can
    follow; waypoints on the way are passed without stopping. The idle tool moves to its next pose
    while the other works (the giver, once it has let go, goes over its next object; the taker
    waits over the hand-off point). The jaws open only as far as the fins need, so they close
    sooner; the object goes down onto its peg at `PEG_SPEED` only while its hole meets the peg's
    top."""

    SAFE = 0.010  # m, the carried object's centre above the peg tops (its underside 8.5 mm above)
    HANDOFF = np.array([0.0, 0.0, 0.06])  # object centre at the hand-off (world, m)
    #: jaw opening [0, 1] the tools approach a fin with: the jaws' tips 2 x 15 mm x sin(0.26 rad)
    #: = 7.7 mm apart around the 1.2 mm fin
    OPENING = 0.55
    #: rad: an object tilted more than this (one left leaning on a peg) is gripped with fully open
    #: jaws, its fin leaning across them
    TILTED = np.radians(5.0)
    PEG_SPEED = 0.008  # m/s, the object's hole meeting its peg's top
    #: m of the object's underside above (+) and below (-) the peg's top where `PEG_SPEED` holds
    PEG_ZONE = (0.001, -0.002)
    #: m the taker waits above the fin it will grip at the hand-off
    READY_UP = 0.015
    #: m over the fin where the giver waits for its turn (the fin's top is 6.5 mm over the grip point)
    HOVER = 0.009
    #: m: a waypoint counts as passed this close (the move goes on to the next without stopping)
    VIA = 0.004
    #: env steps the jaws get to close on a fin (0.2 s: from `OPENING` to 0.15, where the grip
    #: reaches the servo's torque limit on a 1.2 mm fin; they go on closing after) or to open
    GRIP = 5

    def __init__(self, gain: float = 6.0, brake: float = 0.8, jaw_opening: float | None = None):
        #: P gain (1/s) near a goal; `brake` is the fraction of the command's ramp deceleration a
        #: move plans to stop with (the rest is margin for the tip's lag behind its target)
        self.gain, self.brake = gain, brake
        #: the opening [0, 1] the jaws approach a fin with (`OPENING` by default). 1.0, fully open,
        #: makes an open jaw the full -1 grasp command held every step (`_act`), as a closed one is
        #: +1: the demonstrations' option for a cloned policy (`roboscope record --expert-options
        #: '{"jaw_opening": 1.0}'`), which never learned the default's 7-step pulse of -1 at the
        #: start (policies/README.md, PegTransfer's fifth sweep). It closes later on each fin
        #: (`GRIP` grows with it): the full task's 5 seeds 0-4 took 117.2 s on average with 1.0,
        #: 105.5 s with the default (all successful).
        if jaw_opening is not None and not 0.0 < float(jaw_opening) <= 1.0:
            raise ValueError(f"jaw_opening must be in (0, 1] (the jaws' opening scale), not {jaw_opening!r}")
        self.approach_opening = self.OPENING if jaw_opening is None else float(jaw_opening)
        self.phase = ""

    def reset(self, view: TaskView, task) -> None:
        #: the script's current phase, in words (for profiling; actions do not depend on it)
        self.phase = ""
        #: each jaw's opening target as the commands so far set it (the jaws start closed)
        self.opening = [0.0, 0.0]
        #: steps a grip (or release) is held: `GRIP`, and the steps a wider opening needs more
        step = view.dt / view.cfg.tool.jaw_close_time
        self.grip_steps = self.GRIP + int(np.ceil(max(0.0, self.approach_opening - self.OPENING) / step - 1e-9))
        self.gen = self._script(view, task)

    def __call__(self, view: TaskView, task, obs=None) -> np.ndarray:
        try:
            return next(self.gen)
        except StopIteration:
            return np.zeros(10)

    # --- motion primitives (generators of actions) --------------------------------------------------

    def _tip(self, view, arm: int, goal: np.ndarray, cap: float | None) -> np.ndarray:
        """The (in, right, up) command toward `goal`: the fastest the command allows in that
        direction, less near the goal (a P-law, and no faster than the ramp can stop in)."""
        d = np.asarray(goal) - view.tool_tip(arm)
        dist = float(np.linalg.norm(d))
        if dist < 1e-9:
            return np.zeros(3)
        a = view.cfg.command.linear_accel * self.brake
        speed = min(self.gain * dist, float(np.sqrt(2.0 * a * dist)), 1.0 if cap is None else cap)
        return tip_command(view, arm, d * (speed / dist), keep_direction=True)

    def _act(self, view, goals: dict, jaws: dict, roll: dict | None = None, caps: dict | None = None) -> np.ndarray:
        """One action toward `goals` (arm -> point, or a callable giving the point now); `jaws`:
        arm -> a wanted opening in [0, 1] (the grasp command that gets there soonest). A closed
        jaw (`want` 0) gets the full grasp command every step it is wanted closed, also once its
        target is shut (where the target stays: it is clipped at 0), and a fully open one (`want`
        1) the full -1 likewise: a held command, a function of what the state shows (the tip at
        its fin, the jaws closing or closed on it), where a pulse of a few steps followed by zeros
        was one no imitation policy learned (0 grasps, policies/README.md). The jaws move exactly
        as with the pulse."""
        a = np.zeros(10)
        for arm, goal in goals.items():
            goal = goal() if callable(goal) else goal
            a[5 * arm : 5 * arm + 3] = self._tip(view, arm, goal, (caps or {}).get(arm))
        step = view.dt / view.cfg.tool.jaw_close_time  # opening per step at a full grasp command
        for arm, want in jaws.items():
            if want <= 0.0 or want >= 1.0:
                g = 1.0 if want <= 0.0 else -1.0
            else:
                g = float(np.clip((self.opening[arm] - want) / step, -1.0, 1.0))
            self.opening[arm] = min(1.0, max(0.0, self.opening[arm] - g * step))
            a[5 * arm + 4] = g
        for arm, r in (roll or {}).items():
            a[5 * arm + 3] = r
        return a

    def _move(self, view, goals: dict, jaws: dict | None = None, tol: float = 0.001, limit: int = 400,
              lead: tuple | None = None, caps=None):
        """Toward `goals` until the tools in `lead` (default: all) are within `tol` of theirs; the
        others follow their goals meanwhile (a route, `_route`, or a point)."""
        lead = tuple(goals) if lead is None else lead
        for _ in range(limit):
            if all(np.linalg.norm(view.tool_tip(a) - _at(goals[a])) < tol for a in lead):
                return
            yield self._act(view, goals, jaws or {}, caps=caps() if callable(caps) else caps)

    def _hold(self, view, goals: dict, jaws: dict, steps: int):
        for _ in range(steps):
            yield self._act(view, goals, jaws)

    @staticmethod
    def _route(view, arm: int, points: list, tol: float = 0.002):
        """A goal that goes through `points` (each a point or a callable) in turn: the next one
        once the tip is within `tol` of the current one; it stays on the last."""
        state = {"i": 0}

        def goal():
            i = state["i"]
            while i < len(points) - 1 and np.linalg.norm(view.tool_tip(arm) - _at(points[i])) < tol:
                i += 1
            state["i"] = i
            return _at(points[i])

        return goal

    # --- geometry ------------------------------------------------------------------------------

    @staticmethod
    def _fin(view: TaskView, t, k: int, arm: int, up: float = 0.0) -> np.ndarray:
        """Where tool `arm`'s jaw tip goes to grip object k's fin (`up` m higher): 1 mm out from
        the fin's centre. The shaft leans from the fin toward its port, over the peg when the fin is
        on the far side; gripped at the centre it passed 4.4 mm from the peg's axis, 0.1 mm too
        close for the 2 mm peg and the 2.5 mm shaft, and struck the peg (54-60 N) on the way down."""
        return grip_point(t.position(view, k), t.rotation(view, k), arm) + np.array([0.0, 0.0, up])

    def _ready(self, arm: int) -> np.ndarray:
        """Where the taker waits: `READY_UP` over the fin it will grip once the object is at the
        hand-off point (the object's yaw moves that fin by a millimetre at most)."""
        side = -1.0 if arm == 0 else 1.0
        return self.HANDOFF + np.array([side * (FIN_X + 0.001), 0.0, RING_THICK / 2 + 0.0015 + self.READY_UP])

    #: m between the flanges: at 78.5 mm the wrists came within 5 mm (a stop), at about 83.5 mm
    #: they come within the 10 mm that warns
    FLANGE_CLEAR = 0.09

    @classmethod
    def _flanges_apart(cls, view: TaskView, tips: dict) -> bool:
        """Whether the two tools' flanges stand `FLANGE_CLEAR` apart with the tips at `tips` (arm ->
        point): through a fixed port the tip fixes where the flange is. With both tips over the
        back pegs the wrists, leaning toward the trainee, meet (a stop at 5 mm)."""
        off = view.cfg.tool.tip_offset
        flange = []
        for arm, tip in tips.items():
            up = view.port(arm) - tip
            flange.append(tip + off * up / np.linalg.norm(up))
        return float(np.linalg.norm(flange[0] - flange[1])) >= cls.FLANGE_CLEAR

    # --- the script -------------------------------------------------------------------------------

    def _script(self, view: TaskView, t):
        top = peg_top()
        safe_z = top + self.SAFE  # the carried object's centre
        #: a jaw tip this high passes over the pegs and the fins of the objects on them (an object
        #: left on a peg may rest 20 mm up it, its fin's top 6 mm over the peg's top)
        clear_z = top + 0.012
        op = self.approach_opening

        def over_fin(k, arm):  # over object k's fin, high enough to pass the pegs on the way there
            return lambda: np.array([*self._fin(view, t, k, arm)[:2], clear_z])

        def fin(k, arm):
            return lambda: self._fin(view, t, k, arm)

        def hover(k, arm):  # just over the fin, the jaws clear of it
            return lambda: self._fin(view, t, k, arm, up=self.HOVER)

        def to_hover(k, arm):  # over the pegs to over the fin, then down to `hover`, unless under it already
            tip, f = view.tool_tip(arm), self._fin(view, t, k, arm)
            if np.linalg.norm((tip - f)[:2]) < self.VIA and tip[2] < clear_z + self.VIA:
                return hover(k, arm)
            return self._route(view, arm, [over_fin(k, arm), hover(k, arm)], tol=self.VIA)

        def opening(k):  # a tilted object's fin leans across the jaws: open them fully for it
            return op if t.rotation(view, k)[2, 2] > np.cos(self.TILTED) else 1.0

        legs = t.legs
        k0, _, _, g0, r0 = legs[0]
        # roll both tools by +90 degrees and open the jaws, on the way to the first poses
        self.phase = "roll-in"
        first = {g0: over_fin(k0, g0), r0: self._ready(r0)}
        want = [view.roll_target(a) + np.pi / 2 for a in (0, 1)]
        for _ in range(200):
            err = [want[a] - view.roll_target(a) for a in (0, 1)]
            if max(abs(e) for e in err) < 0.01:
                break
            roll = {a: float(np.clip(err[a] * 4.0, -1.0, 1.0)) for a in (0, 1)}
            yield self._act(view, first, {0: op, 1: op}, roll)
        idle = {r0: self._ready(r0)}  # where the tool that is not the giver goes meanwhile
        for i, (k, _src, dst, g, r) in enumerate(legs):
            closed = 0.0
            # the giver: over the fin, down, grip, lift (the taker goes to wait over the hand-off)
            self.phase = "approach"
            yield from self._move(view, {g: to_hover(k, g), **idle}, {g: opening(k)}, tol=self.VIA, lead=(g,))
            self.phase = "descend to fin"
            yield from self._move(view, {g: fin(k, g), **idle}, {g: opening(k)}, tol=0.0005, lead=(g,))
            self.phase = "grip"
            yield from self._hold(view, {g: fin(k, g), **idle}, {g: closed}, self.grip_steps)
            lift = view.tool_tip(g).copy()
            lift[2] = safe_z + (lift[2] - t.position(view, k)[2])
            self.phase = "lift"
            yield from self._move(view, {g: lift, **idle}, {g: closed}, tol=self.VIA, lead=(g,))
            # carry the object's centre to the hand-off point
            offset = view.tool_tip(g) - t.position(view, k)
            self.phase = "carry to hand-off"
            yield from self._move(view, {g: self.HANDOFF + offset, **idle}, {g: closed}, tol=0.0005, lead=(g,))
            self.phase = "hand-off hold"
            yield from self._hold(view, {g: self.HANDOFF + offset, **idle}, {g: closed}, 2)
            # the taker grips its fin; the giver lets go and backs off
            hold_g = view.tool_tip(g).copy()
            self.phase = "taker approach"
            yield from self._move(view, {r: lambda k=k, r=r: self._fin(view, t, k, r, up=0.006), g: hold_g},
                                  {r: op, g: closed}, tol=self.VIA)
            self.phase = "taker descend"
            yield from self._move(view, {r: fin(k, r), g: hold_g}, {r: op, g: closed}, tol=0.0005)
            self.phase = "regrip"
            yield from self._hold(view, {r: fin(k, r), g: hold_g}, {r: closed, g: closed}, self.grip_steps)
            hold_r = view.tool_tip(r).copy()
            self.phase = "release"
            yield from self._hold(view, {r: hold_r, g: hold_g}, {r: closed, g: op}, self.grip_steps)
            # the giver backs off up and out, then goes on to its next pose while the taker works
            side = -1.0 if g == 0 else 1.0
            back = hold_g + np.array([side * 0.004, 0.0, 0.006])
            nxt = legs[i + 1] if i + 1 < len(legs) else None
            then = self._ready(g)
            if nxt is not None and nxt[3] == g:
                place = np.array([*t.pegs[dst], safe_z]) + view.tool_tip(r) - t.position(view, k)
                if all(self._flanges_apart(view, {g: p(), r: place}) for p in (over_fin(nxt[0], g), hover(nxt[0], g))):
                    then = to_hover(nxt[0], g)
            idle = {g: self._route(view, g, [back, then])}
            jaws_g = {g: op}
            self.phase = "giver back off"
            yield from self._move(view, {g: back, r: hold_r}, {r: closed, g: op}, tol=self.VIA)
            # over the target peg, down the peg, open, up: the goal follows the object as it sits in
            # the jaws now (it may have turned a little), so its hole stays on the peg's axis
            def over(z, k=k, r=r, dst=dst):
                return np.array([*t.pegs[dst], z]) + view.tool_tip(r) - t.position(view, k)

            # straight down to just over the peg (the object's underside 3 mm over its top; on
            # the way it stays higher than the pegs and objects it passes over)
            low = top + RING_THICK / 2 + 0.003
            self.phase = "carry to peg"
            yield from self._move(view, {r: lambda low=low: over(low), **idle}, {r: closed, **jaws_g}, tol=0.0004,
                                  lead=(r,))
            self.phase = "settle"
            for _ in range(100):  # let the object stop swinging over the peg before going down
                centred = np.linalg.norm(t.position(view, k)[:2] - t.pegs[dst]) < 0.0007
                if centred and t.speed(view, k) < 0.05:
                    break
                yield self._act(view, {r: over(low), **idle}, {r: closed, **jaws_g})
            self.phase = "descend onto peg"

            def descent_cap(k=k, r=r):
                """`PEG_SPEED` in the zone, and above it no faster than the ramp can brake to it."""
                under = t.position(view, k)[2] - RING_THICK / 2 - top  # the object's underside above the peg top
                hi, lo = self.PEG_ZONE
                if under <= lo:
                    return None
                a = view.cfg.command.linear_accel * self.brake
                return {r: self.PEG_SPEED + float(np.sqrt(2.0 * a * max(under - hi, 0.0)))}

            yield from self._move(view, {r: lambda: over(top - 0.003), **idle}, {r: closed, **jaws_g}, tol=0.0005,
                                  lead=(r,), caps=descent_cap)
            # open; then the taker lifts off on its way to wait over the hand-off point while the
            # next leg begins, or, giving next, lifts off before it goes over its next object
            gives_next = nxt is not None and nxt[3] == r
            self.phase = "open"
            steps = self.grip_steps if gives_next else int(np.ceil(op / (view.dt / view.cfg.tool.jaw_close_time)))
            yield from self._hold(view, {r: view.tool_tip(r).copy(), **idle}, {r: op, **jaws_g}, steps)
            up = view.tool_tip(r).copy()
            up[2] = clear_z
            if gives_next:
                self.phase = "lift off peg"
                yield from self._move(view, {r: up, **idle}, {r: op, **jaws_g}, tol=0.002, lead=(r,))
            # the taker of this leg is idle next unless it gives next (the last leg's giver is
            # then the next taker, gone to wait over the hand-off point already)
            if nxt is not None:
                idle = {a: goal for a, goal in idle.items() if a != nxt[3]}
                if not gives_next:
                    idle[r] = self._route(view, r, [up, self._ready(r)], tol=0.002)
        self.phase = "done"


def _at(goal) -> np.ndarray:
    return goal() if callable(goal) else goal
